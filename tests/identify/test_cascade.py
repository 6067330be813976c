"""Tests of cascade identification (seed Sec. 2.9): cascade form, Methods 1 and 2, baselines, V, PEM."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from plantwise.data import IOData
from plantwise.errors import DataError, StructureError
from plantwise.identify.cascade import (
    CascadeModel,
    cascade_criterion,
    cascade_form_residual,
    cascade_hinf,
    cascade_method1,
    cascade_method2,
    cascade_realization,
    cascade_simo,
    cascade_two_step,
    is_cascade_form,
    refine_cascade,
)
from plantwise.models import StateSpace

OMEGA = np.linspace(0.01, np.pi, 64)


def tf(num: list[float], den: list[float]) -> StateSpace:
    return StateSpace(*signal.tf2ss(num, den), Ts=1.0)


def freq(g: StateSpace) -> np.ndarray:
    return g.freqresp(OMEGA).response[:, 0, 0]


def tf_freq(num: list[float], den: list[float]) -> np.ndarray:
    """Oracle: the transfer function evaluated by polynomials, independent of StateSpace."""
    z = np.exp(1j * OMEGA)
    return np.polyval(num, z) / np.polyval(den, z)


G1_HIGH = ([1.0, -0.1], list(np.polymul([1, 0.6], [1, -0.8])))
G2_HIGH = ([1.0], [1.0, -0.5, 0.5])
G1_LOW = ([0.3], [1.0, -0.7])
G2_LOW = ([0.5], [1.0, -0.6])


def cascade_data(g1: tuple, g2: tuple, n: int = 400, noise: float = 0.0, seed: int = 0) -> IOData:
    """Simulated by scipy's lfilter (independent of the module's realization)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y1 = signal.lfilter(np.r_[np.zeros(len(g1[1]) - len(g1[0])), g1[0]], g1[1], u)
    y2 = signal.lfilter(np.r_[np.zeros(len(g2[1]) - len(g2[0])), g2[0]], g2[1], y1)
    y = np.column_stack([y1, y2]) + noise * rng.standard_normal((n, 2))
    return IOData(y, u[:, None])


def test_cascade_realization_is_in_cascade_form_and_reproduces_g2_g1() -> None:
    g1, g2 = tf(*G1_HIGH), tf(*G2_HIGH)
    sys = cascade_realization(g1, g2)
    assert is_cascade_form(sys, 2)
    G = sys.freqresp(OMEGA).response[:, :, 0]
    np.testing.assert_allclose(G[:, 0], tf_freq(*G1_HIGH), atol=1e-12)
    np.testing.assert_allclose(G[:, 1], tf_freq(*G1_HIGH) * tf_freq(*G2_HIGH), atol=1e-12)


def test_form_check_detects_a_mixed_realization() -> None:
    sys = cascade_realization(tf(*G1_HIGH), tf(*G2_HIGH))
    T = np.eye(4) + 0.3 * np.ones((4, 4))
    mixed = sys.similarity_transform(T)
    assert not is_cascade_form(mixed, 2)
    assert cascade_form_residual(mixed, 2)["A21"] > 1e-3


def test_method1_recovers_higher_order_subsystems_on_noise_free_data() -> None:
    data = cascade_data(G1_HIGH, G2_HIGH)
    model = cascade_method1(data, (2, 4)).model
    np.testing.assert_allclose(freq(model.g1), tf_freq(*G1_HIGH), atol=1e-6)
    np.testing.assert_allclose(freq(model.g2), tf_freq(*G2_HIGH), atol=1e-6)


def test_method1_transform_brings_g3_to_cascade_form() -> None:
    data = cascade_data(G1_HIGH, G2_HIGH)
    estimate = cascade_method1(data, (2, 4))
    from plantwise.identify import moesp

    g3 = moesp(IOData(data.y[:, [1]], data.u), 4, horizon=10, method="hankel", feedthrough=False,
               stochastic=False).model
    T = estimate.transform
    A = np.linalg.solve(T, np.asarray(g3.A) @ T)
    C = np.asarray(g3.C) @ T
    assert np.max(np.abs(A[2:, :2])) < 1e-10  # lower-left block
    assert np.max(np.abs(C[0, 2:])) < 1e-10  # y2 does not see x1
    s = np.linalg.svd(A[:2, 2:], compute_uv=False)
    assert s[1] < 1e-6 * s[0]  # B2 C1 has rank one (to the optimizer tolerance)
    assert is_cascade_form(estimate.model.realization(), 2)


