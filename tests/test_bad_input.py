"""Common checks: every case of DESIGN.md's bad-input list that applies to the foundation.

Each case must raise the package's own exception type, with a message that says what
was wrong and hints at the fix, and must leave the caller's arrays untouched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plantwise.combine import equivalent_data
from plantwise.data import IOData
from plantwise.errors import (
    AlgebraicLoopError,
    DataError,
    ExcitationError,
    FileFormatError,
    InsufficientDataError,
    ModelError,
    NumericalError,
    PlantwiseError,
    StabilityError,
    StructureError,
)
from plantwise.identify import arx, fir, moesp
from plantwise.reduce import balanced_truncation, gramians
from plantwise.models import ARX, StateSpace, feedback

RNG = np.random.default_rng(0)
U = RNG.standard_normal((100, 2))
Y = RNG.standard_normal(100)
U_NAN = U.copy()
U_NAN[17, 1] = np.nan
STABLE = StateSpace([[0.5, 0.1], [0.0, 0.3]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0]], Ts=1.0)
MODEL = ARX(a=[1.0, -0.5], b=[[1.0], [0.5]], nk=1)
_MERGEABLE = MODEL.with_parameters(MODEL.parameters, covariance=np.eye(3))


def _csv(tmp: Path, text: str) -> Path:
    path = tmp / "data.csv"
    path.write_text(text)
    return path


CASES = {
    # wrong shapes
    "iodata_length_mismatch": (lambda tmp: IOData(Y[:50], U), DataError, "50 samples but u has 100"),
    "statespace_b_rows": (lambda tmp: StateSpace([[0.5]], [[1.0], [2.0]], [[1.0]]), ModelError, "B"),
    "simulate_channel_count": (lambda tmp: STABLE.simulate(U[:, :1]), DataError, r"shape \(N, 2\)"),
    "arx_simulate_channel_count": (lambda tmp: MODEL.simulate(U[:, :1]), DataError, "model has 2 inputs"),
    "arx_orders_per_input": (lambda tmp: arx((Y, U), (1, [1, 1, 1])), StructureError, "one value per input"),
    # NaN / inf
    "iodata_nan": (lambda tmp: IOData(Y, U_NAN), DataError, "input 'u1' contains NaN or inf at sample 17"),
    "simulate_nan": (lambda tmp: STABLE.simulate(U_NAN), DataError, "NaN"),
    "predict_nan": (lambda tmp: MODEL.predict((Y, U_NAN)), DataError, "NaN"),
    "statespace_inf": (lambda tmp: StateSpace([[np.inf]], [[1.0]], [[1.0]]), ModelError, "NaN or inf"),
    # non-positive sample time
    "iodata_ts": (lambda tmp: IOData(Y, U, Ts=-1.0), DataError, "positive"),
    "discretize_ts": (lambda tmp: StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None).discretize(0.0), ModelError, "positive"),
    # too little data for the orders / horizon / split
    "arx_too_short": (lambda tmp: arx((Y[:6], U[:6]), (3, 2)), InsufficientDataError, "more samples than parameters"),
    "predict_horizon_zero": (lambda tmp: MODEL.predict((Y, U), horizon=0), ModelError, "horizon must be >= 1"),
    "split_too_small": (lambda tmp: IOData(Y[:3], U[:3]).split(0.5), InsufficientDataError, "at least 2"),
    # rank-deficient excitation
    "arx_collinear_inputs": (
        lambda tmp: arx(IOData(Y, np.column_stack([U[:, 0], 2 * U[:, 0]])), (1, [1, 1])),
        ExcitationError, "cannot be told apart",
    ),
    # instability where stability is required
    "dcgain_integrator": (
        lambda tmp: StateSpace([[1.0]], [[1.0]], [[1.0]], Ts=1.0).dcgain(), StabilityError, "integrat|pole",
    ),
    # non-PSD covariance
    "covariance_not_psd": (
        lambda tmp: MODEL.with_parameters(MODEL.parameters, covariance=-np.eye(3)),
        NumericalError, "positive semidefinite",
    ),
    # algebraic loop
    "feedback_algebraic_loop": (
        lambda tmp: feedback(StateSpace.static([[1.0]]), StateSpace.static([[-1.0]])),
        AlgebraicLoopError, "algebraic loop",
    ),
    # malformed files
    "csv_missing": (lambda tmp: IOData.from_csv(tmp / "none.csv", outputs=["y"]), FileFormatError, "does not exist"),
    "csv_non_numeric": (
        lambda tmp: IOData.from_csv(_csv(tmp, "t,u,y\n0,1,2\n1,x,3\n2,0,1\n"), outputs=["y"], inputs=["u"],
                                    time_column="t"),
        FileFormatError, "not numeric",
    ),
    "csv_missing_column": (
        lambda tmp: IOData.from_csv(_csv(tmp, "t,u,y\n0,1,2\n1,0,3\n"), outputs=["flow"], time_column="t"),
        DataError, "flow",
    ),
    "parquet_garbage": (
        lambda tmp: IOData.from_parquet(_csv(tmp, "not parquet")), FileFormatError, "Parquet",
    ),
    # issue 23: hostile calls that raised something other than a plantwise error
    "fir_without_coefficients": (lambda tmp: fir((Y, U[:, :1]), ([0], [1])), StructureError, "needs an input"),
    "arx_without_parameters": (lambda tmp: arx((Y, U[:, :1]), (0, [0], [1])), StructureError, "no parameters"),
    "arx_orders_none": (lambda tmp: arx((Y, U[:, :1]), (2, None, 1)), ModelError, "one integer per input"),
    "subspace_time_series": (lambda tmp: moesp(IOData(RNG.standard_normal((600, 1))), 2, horizon=6), DataError,
                             "time series"),
    "subspace_order_with_horizon_1": (lambda tmp: moesp((Y, U), None, horizon=1), ModelError,
                                      "horizon of at least 2"),
    "subspace_overflow": (lambda tmp: moesp((np.r_[Y[:50], 1e300, Y[51:]], U), 2, horizon=6), NumericalError,
                          "largest sample is 1e\\+300, output 'y0' at sample 50"),
    "reduce_not_a_model": (lambda tmp: balanced_truncation(None, 1), ModelError, "needs a plantwise StateSpace"),
    "gramians_not_a_model": (lambda tmp: gramians("x"), ModelError, "needs a plantwise StateSpace"),
    "reduce_negative_tol": (lambda tmp: balanced_truncation(STABLE, tol=-1.0), ModelError, "tol must be"),
    "simulate_x0_text": (lambda tmp: STABLE.simulate(U, x0=["x", "y"]), DataError, "x0 must be 2 real numbers"),
    "step_too_long": (lambda tmp: STABLE.step(2**62), ModelError, "GiB of memory"),
    "arx_impulse_too_long": (lambda tmp: MODEL.impulse(2**62), ModelError, "GiB of memory"),
    "equivalent_data_span_too_long": (lambda tmp: equivalent_data(_MERGEABLE, span=2**62), ModelError, "GiB"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_raises_plantwise_error_with_advice(case, tmp_path):
    call, error, message = CASES[case]
    before = [arr.copy() for arr in (U, Y, U_NAN)]
    with pytest.raises(error, match=message) as info:
        call(tmp_path)
    assert isinstance(info.value, PlantwiseError)
    assert len(str(info.value)) > 20, "messages must say what was wrong, not just name it"
    for old, arr in zip(before, (U, Y, U_NAN)):
        np.testing.assert_array_equal(arr, old)


@pytest.mark.parametrize(("text", "fragment"), [
    ("t,U,y,U\n0,1,2,5\n1,0,3,6\n2,1,1,7\n", "column 'U' appears twice, at columns 2 and 4"),
    ("t;u;y\n0;1;2\n1;0;3\n", "separated by ;"),
    ("t, u, y\n0, 1, 2\n1, 0, 3\n", "spaces after its commas"),
])
def test_csv_headers_that_pandas_would_misread_are_refused_with_a_hint(tmp_path, text, fragment):
    with pytest.raises(FileFormatError, match=fragment):
        IOData.from_csv(_csv(tmp_path, text), outputs=["y"], inputs=["U" if "U" in text else "u"], time_column="t")
