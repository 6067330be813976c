"""Every model type runs through the same checks of the one LTI interface (issue 19).

Oracles: SciPy (``ss2tf`` + ``freqz``/``freqs``, ``dstep``/``dimpulse``, ``lsim``/``impulse``),
python-control's frequency response, numpy's ``roots`` and finite differences.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from plantwise.errors import DataError, ModelError
from plantwise.models import (
    ARMAX,
    ARX,
    FIR,
    OE,
    FrequencyResponse,
    LTIModel,
    PolynomialModel,
    Provenance,
    StateSpace,
    TimeResponse,
    UncertainTransferFunction,
)

pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # the oracles get leading zeros

TS = 0.5
OMEGA = np.linspace(0.05, 0.95 * np.pi / TS, 23)
N = 40


def _cov(d: int, seed: int, scale: float = 1e-3) -> np.ndarray:
    root = np.random.default_rng(seed).standard_normal((d, d))
    return scale * (root @ root.T + d * np.eye(d))


def _models() -> dict[str, object]:
    A = np.array([[0.6, 0.3], [-0.2, 0.5]])
    B = np.array([[1.0, 0.0], [0.5, -1.0]])
    C = np.array([[1.0, 0.0], [0.3, 1.0], [0.0, 2.0]])
    D = np.array([[0.0, 0.2], [0.1, 0.0], [0.0, 0.0]])
    arx = ARX(a=[1.0, -1.2, 0.5], b=[[0.5, 0.3], [1.0]], nk=[1, 0], Ts=TS, input_names=["FF", "p"],
              output_names=["SF"])
    fir = FIR(b=[[0.4, 0.3, 0.1]], nk=1, Ts=TS)
    oe = OE(b=[[1.0, 0.5]], f=[[1.0, -0.7]], nk=1, Ts=TS)
    armax = ARMAX(a=[1.0, -0.8], b=[[0.5], [0.2, 0.1]], c=[1.0, 0.3], nk=[1, 2], Ts=TS)
    models = {
        "statespace-discrete": StateSpace(A, B, C, D, Ts=TS, input_names=["a", "b"], output_names=["x", "y", "z"]),
        "statespace-continuous": StateSpace(A - 1.5 * np.eye(2), B, C, D, Ts=None),
    }
    for name, model in (("arx", arx), ("fir", fir), ("oe", oe), ("armax", armax)):
        models[name] = model.with_parameters(model.parameters, covariance=_cov(model.n_params, len(name)),
                                             noise_variance=0.5)
    num, den = np.array([0.0, 0.5, 0.2]), np.array([1.0, -1.1, 0.3])
    models["uncertain"] = UncertainTransferFunction(num, den, _cov(6, 9, 1e-4), TS, ("w",), ("z",))
    return models


MODELS = _models()
NAMES = list(MODELS)


def _scipy_response(sys, omega: np.ndarray) -> np.ndarray:
    """(n_w, l, m) response of a SciPy LTI system by ss2tf and freqz/freqs per input."""
    ss = sys.to_ss() if not isinstance(sys, signal.StateSpace) else sys
    m = ss.B.shape[1]
    out = np.empty((omega.size, ss.C.shape[0], m), dtype=complex)
    for j in range(m):
        num, den = signal.ss2tf(ss.A, ss.B, ss.C, ss.D, input=j)
        for i in range(num.shape[0]):
            if getattr(ss, "dt", None) is None:
                out[:, i, j] = signal.freqs(num[i], den, worN=omega)[1]
            else:
                out[:, i, j] = signal.freqz(num[i], den, worN=omega * ss.dt)[1]
    return out


def _oracle_system(model) -> signal.StateSpace:
    """The model as SciPy state space, built from its own coefficients (not from to_scipy)."""
    if isinstance(model, StateSpace):
        A, B, C, D = (np.asarray(M) for M in (model.A, model.B, model.C, model.D))
        return signal.StateSpace(A, B, C, D) if model.Ts is None else signal.StateSpace(A, B, C, D, dt=model.Ts)
    if isinstance(model, UncertainTransferFunction):
        pairs = [(model.num, model.den)]
    else:
        pairs = [model.transfer_function(j) for j in range(model.n_inputs)]
    blocks = []
    for num, den in pairs:
        size = max(num.size, den.size)  # q^-1 coefficients padded to equal length are z coefficients
        blocks.append(signal.tf2ss(np.pad(num, (0, size - num.size)), np.pad(den, (0, size - den.size))))
    A = np.zeros((0, 0))
    B = np.zeros((0, len(blocks)))
    C, D = np.zeros((1, 0)), np.zeros((1, len(blocks)))
    for j, (Aj, Bj, Cj, Dj) in enumerate(blocks):
        n0, nj = A.shape[0], Aj.shape[0]
        A = np.block([[A, np.zeros((n0, nj))], [np.zeros((nj, n0)), Aj]])
        Bnew = np.zeros((n0 + nj, len(blocks)))
        Bnew[:n0] = B
        Bnew[n0:, j] = Bj[:, 0]
        B = Bnew
        C = np.hstack([C, Cj])
        D[0, j] = Dj[0, 0]
    return signal.StateSpace(A, B, C, D, dt=model.Ts)


def _has_covariance(model) -> bool:
    return isinstance(model, UncertainTransferFunction) or (isinstance(model, PolynomialModel) and model.has_covariance)


def _theta_and_rebuild(model):
    """Parameter mean, covariance and a function theta -> model (for finite differences)."""
    if isinstance(model, UncertainTransferFunction):
        n = model.num.size
        return (np.r_[model.num, model.den], model.covariance,
                lambda th: dataclasses.replace(model, num=th[:n], den=th[n:]))
    return model.parameters, model.covariance, model.with_parameters


def _same_roots(ours: np.ndarray, theirs: np.ndarray, atol: float = 1e-7) -> None:
    ours, theirs = list(np.asarray(ours, complex)), list(np.asarray(theirs, complex))
    assert len(ours) == len(theirs), (ours, theirs)
    for r in theirs:
        k = int(np.argmin([abs(r - o) for o in ours]))
        assert abs(ours.pop(k) - r) < atol, (r, ours)


@pytest.mark.parametrize("name", NAMES)
def test_every_model_offers_the_interface_with_consistent_names_and_sizes(name):
    model = MODELS[name]
    assert isinstance(model, LTIModel)
    assert isinstance(model.input_names, tuple) and isinstance(model.output_names, tuple)
    assert (len(model.input_names), len(model.output_names)) == (model.n_inputs, model.n_outputs)
    assert model.Ts == (None if name == "statespace-continuous" else TS)
    provenance = Provenance(method="test")
    stamped = model.with_provenance(provenance)
    assert type(stamped) is type(model) and stamped.provenance == provenance and model.provenance is None


@pytest.mark.parametrize("name", NAMES)
def test_freqresp_is_a_frequency_response_that_matches_scipy(name):
    model = MODELS[name]
    fr = model.freqresp(OMEGA)
    assert isinstance(fr, FrequencyResponse)
    assert fr.response.shape == (OMEGA.size, model.n_outputs, model.n_inputs)
    np.testing.assert_array_equal(fr.omega, OMEGA)
    np.testing.assert_allclose(fr.response, _scipy_response(_oracle_system(model), OMEGA), rtol=1e-9, atol=1e-12)
    if _has_covariance(model):
        assert fr.covariance.shape == (OMEGA.size, model.n_outputs, model.n_inputs, 2, 2)
        assert np.all(np.linalg.eigvalsh(fr.covariance) > -1e-15)
        assert np.all(fr.std_magnitude > 0)
    else:
        assert fr.covariance is None


@pytest.mark.parametrize("name", [n for n in NAMES if n != "statespace-continuous"])
@pytest.mark.parametrize("kind", ["step", "impulse"])
def test_step_and_impulse_match_scipy_dstep_and_dimpulse(name, kind):
    model = MODELS[name]
    response = getattr(model, kind)(N)
    assert isinstance(response, TimeResponse)
    assert response.y.shape == (N, model.n_outputs, model.n_inputs)
    _, theirs = (signal.dstep if kind == "step" else signal.dimpulse)(_oracle_system(model), n=N)
    np.testing.assert_allclose(response.t, np.arange(N) * TS)
    np.testing.assert_allclose(response.y, np.stack(theirs, axis=-1), rtol=1e-9, atol=1e-12)
    assert (response.std is None) == (not _has_covariance(model))


@pytest.mark.parametrize("name", [n for n in NAMES if _has_covariance(MODELS[n])])
@pytest.mark.parametrize("kind", ["step", "impulse"])
def test_time_response_std_is_the_delta_method_with_finite_differences(name, kind):
    model = MODELS[name]
    theta, cov, rebuild = _theta_and_rebuild(model)
    cols = []
    for k in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[k]))
        up, down = theta.copy(), theta.copy()
        up[k] += h
        down[k] -= h
        cols.append((getattr(rebuild(up), kind)(N).y - getattr(rebuild(down), kind)(N).y) / (2 * h))
    J = np.stack(cols, axis=-1)  # (N, l, m, d)
    expected = np.sqrt(np.einsum("...i,ij,...j->...", J, cov, J))
    np.testing.assert_allclose(getattr(model, kind)(N).std, expected, rtol=1e-5, atol=1e-10)


def test_continuous_step_and_impulse_match_scipy_lsim_and_impulse():
    model = MODELS["statespace-continuous"]
    t = np.arange(60) * 0.05
    step, impulse = model.step(t=t), model.impulse(t=t)
    sys = _oracle_system(model)
    for j in range(model.n_inputs):
        sub = signal.StateSpace(sys.A, sys.B[:, [j]], sys.C, sys.D[:, [j]])
        np.testing.assert_allclose(step.y[:, :, j], signal.lsim(sub, np.ones(t.size), t)[1], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(impulse.y[:, :, j], signal.impulse(sub, T=t)[1], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_dcgain_is_the_frequency_response_at_zero(name):
    model = MODELS[name]
    if isinstance(model, UncertainTransferFunction):
        # the mean carries a second-order term of the covariance: without covariance it is G(1)
        model = dataclasses.replace(model, covariance=np.zeros_like(model.covariance))
    gain = model.dcgain()
    assert gain.shape == (model.n_outputs, model.n_inputs)
    np.testing.assert_allclose(gain, model.freqresp([0.0]).response[0].real, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", NAMES)
def test_poles_are_the_roots_of_the_denominators(name):
    model = MODELS[name]
    if isinstance(model, StateSpace):
        _, den = signal.ss2tf(np.asarray(model.A), np.asarray(model.B), np.asarray(model.C),
                              np.asarray(model.D))
        _same_roots(model.poles(), np.roots(den))
    elif isinstance(model, UncertainTransferFunction):
        _same_roots(model.poles(), np.roots(model.den))
    else:
        # the realization's eigenvalues: the roots of A F (one F here) and the origin poles of the delays
        _same_roots(model.poles(), np.linalg.eigvals(model.to_statespace().A))
        poles = model.poles()
        _same_roots(poles[np.abs(poles) > 1e-9], np.roots(np.convolve(model.a, model.f[0])))


@pytest.mark.parametrize("name", NAMES)
def test_to_control_keeps_response_names_and_time_base(name):
    model = MODELS[name]
    sys = model.to_control()
    assert sys.dt == (0 if model.Ts is None else model.Ts)
    assert sys.input_labels == list(model.input_names) and sys.output_labels == list(model.output_names)
    theirs = np.asarray(sys.frequency_response(OMEGA).complex).reshape(model.n_outputs, model.n_inputs, -1)
    np.testing.assert_allclose(model.freqresp(OMEGA).response, np.moveaxis(theirs, -1, 0), rtol=1e-9, atol=1e-12)
    if isinstance(model, StateSpace):
        back = StateSpace.from_control(sys)
        for M in "ABCD":
            np.testing.assert_array_equal(getattr(back, M), getattr(model, M))
        assert back.Ts == model.Ts and back.input_names == model.input_names


@pytest.mark.parametrize("name", NAMES)
def test_to_scipy_keeps_response_and_time_base(name):
    model = MODELS[name]
    sys = model.to_scipy()
    assert isinstance(sys, signal.dlti if model.Ts is not None else signal.lti)
    assert getattr(sys, "dt", None) == model.Ts
    np.testing.assert_allclose(_scipy_response(sys, OMEGA), model.freqresp(OMEGA).response, rtol=1e-9, atol=1e-12)
    if isinstance(model, StateSpace):
        back = StateSpace.from_scipy(sys)
        for M in "ABCD":
            np.testing.assert_array_equal(getattr(back, M), getattr(model, M))


def test_polynomial_models_spell_their_output_names_like_every_model():
    model = ARX(a=[1.0, -0.5], b=[[1.0]], output_names=["level"])
    assert model.output_names == ("level",)
    assert model.with_names(output_names=["flow"]).output_names == ("flow",)
    assert PolynomialModel.from_dict(model.to_dict()).output_names == ("level",)
    with pytest.raises(DataError, match="2 names for 1"):
        ARX(a=[1.0, -0.5], b=[[1.0]], output_names=["a", "b"])


def test_an_uncertain_transfer_function_is_siso_with_the_covariance_of_its_coefficients():
    with pytest.raises(ModelError, match="SISO"):
        UncertainTransferFunction(np.ones(1), np.ones(1), np.eye(2), 1.0, ("u", "v"), ("y",))
    with pytest.raises(ModelError, match=r"covariance \(3, 3\)"):
        UncertainTransferFunction(np.ones(1), np.ones(2), np.eye(2), 1.0)


def test_a_sparse_state_space_model_has_the_impulse_and_frequency_response_of_its_dense_copy():
    import scipy.sparse as sp

    dense = MODELS["statespace-discrete"]
    sparse = StateSpace(sp.csr_array(dense.A), sp.csr_array(dense.B), sp.csr_array(dense.C), dense.D, Ts=TS)
    np.testing.assert_allclose(sparse.impulse(N).y, dense.impulse(N).y, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(sparse.freqresp(OMEGA).response, dense.freqresp(OMEGA).response, rtol=1e-13)
