"""Hostile calls of the public API under hypothesis: only plantwise errors escape, answers pass their checks.

The calls are those of :mod:`plantwise.testing.fuzz` (hostile shapes, dtypes, NaN/inf, magnitudes,
sizes and types for every target), drawn by hypothesis from the seed of each call, so a failure
shrinks to the smallest seed and is replayed from it. ``benchmarks/fuzz_api.py`` runs 10^5 of them.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from plantwise.testing import fuzz

TARGETS = fuzz.targets()


@pytest.mark.parametrize("target", TARGETS, ids=[f"{t.module}.{t.name}" for t in TARGETS])
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(seed=st.integers(min_value=0, max_value=2**31 - 1))
def test_hostile_calls_raise_only_plantwise_errors_and_answer_right(target, seed):
    kind, where = fuzz.call_once(target, seed)
    assert kind in ("ok", "package"), where


@pytest.mark.parametrize("index", [
    # seeds of calls that escaped before their fix (issue 23), replayed
    8,      # armax with orders None: TypeError in pem._orders
    56,     # kalman_gain with a dict for C: TypeError
    113,    # excitation_spectrum of a (0, 40) array: ValueError
    209,    # ssarx whose B, D regression has singular residuals: LinAlgError
    539,    # ARX.simulate of an empty input: ValueError in lfilter
    573,    # merge of a source with a singular covariance: LinAlgError
    587,    # oe whose parameter covariance is empty: ValueError in check_covariance
    4329,   # armax on data whose prediction errors overflow: ValueError in the LM step
    9430,   # subid on constant signals: NaN from 0/0
    14939,  # cva on outputs of 1e-300: NaN from underflow
])
def test_seeds_that_escaped_before_now_give_package_errors_or_answers(index):
    target = TARGETS[index % len(TARGETS)]
    kind, where = fuzz.call_once(target, index)
    assert kind in ("ok", "package"), where


@pytest.mark.parametrize("index", [
    27410,  # subid on outputs of 1e-300: NaN in the state-sequence regression
    36765,  # merge into a target of 2^31 lags: ran past 10 s
    69434,  # armax with nc = 2^62: numpy "array is too big"
    74997,  # n4sid on outputs of 1e-300: NaN in the B, D step
])
def test_seeds_of_the_first_full_run_now_give_package_errors(index):
    target = TARGETS[index % len(TARGETS)]
    kind, where = fuzz.call_once(target, index)
    assert kind in ("ok", "package"), where