def test_method1_first_order_subsystems_noise_free() -> None:
    data = cascade_data(G1_LOW, G2_LOW)
    model = cascade_method1(data, (1, 2)).model
    np.testing.assert_allclose(freq(model.g1), tf_freq(*G1_LOW), atol=1e-6)
    np.testing.assert_allclose(freq(model.g2), tf_freq(*G2_LOW), atol=1e-6)


def test_method2_recovers_first_order_subsystems_on_noise_free_data() -> None:
    data = cascade_data(G1_LOW, G2_LOW)
    model = cascade_method2(data, (1, 2)).model
    np.testing.assert_allclose(freq(model.g1), tf_freq(*G1_LOW), atol=1e-6)
    np.testing.assert_allclose(freq(model.g2), tf_freq(*G2_LOW), atol=1e-6)
    assert is_cascade_form(model.realization(), 1)


def test_method2_refuses_a_second_subsystem_of_order_above_one() -> None:
    data = cascade_data(G1_HIGH, G2_HIGH)
    with pytest.raises(StructureError, match="first-order second subsystem"):
        cascade_method2(data, (2, 4))


def test_orders_that_do_not_add_up_are_rejected() -> None:
    data = cascade_data(G1_LOW, G2_LOW)
    with pytest.raises(StructureError, match="do not add up"):
        cascade_method1(data, (2, 2))
    with pytest.raises(StructureError, match="do not add up"):
        cascade_method2(data, (3, 2))


def test_non_cascade_data_are_reported_with_the_residual() -> None:
    rng = np.random.default_rng(3)
    u = rng.standard_normal(400)
    y1 = signal.lfilter([0, 0.3], [1, -0.7], u)
    y2 = signal.lfilter([0, 0, 1.0], np.polymul([1, 0.5], [1, -0.2]), u)  # not through G1
    with pytest.raises(StructureError, match=r"no cascade realization fits.*criterion \(8\) is"):
        cascade_method1(IOData(np.column_stack([y1, y2]), u[:, None]), (1, 2))


def test_data_with_one_output_are_rejected() -> None:
    data = cascade_data(G1_LOW, G2_LOW)
    with pytest.raises(DataError, match="two outputs"):
        cascade_method1(IOData(data.y[:, [0]], data.u), (1, 2))


def test_baselines_recover_g2_on_noise_free_data() -> None:
    data = cascade_data(G1_HIGH, G2_HIGH)
    for estimate in (cascade_two_step(data, (2, 2)), cascade_two_step(data, (2, 2), u2="output"),
                     cascade_hinf(data, (2, 4))):
        np.testing.assert_allclose(freq(estimate.model.g2), tf_freq(*G2_HIGH), atol=1e-6)
    simo = cascade_simo(data, 4)
    assert cascade_criterion(simo, data) < 1e-16


def test_criterion_v_matches_its_definition() -> None:
    data = cascade_data(G1_LOW, G2_LOW, noise=0.1, seed=5)
    model = CascadeModel(tf(*G1_LOW), tf(*G2_LOW))
    # oracle: noise-free outputs by lfilter, V = mean squared error summed over both outputs
    clean = cascade_data(G1_LOW, G2_LOW, seed=5).y
    expected = np.sum((data.y - clean) ** 2) / data.n_samples
    assert cascade_criterion(model, data) == pytest.approx(expected, rel=1e-10)


def test_pem_refinement_does_not_worsen_the_criterion() -> None:
    data = cascade_data(G1_HIGH, G2_HIGH, n=500, noise=1.0, seed=2)
    start = cascade_method1(data, (2, 4))
    refined = refine_cascade(start, data)
    assert refined.provenance.method == "cascade_method1" and refined.provenance.options["refine"] is True
    lam = start.noise_variances
    def crit(m) -> float:
        e = data.y - m.model.simulate(data.u)
        return float(np.sum(e[:, 0] ** 2) / lam[0] + np.sum(e[:, 1] ** 2) / lam[1])
    assert crit(refined) <= crit(start) + 1e-9


