"""OCBA's pooled variance prior in PSO-OCBA (the guard against the winner's curse)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.errors import SynthesisError
from synth.pso_ocba import PsoOcbaSettings, _Pools


def _pools(samples):
    p = _Pools()
    for i, s in enumerate(samples):
        p.add(np.array([float(i)]), s)
    return p


def test_zero_weight_is_the_plain_sample_std():
    p = _pools([[1.0, 3.0], [0.02, 0.02], [5.0]])
    assert np.allclose(p.stds(0.0), [np.sqrt(2.0), 0.0, 0.0])


def test_two_identical_lucky_samples_stay_uncertain():
    # Pooled variance: (1 * 2.0 + 1 * 0.0) / 2 = 1.0; with w = 2 the lucky design gets
    # (1 * 0 + 2 * 1) / (1 + 2) = 2/3 instead of 0, a design with one sample the pooled 1.0.
    p = _pools([[1.0, 3.0], [0.02, 0.02], [5.0]])
    assert np.allclose(p.stds(2.0) ** 2, [(2.0 + 2.0) / 3, 2.0 / 3, 1.0])


@given(st.lists(st.lists(st.floats(-10, 10), min_size=1, max_size=6), min_size=2, max_size=6),
       st.floats(0.1, 10))
@settings(max_examples=200, deadline=None)
def test_shrunk_variance_lies_between_own_and_pooled(samples, w):
    p = _pools(samples)
    own = p.stds(0.0) ** 2
    dof = np.maximum(p.counts() - 1, 0)
    pooled = (dof * own).sum() / dof.sum() if dof.sum() else 0.0
    shrunk = p.stds(w) ** 2
    lo, hi = np.minimum(own, pooled), np.maximum(own, pooled)
    assert np.all(shrunk >= lo - 1e-9) and np.all(shrunk <= hi + 1e-9)


@pytest.mark.parametrize("w", [-1.0, float("nan"), True, "2"])
def test_bad_weights(w):
    with pytest.raises(SynthesisError, match="std_prior_weight"):
        PsoOcbaSettings(max_evaluations=10, std_prior_weight=w)


def test_settings_round_trip():
    s = PsoOcbaSettings(max_evaluations=10, std_prior_weight=2.0)
    assert PsoOcbaSettings.from_dict(s.to_dict()) == s
