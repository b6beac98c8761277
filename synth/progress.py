"""A progress bar on stderr for a synthesis stage: iteration, best cost, evaluations used,
estimated time left (tqdm's, from the evaluations still in the stage's budget)."""

from __future__ import annotations

__all__ = ["StageProgress"]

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
