"""Accounting: every evaluation recorded, per-level counts, the time ratio, equivalents."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pfsm.errors import SynthesisError
from pfsm.grammar import MANUAL_VECTOR, complete, parse_vector
from pfsm.scenario import DEFAULT_SCENARIO
from synth.accounting import (
    EVALUATION_COLUMNS,
    HISTORY_COLUMNS,
    AccountedObjective,
    Ledger,
    vector_text,
)
from synth.objectives import SubmicroObjective, VectorMap


@given(st.lists(st.floats(0, 1, allow_nan=False) | st.integers(0, 6).map(float),
                min_size=1, max_size=20))
def test_vector_text_round_trips_exactly(values):
    text = vector_text(values)
    assert text.startswith("[") and text.endswith("]") and "," not in text
    assert [float(v) for v in text.strip("[]").split()] == values


def test_vector_text_prints_like_the_paper():
    assert vector_text(MANUAL_VECTOR) == "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0 0.25 0.35 0.25 0.25]"
    assert np.array_equal(parse_vector(vector_text(MANUAL_VECTOR)), MANUAL_VECTOR)


def test_ledger_counts_ratio_and_equivalents():
    led = Ledger("A3")
    led.record("discrete", "micro-mc", 1, [MANUAL_VECTOR] * 4, [1, 2, 3, 4], [0.5] * 4,
               [0.001] * 4)
    led.add_iteration("discrete", "micro-mc", 1, 0.5, MANUAL_VECTOR, 0.1)
    assert math.isnan(led.time_ratio())
    assert math.isnan(led.history_rows()[0][4])  # no submicro evaluation yet: ratio unknown
    led.record("continuous", "submicro", 1, [MANUAL_VECTOR] * 2, [5, 6], [0.4, 0.6],
               [0.1, 0.3])
    led.add_iteration("continuous", "submicro", 1, 0.5, MANUAL_VECTOR, 1.0)
    assert led.counts() == {"micro-exact": 0, "micro-mc": 4, "submicro": 2}
    assert led.counts("continuous") == {"micro-exact": 0, "micro-mc": 0, "submicro": 2}
    assert led.time_ratio() == pytest.approx(0.001 / 0.2)
    h = led.history_rows()
    assert [r[3] for r in h] == [4, 6]
    assert h[0][4] == pytest.approx(4 * 0.005) and h[1][4] == pytest.approx(2 + 4 * 0.005)
    assert len(h[0]) == len(HISTORY_COLUMNS) and len(led.rows[0]) == len(EVALUATION_COLUMNS)
    # state round trip keeps everything
    state = led.state_dict()
    led2 = Ledger.from_state("A3", state)
    assert led2.rows == led.rows and led2.history == led.history
    assert led2.elapsed() >= state["elapsed_seconds"]
    with pytest.raises(SynthesisError, match="level"):
        led.record("x", "webots", 1, [MANUAL_VECTOR], [1], [0.1], [0.1])


def test_t_seconds_increase_and_continue_after_resume():
    led = Ledger("A1", elapsed_seconds=100.0)
    led.record("full", "submicro", 1, [MANUAL_VECTOR], [1], [0.3], [0.2])
    assert led.rows[0][8] >= 100.0


def test_accounted_objective_records_every_row_the_same_wherever_it_runs():
    obj = SubmicroObjective(VectorMap("discrete"), DEFAULT_SCENARIO, horizon_s=5.0)
    X = np.array([MANUAL_VECTOR[:8]] * 3 + [[1, 1, 0, 0, 0, 0, 0, 0]], dtype=float)
    seeds = np.array([10, 11, 12, 13])
    led_a, led_b = Ledger("A2"), Ledger("A2")
    serial = AccountedObjective(obj, led_a, "discrete")
    with ThreadPoolExecutor(2) as ex:
        threaded = AccountedObjective(obj, led_b, "discrete", executor=ex, n_workers=2)
        serial.iteration = threaded.iteration = 3
        ca, cb = serial(X, seeds), threaded(X, seeds)
    assert ca.tolist() == cb.tolist()
    cols = lambda led: [(r[2], r[3], r[4], r[5], r[6]) for r in led.rows]  # noqa: E731
    assert cols(led_a) == cols(led_b)
    assert [r[5] for r in led_a.rows] == seeds.tolist()
    assert {r[3] for r in led_a.rows} == {3}
    assert led_a.rows[0][4] == vector_text(complete(MANUAL_VECTOR[:8]))  # completed by behaviour
    assert all(r[7] > 0 for r in led_a.rows)
