"""SSARX: consistent under feedback where MOESP is not; the one-pass paths equal the Hankel reference."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.errors import ModelError, PlantwiseWarning
from plantwise.identify import moesp, ssarx
from plantwise.linalg import Execution
from plantwise.models import StateSpace

# Second-order plant in innovations form (poles 0.9 and 0.7), DC gain 6.
A = np.array([[1.6, -0.63], [1.0, 0.0]])
B = np.array([[1.0], [0.0]])
C = np.array([[0.1, 0.08]])
K = np.array([[0.8], [0.3]])
TRUE_POLES = np.sort_complex(np.array([0.7, 0.9], dtype=complex))


def closed_loop(N: int, seed: int, kp: float = 0.05, ki: float = 0.01, delay: bool = True) -> IOData:
    """The plant under a PI controller on (r - y), y read one sample late or (delay=False) at once.

    Noise e enters the plant before the feedback. Simulated as one LTI system from (r, e) to
    (y, u) with states [x, y(t-1), integral].
    """
    rng = np.random.default_rng(seed)
    r = np.where(np.cumsum(rng.random(N) < 0.05) % 2 == 0, 1.0, -1.0)
    e = 0.3 * rng.standard_normal(N)
    g = kp + ki
    z2, row = np.zeros((1, 2)), lambda *v: np.array([v], dtype=float)  # noqa: E731
    if delay:  # u = g (r - d) + ki I, d = y(t-1), I+ = I + r - d
        F = np.block([[A, -g * B, ki * B], [C, row(0, 0)], [z2, row(-1, 1)]])
        G = np.block([[g * B, K], [row(0, 1)], [row(1, 0)]])
        H = np.block([[C, row(0, 0)], [z2, row(-g, ki)]])
        J = np.array([[0.0, 1.0], [g, 0.0]])
    else:  # u = g (r - y) + ki I, y = C x + e, I+ = I + r - y
        F = np.block([[A - g * B @ C, ki * B], [-C, row(1)]])
        G = np.block([[g * B, K - g * B], [row(1, -1)]])
        H = np.block([[C, row(0)], [-g * C, row(ki)]])
        J = np.array([[0.0, 1.0], [g, -g]])
    yu = StateSpace(F, G, H, J).simulate(np.column_stack([r, e]))
    return IOData(yu[:, :1], yu[:, 1:])


def _pole_error(fit) -> float:
    return float(np.max(np.abs(np.sort_complex(fit.model.poles()) - TRUE_POLES)))


@pytest.mark.parametrize("delay", [True, False])
def test_ssarx_is_consistent_under_feedback_where_moesp_is_biased(delay):
    # 8 runs at N = 4e4: SSARX's pole errors shrink like 1/sqrt(N) (about 0.01 here), MOESP's
    # stay near 0.19 whatever N (the feedback correlates U_f with the past noise).
    cl, mo = [], []
    for seed in range(8):
        data = closed_loop(40_000, seed, delay=delay)
        cl.append(_pole_error(ssarx(data, 2, horizon=10, feedthrough=delay)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PlantwiseWarning)
            mo.append(_pole_error(moesp(data, 2, horizon=10, input_estimate="moesp")))
    assert np.median(cl) < 0.02, cl
    assert np.median(mo) > 0.1, mo


def test_ssarx_bias_vanishes_as_the_record_grows():
    errors = {N: np.median([_pole_error(ssarx(closed_loop(N, s), 2, horizon=10)) for s in range(6)])
              for N in (2_000, 50_000)}
    assert errors[50_000] < errors[2_000] / 3, errors


def test_ssarx_recovers_the_innovations_form_and_its_noise():
    data = closed_loop(100_000, 3)
    fit = ssarx(data, 2, horizon=20)
    np.testing.assert_allclose(fit.noise_covariance, [[0.09]], rtol=0.03)
    assert _pole_error(fit) < 0.005
    dc = fit.model.freqresp(np.array([0.0])).response.ravel()[0].real
    assert dc == pytest.approx(6.0, rel=0.02)
    assert fit.covariance is not None  # B, D refitted in predictor form, with their covariance


@pytest.mark.parametrize("method", ["gram", "tsqr"])
def test_ssarx_on_the_one_pass_factor_equals_the_explicit_hankel_implementation(method):
    data = IOData.merge(closed_loop(3000, 4), closed_loop(2000, 5))
    ref = ssarx(data, 2, horizon=6, method="hankel")
    fit = ssarx(data, 2, horizon=6, method=method, execution=Execution(chunk_size=211))
    np.testing.assert_allclose(fit.diagnostics["canonical_correlations"], ref.diagnostics["canonical_correlations"],
                               rtol=1e-8)
    omega = np.linspace(0, np.pi, 5)
    np.testing.assert_allclose(fit.model.freqresp(omega).response, ref.model.freqresp(omega).response,
                               rtol=1e-7, atol=1e-10)


def test_ssarx_chooses_the_order_from_the_canonical_correlations():
    rng = np.random.default_rng(1)
    u, e = rng.standard_normal((50_000, 1)), 0.3 * rng.standard_normal((50_000, 1))
    y = StateSpace(A, np.hstack([B, K]), C, np.array([[0.0, 1.0]])).simulate(np.hstack([u, e]))
    assert ssarx(IOData(y, u), horizon=10).order == 2


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"horizon": 1}, "horizon >= 2"),
    ({"method": "svd"}, "method must be one of"),
    ({"input_estimate": "moesp"}, "input_estimate must be"),
])
def test_ssarx_rejects_bad_options(kwargs, fragment):
    with pytest.raises(ModelError, match=fragment):
        ssarx(closed_loop(500, 7), 2, **kwargs)


def test_ssarx_keeps_an_integrating_unit_with_small_noise_under_control():
    # A house header of the demo plant under pressure control: p+ = p + k (SF - F) + e, e of std
    # 0.004 beside flows of std 80. A VARX over the whole window is ill-determined along the unit's
    # own equation and put the pole at 0.984 (gain ratio -1.065); with its lag chosen by AIC SSARX
    # finds the integrator.
    from plantwise.workflows.steam_network import closed_loop_record, network_spec, steam_network
    from plantwise.workflows.steps import boundary_datasets

    spec = network_spec(houses=10, seed=0)
    data = boundary_datasets(steam_network(spec), closed_loop_record(spec, 30_000, seed=7), ["h1_header"])["h1_header"]
    with warnings.catch_warnings():  # the controller ties the past flows together; A on the unit circle
        warnings.simplefilter("ignore", PlantwiseWarning)
        fit = ssarx(data, 1, horizon=10, feedthrough=False)
    g = fit.model.freqresp(np.array([0.01])).response[0, 0]
    assert abs(fit.model.poles()[0] - 1.0) < 0.003
    assert float((g[0] / g[1]).real) == pytest.approx(-1.0, abs=0.01)
