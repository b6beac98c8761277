"""The quick preset's targets (docs/synthesis.md, "Measured"): the four approaches, one seed.

Slow (about 20 minutes on two cores): ``.venv/bin/python -m pytest -q -s -m slow
tests/synth/test_quick_targets.py``. It prints, per approach, the final vector, the cost the
optimiser saw, the evaluations per level, the wall time and the final FSM's cost re-evaluated in
pymunk over 50 episodes (with its 95 % interval), next to the manual FSM's on the same episodes.
"""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.grammar import MANUAL_FSM, decode
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.simulate import simulate
from synth.approaches import run_approach
from synth.presets import APPROACHES

SEED = 0
REEVAL_SEED = 777
EPISODES = 50


def _mean_ci(res) -> tuple[float, float]:
    return res.mean, 1.96 * res.std / np.sqrt(res.episodes)


@pytest.mark.slow
def test_quick_preset_targets(tmp_path):
    manual_mean, manual_ci = _mean_ci(simulate(MANUAL_FSM, EPISODES, REEVAL_SEED, workers=0,
                                                   scenario=DEFAULT_SCENARIO))
    rows = {}
    for a in APPROACHES:
        r = run_approach(a, preset="quick", seed=SEED, out=tmp_path / a, progress=False,
                         scenario=DEFAULT_SCENARIO)
        re_mean, re_ci = _mean_ci(simulate(decode(r.vector), EPISODES, REEVAL_SEED, workers=0,
                                          scenario=DEFAULT_SCENARIO))
        rows[a] = (r, re_mean, re_ci)
    print(f"\nmanual FSM: {manual_mean:.4f} +- {manual_ci:.4f} over {EPISODES} pymunk episodes "
          f"(seed {REEVAL_SEED})")
    for a, (r, m, c) in rows.items():
        vec = " ".join(f"{v:.3g}" for v in r.vector)
        print(f"{a:4s} [{vec}] seen {r.cost:.4f}; re-evaluated {m:.4f} +- {c:.4f}; "
              f"evaluations {r.evaluations}; {r.wall_seconds:.0f} s; time ratio {r.time_ratio:.3g}")
    a3x, a1 = rows["A3x"][0], rows["A1"][0]
    assert rows["A3x"][1] <= manual_mean + manual_ci
    assert a1.evaluations["submicro"] >= 10 * a3x.evaluations["submicro"]