def test_method1_on_noisy_data_is_close_to_the_truth_on_average() -> None:
    """A small Monte Carlo: the mean of Method 1's G2 responses is within 20 % (relative RMS)."""
    G2 = tf_freq(*G2_HIGH)
    responses = [freq(cascade_method1(cascade_data(G1_HIGH, G2_HIGH, n=500, noise=0.3, seed=s), (2, 4),
                                      ).model.g2) for s in range(4)]
    mean = np.mean(responses, axis=0)
    assert np.sqrt(np.mean(np.abs(mean - G2) ** 2) / np.mean(np.abs(G2) ** 2)) < 0.2


def test_method2_recovers_g2_of_the_noise_free_linearized_double_tank() -> None:
    """Johansson (2000) tanks 3 -> 1 linearized at h3 = 1.8, h1 = 12.4 cm, each subsystem ZOH at Ts = 1 s."""
    A, a, g, kc, k, h3, h1 = 28.0, 0.071, 981.0, 0.5, 3.33, 1.8, 12.4
    T3, T1 = A / a * np.sqrt(2 * h3 / g), A / a * np.sqrt(2 * h1 / g)
    def zoh(num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
        b, a_, _ = signal.cont2discrete((num, den), 1.0, method="zoh")
        return list(np.trim_zeros(np.ravel(b), "f")), list(a_)

    g1, g2 = zoh([kc * k * T3 / A], [T3, 1.0]), zoh([T1 / T3], [T1, 1.0])
    data = cascade_data(g1, g2, n=300)
    model = cascade_method2(data, (1, 2)).model
    np.testing.assert_allclose(freq(model.g2), tf_freq(*g2), atol=1e-6)
    np.testing.assert_allclose(freq(model.g1), tf_freq(*g1), atol=1e-6)


@pytest.mark.parametrize("name, structure, options", [
    ("cascade_method1", (1, 2), {}), ("cascade_method2", (1, 2), {}), ("cascade_two_step", (1, 1), {}),
    ("cascade_simo", 2, {}), ("cascade_hinf", (1, 2), {}), ("cascade_method1", (1, 2), {"refine": True}),
])
def test_every_cascade_method_is_a_registered_estimate_with_full_provenance(name, structure, options) -> None:
    from plantwise.identify.registry import ESTIMATORS

    clean = cascade_data(G1_LOW, G2_LOW, seed=4)
    data = IOData(clean.y + 0.05 * np.random.default_rng(9).standard_normal(clean.y.shape), clean.u,
                  output_names=["level1", "level2"], input_names=["valve"])
    estimate = ESTIMATORS[name](data, structure, **options)
    p = estimate.provenance
    assert (p.method, p.data_fingerprint, p.n_samples) == (name, data.fingerprint(), data.n_samples)
    # oracle: the output errors by scipy's lfilter of the estimated subsystems' transfer functions
    realization = estimate.model.realization()
    num, den = signal.ss2tf(*(np.asarray(M) for M in (realization.A, realization.B, realization.C,
                                                      realization.D)))
    errors = data.y - np.column_stack([signal.lfilter(num[k], den, data.u[:, 0]) for k in range(2)])
    assert p.loss == pytest.approx(float(np.linalg.det(errors.T @ errors / data.n_samples)), rel=1e-6)
    assert estimate.model.g1.provenance is p
    assert realization.output_names == ("level1", "level2") and realization.input_names == ("valve",)
    if name != "cascade_simo":
        assert estimate.model.g2.provenance is p
        assert estimate.model.g2.input_names == ("level1",)
        np.testing.assert_allclose(freq(estimate.model.g2), tf_freq(*G2_LOW), atol=0.05)
    assert cascade_criterion(estimate, data) == pytest.approx(np.sum(errors**2) / data.n_samples, rel=1e-6)


def test_arrays_give_the_same_cascade_as_iodata() -> None:
    data = cascade_data(G1_LOW, G2_LOW, noise=0.05, seed=6)
    a, b = cascade_method1(data, (1, 2)), cascade_method1((data.y, data.u), (1, 2))
    np.testing.assert_allclose(freq(a.model.g2), freq(b.model.g2), atol=1e-12)


def test_orders_must_be_a_pair() -> None:
    with pytest.raises(StructureError, match=r"orders must be a pair \(n1, n3\)"):
        cascade_method1(cascade_data(G1_LOW, G2_LOW), 2)
