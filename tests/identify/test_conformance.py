"""Every registered estimator passes the same checks (scikit-learn's common estimator checks, for plantwise).

Each estimator of :data:`plantwise.identify.ESTIMATORS` needs a row in ``CASES``: a small problem
(a data generator, the structure, options) and how much data is too little. A registered
estimator without a row fails ``test_every_registered_estimator_has_a_case``. The checks:

- each data form the estimator declares (IOData, ``(y, u)``, a chunk source) gives an
  :class:`~plantwise.identify.Estimate` with its model, covariance (square, one unique name per
  row, symmetric, non-negative variances) and provenance filled by ``make_estimate``: method =
  the registered name, JSON-safe options, the data's fingerprint, n_samples > 0,
  finite loss, fit, FPE and AIC, the same provenance on the model;
- the caller's arrays are not modified, and the same data give the same figures twice;
- NaN in the data, outputs and inputs of different lengths and too little data raise
  plantwise's own errors.

``test_the_checks_catch_a_non_conforming_estimator`` registers deliberately bad estimators in
temporary registry entries, so the checks themselves are shown to fail when they should.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from plantwise.data import IOData, as_iodata
from plantwise.data.sources import as_chunk_source
from plantwise.errors import DataError, InsufficientDataError
from plantwise.identify import ESTIMATORS, Estimate, ParameterCovariance, get_estimator, register_estimator
from plantwise.identify import registry as registry_module
from plantwise.models import Provenance, StateSpace

DATA_FORMS = ("iodata", "arrays", "chunks")


def siso_data(n: int = 600, seed: int = 0) -> IOData:
    """A second-order SISO plant in innovations form, white input, output noise 0.1."""
    rng = np.random.default_rng(seed)
    plant = StateSpace([[0.7, 0.2], [0.0, 0.5]], [[0.0, 0.3], [1.0, 0.2]], [[1.0, 0.5]], [[0.0, 1.0]], Ts=1.0)
    u = rng.standard_normal((n, 1))
    y = plant.simulate(np.hstack([u, 0.1 * rng.standard_normal((n, 1))]))
    return IOData(y, u, Ts=1.0, input_names=["valve"], output_names=["flow"])


@dataclass(frozen=True)
class Case:
    """One row of the case table: a small problem for one estimator.

    ``data(n)`` returns n samples of a problem the estimator can solve with ``structure`` and
    ``options``; ``too_short`` is a sample count for which it must raise InsufficientDataError
    (or another DataError); ``covariance``: whether an in-memory estimate must carry a covariance.
    """

    structure: Any
    data: Callable[[int], IOData] = siso_data
    options: dict[str, Any] = field(default_factory=dict)
    n_samples: int = 600
    too_short: int = 8
    covariance: bool = True


# --- rows of greyest and the cascade methods (helper H1c) ---
def cascade_data(n: int = 600, seed: int = 0) -> IOData:
    """y1 = G1 u + e1, y2 = G2 G1 u + e2 with first-order G1, G2 (seed Sec. 2.9), noise 0.05."""
    rng = np.random.default_rng(seed)
    g1 = StateSpace([[0.7]], [[1.0]], [[0.3]], Ts=1.0)
    g2 = StateSpace([[0.6]], [[1.0]], [[0.5]], Ts=1.0)
    u = rng.standard_normal((n, 1))
    y1 = g1.simulate(u)
    y = np.hstack([y1, g2.simulate(y1)]) + 0.05 * rng.standard_normal((n, 2))
    return IOData(y, u, Ts=1.0, input_names=["valve"], output_names=["level1", "level2"])


def _first_order_lag(a: float, b: float) -> tuple[list[list[float]], ...]:
    return [[a]], [[b]], [[1.0]], [[0.0]]


def _greybox_structure() -> Any:
    from plantwise.identify import GreyBoxModel

    return GreyBoxModel(_first_order_lag, {"a": 0.5, "b": 0.5}, bounds={"a": (-0.99, 0.99)})


_CASCADE = {"data": cascade_data, "too_short": 8, "covariance": False}
# --- end of the rows' helpers of greyest and the cascade methods ---


CASES: dict[str, Case] = {
    "arx": Case((2, 2, 1), too_short=5),
    "fir": Case((4, 1), too_short=5),
    "moesp": Case(2, options={"horizon": 5}, too_short=12),
    "n4sid": Case(2, options={"horizon": 5}, too_short=12),
    "cva": Case(2, options={"horizon": 5}, too_short=12),
    # the book's B, D (eq. 4.62) carry no covariance; input_estimate="regression" gives one
    "subid": Case(2, options={"horizon": 5}, too_short=12, covariance=False),
    "ssarx": Case(2, options={"horizon": 5}, too_short=12),
    "oe": Case((2, 2, 1), too_short=4),
    "armax": Case((2, 2, 1, 1), too_short=5),
    "bj": Case((2, 1, 1, 2, 1), too_short=6),
    "ssest": Case(2, options={"horizon": 5}, too_short=12),
    "p4sid": Case(2, options={"future": 8}, too_short=12),
    "greyest": Case(_greybox_structure(), options={"mix": 0.5}, too_short=2),
    "cascade_method1": Case((1, 2), **_CASCADE),
    "cascade_method2": Case((1, 2), **_CASCADE),
    "cascade_two_step": Case((1, 1), **_CASCADE),
    "cascade_simo": Case(2, **_CASCADE),
    "cascade_hinf": Case((1, 2), **_CASCADE),
}


# ------------------------------------------------------------------------------ the checks
def _as_form(data: IOData, form: str) -> Any:
    if form == "iodata":
        return data
    if form == "arrays":
        return (data.y.copy(), data.u.copy())
    return as_chunk_source(data, chunk_size=97)


def _estimates(result: Any) -> tuple[Any, ...]:
    """Several outputs may give a tuple of estimates (documented for arx and fir)."""
    return result if isinstance(result, tuple) else (result,)


def check_estimate(name: str, estimate: Any, data: Any, *, covariance_expected: bool) -> None:
    """The conformance checks on one estimate of the registered estimator ``name`` from ``data``."""
    assert isinstance(estimate, Estimate), f"{name} returned a {type(estimate).__name__}, not an Estimate"
    assert estimate.model is not None, f"{name}: the estimate has no model"
    cov = estimate.covariance
    if covariance_expected:
        assert cov is not None, f"{name}: no parameter covariance on in-memory data"
    if cov is not None:
        assert isinstance(cov, ParameterCovariance), f"{name}: covariance is not a ParameterCovariance"
        p = len(cov.names)
        assert p > 0 and cov.matrix.shape == (p, p), f"{name}: covariance shape {cov.matrix.shape} for {p} names"
        assert len(set(cov.names)) == p and all(isinstance(n, str) and n for n in cov.names)
        assert np.all(np.isfinite(cov.matrix)), f"{name}: covariance not finite"
        np.testing.assert_allclose(cov.matrix, cov.matrix.T, rtol=1e-10, atol=1e-14 * np.abs(cov.matrix).max(),
                                   err_msg=f"{name}: covariance not symmetric")
        assert np.all(np.diag(cov.matrix) >= 0), f"{name}: negative variances"
    prov = estimate.provenance
    assert isinstance(prov, Provenance), f"{name}: no provenance"
    assert prov.method == name, f"{name}: provenance.method is {prov.method!r}"
    assert isinstance(prov.options, dict) and prov.options, f"{name}: provenance.options empty"
    json.dumps(prov.to_dict())
    expected = as_iodata(data).fingerprint() if isinstance(data, (IOData, tuple)) else data.fingerprint()
    assert prov.data_fingerprint == expected, f"{name}: wrong or no data fingerprint"
    assert isinstance(prov.n_samples, int) and prov.n_samples > 0, f"{name}: n_samples = {prov.n_samples}"
    for figure in ("loss", "fit_percent", "fpe", "aic"):
        value = getattr(prov, figure)
        assert np.isfinite(value), f"{name}: provenance.{figure} = {value}"
    assert prov.loss >= 0 and prov.fit_percent <= 100
    assert getattr(estimate.model, "provenance", prov) is prov, f"{name}: the model carries another provenance"


def _case(name: str) -> Case:
    if name not in CASES:
        pytest.fail(f"estimator {name!r} is registered but has no row in CASES of {__file__}: add a Case "
                    "(data generator, structure, options) so that the conformance checks run on it.")
    return CASES[name]


def _forms(name: str) -> list[str]:
    spec = get_estimator(name)
    return [form for form in DATA_FORMS if form in spec.data_forms]


def _params(with_forms: bool) -> list[Any]:
    names = sorted(ESTIMATORS)
    if not with_forms:
        return names
    return [pytest.param(name, form, id=f"{name}-{form}") for name in names for form in DATA_FORMS]


# ------------------------------------------------------------------------------ the tests
def test_every_registered_estimator_has_a_case():
    missing = sorted(set(ESTIMATORS) - set(CASES))
    assert not missing, f"registered estimators without a row in CASES: {missing}"
    assert {"arx", "fir", "moesp", "n4sid", "cva", "p4sid"} <= set(ESTIMATORS)


@pytest.mark.parametrize("name", _params(False))
def test_the_registered_spec_describes_the_estimator(name):
    spec = get_estimator(name)
    assert spec.name == name and spec.structure
    assert set(spec.data_forms) <= set(DATA_FORMS) and {"iodata", "arrays"} <= set(spec.data_forms)
    assert spec.streams == ("execution" in spec.options)
    if "chunks" in spec.data_forms:
        assert spec.streams, f"{name} reads chunk sources, so it takes execution="


@pytest.mark.parametrize(("name", "form"), _params(True))
def test_each_data_form_gives_a_conforming_estimate(name, form):
    case = _case(name)
    if form not in _forms(name):
        pytest.skip(f"{name} does not take {form} data")
    data = _as_form(case.data(case.n_samples), form)
    result = get_estimator(name)(data, case.structure, **case.options)
    for estimate in _estimates(result):
        check_estimate(name, estimate, data, covariance_expected=case.covariance and form != "chunks")


@pytest.mark.parametrize("name", _params(False))
def test_the_callers_arrays_stay_untouched_and_the_figures_repeat(name):
    case = _case(name)
    data = case.data(case.n_samples)
    y, u = data.y.copy(), data.u.copy()
    arrays = (y, u)
    first = _estimates(get_estimator(name)(arrays, case.structure, **case.options))
    np.testing.assert_array_equal(y, data.y)
    np.testing.assert_array_equal(u, data.u)
    second = _estimates(get_estimator(name)(data, case.structure, **case.options))
    for a, b in zip(first, second, strict=True):
        assert (a.provenance.loss, a.provenance.fit_percent, a.provenance.aic) == (
            b.provenance.loss, b.provenance.fit_percent, b.provenance.aic)


@pytest.mark.parametrize("name", _params(False))
def test_nan_in_the_data_is_rejected(name):
    case = _case(name)
    data = case.data(case.n_samples)
    y = data.y.copy()
    y[case.n_samples // 2, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        get_estimator(name)((y, data.u), case.structure, **case.options)
    if "chunks" in _forms(name):
        with pytest.raises(DataError, match="NaN"):
            get_estimator(name)(as_chunk_source((y, data.u), chunk_size=97), case.structure, **case.options)


@pytest.mark.parametrize("name", _params(False))
def test_outputs_and_inputs_of_different_lengths_are_rejected(name):
    case = _case(name)
    data = case.data(case.n_samples)
    with pytest.raises(DataError):
        get_estimator(name)((data.y[:-7], data.u), case.structure, **case.options)


@pytest.mark.parametrize("name", _params(False))
def test_too_little_data_is_reported(name):
    case = _case(name)
    data = case.data(case.n_samples).samples(0, case.too_short)
    with pytest.raises(InsufficientDataError):
        get_estimator(name)(data, case.structure, **case.options)


# ------------------------------------------------------------------------------ the checks can fail
def _empty_provenance(data: Any, structure: Any) -> Estimate:
    model = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)
    return Estimate(model, None, None, Provenance(method="conformance_bad"))  # type: ignore[arg-type]


def _wrong_method(data: Any, structure: Any) -> Estimate:
    from plantwise.identify import make_estimate

    data = as_iodata(data)
    model = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)
    return make_estimate("another_name", {"order": 1}, data, model, n_params=1,
                         residuals=[data.y], targets=[data.y])


def _no_estimate(data: Any, structure: Any) -> Any:
    return StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)


def _figures_left_out(data: Any, structure: Any) -> Estimate:
    from plantwise.identify import make_estimate

    data = as_iodata(data)
    model = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)
    return make_estimate("conformance_bad", {"order": 1}, data, model, n_params=1,
                         n_samples=data.n_samples, loss=float("nan"), fit_percent=float("nan"))


@pytest.fixture
def temporary_estimator() -> Iterator[Callable[[Callable[..., Any]], str]]:
    """Register functions under ``conformance_bad``; the registry entry is removed afterwards."""
    name = "conformance_bad"

    def register(function: Callable[..., Any]) -> str:
        registry_module._REGISTRY.pop(name, None)
        register_estimator(name, structure="anything")(function)
        return name

    yield register
    registry_module._REGISTRY.pop(name, None)
    assert name not in ESTIMATORS


@pytest.mark.parametrize("bad", [_empty_provenance, _wrong_method, _no_estimate, _figures_left_out],
                         ids=["empty provenance", "wrong method name", "not an Estimate", "no loss and fit"])
def test_the_checks_catch_a_non_conforming_estimator(temporary_estimator, bad):
    name = temporary_estimator(bad)
    assert name in ESTIMATORS
    data = siso_data(200)
    estimate = get_estimator(name)(data, None)
    with pytest.raises(AssertionError):
        check_estimate(name, estimate, data, covariance_expected=False)


def test_the_checks_pass_a_conforming_stand_in(temporary_estimator):
    """The bad estimators above fail for their defect, not because the checks reject everything."""

    def good(data: Any, structure: Any) -> Estimate:
        from plantwise.identify import make_estimate

        data = as_iodata(data)
        model = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)
        return make_estimate("conformance_bad", {"order": 1}, data, model, n_params=1,
                             residuals=[data.y - model.simulate(data.u)], targets=[data.y],
                             covariance=(np.eye(1), ("a",)))

    name = temporary_estimator(good)
    data = siso_data(200)
    check_estimate(name, get_estimator(name)(data, None), data, covariance_expected=True)
