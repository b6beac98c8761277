"""Longer cross-checks (``make test-slow``): many random FSMs of several shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.evaluate import completion
from pfsm.grammar import FsmShape
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO
from tests.pfsm.helpers import random_fsm
from verify.properties import check_properties
from verify.structure import structural_findings

pytestmark = pytest.mark.slow
PRIOR = params_from_scenario(DEFAULT_SCENARIO)


@pytest.mark.parametrize("shape", [FsmShape(), FsmShape(3, 2, 2, 1), FsmShape(4, 1, 2, 1),
                                   FsmShape(2, 3, 2, 1)])
def test_storm_equals_exact_on_many_random_fsms(shape):
    rng = np.random.default_rng(shape.n_states * 10 + shape.n_conditions)
    for _ in range(60):
        fsm = random_fsm(rng, shape)
        chain = build_chain(fsm, PRIOR)
        res = {r.name: r for r in check_properties(chain)}
        for name, r in res.items():
            if name == "completion_time":
                if math.isfinite(r.exact) and math.isfinite(r.reported):
                    assert r.reported == pytest.approx(r.exact, rel=1e-9)
                continue
            assert r.difference <= 1e-9, (name, fsm.vector)
        found = structural_findings(fsm, chain)
        reach = completion(chain, 5).reach_probability
        if any(f.kind == "task_can_fail" for f in found):
            assert reach < 1 - 1e-12
        elif not any(f.kind == "task_impossible" for f in found):
            assert reach > 1 - 1e-9
