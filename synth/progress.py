"""Progress bars on stderr: one per synthesis stage (iteration, best cost, evaluations used,
estimated time left from the evaluations still in the stage's budget), and a plain count for
the campaign's other units (calibration episodes, validation FSMs)."""

from __future__ import annotations

__all__ = ["StageProgress", "CountProgress"]

import sys


class StageProgress:
    """One tqdm bar per stage; a no-op when disabled.

    Parameters
    ----------
    label : str
        ``"A3x discrete (micro-exact)"``.
    total : int or None
        The stage's evaluation budget (None: unknown).
    enabled : bool
    """

    def __init__(self, label: str, total: int | None, enabled: bool = True) -> None:
        self._bar = None
        if enabled:
            from tqdm.auto import tqdm

            # Into a log file rather than a terminal, a line every 15 s instead of every tick.
            self._bar = tqdm(total=total, desc=label, unit="eval",
                             file=sys.stderr, dynamic_ncols=True, leave=True,
                             mininterval=0.1 if sys.stderr.isatty() else 15.0)
        self._n = 0

    def update(self, evaluations: int, iteration: int, best_cost: float) -> None:
        """Move to ``evaluations`` used in the stage after ``iteration``."""
        if self._bar is None:
            return
        self._bar.update(max(0, evaluations - self._n))
        self._n = evaluations
        best = "-" if best_cost != best_cost else f"{best_cost:.4f}"  # NaN before the first
        self._bar.set_postfix_str(f"it {iteration}, best {best}, evals {evaluations}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class CountProgress:
    """A ``progress(done, total)`` callback drawing one tqdm bar; a no-op when disabled.

    The library functions the campaign calls (calibration, validation) report progress through
    such a callback; the bar is made on the first call, when the total is known.
    """

    def __init__(self, label: str, enabled: bool = True) -> None:
        self._label, self._enabled, self._bar = label, enabled, None

    def __call__(self, done: int, total: int) -> None:
        if not self._enabled:
            return
        if self._bar is None:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc=self._label, file=sys.stderr,
                             dynamic_ncols=True, leave=True,
                             mininterval=0.1 if sys.stderr.isatty() else 15.0)
        self._bar.update(max(0, done - self._bar.n))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
