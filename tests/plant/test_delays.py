"""Dead times carried exactly through models and the plant's interconnection.

Oracles: a co-simulation with history buffers (tests/support/cosim.py, written apart from the
shift-register absorption), and the frequency-domain interconnection with explicit delay
operators e^{-j w d} solved at each frequency.
"""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.errors import AlgebraicLoopError, ModelError
from plantwise.models import ARX, StateSpace
from plantwise.plant import Plant
from support.cosim import cosimulate_with_delays


def _steam_pipe_loop(loop_delay: int = 3) -> Plant:
    """A tank, a pipe with transport delay into a second tank, and a controller with feedthrough
    closing the loop on the second tank's level; ``loop_delay`` is the controller's output delay."""
    p = Plant(Ts=1.0)
    p.add_input("r", "d")
    p.add_submodel("tank1", StateSpace([[0.9]], [[0.2, 0.1]], [[1.0]], input_names=["q", "d"],
                                       output_names=["h"]))
    p.add_submodel("pipe", StateSpace([[0.6, 0.1], [0.0, 0.5]], [[1.0], [0.3]], [[0.4, 0.2]], D=[[0.1]],
                                      input_names=["h_in"], output_names=["f"], input_delay=[7]))
    p.add_submodel("tank2", ARX(a=[1, -0.7], b=[[0.5, 0.2]], nk=2, input_names=["f"], output_names=["h"]))
    p.add_submodel("pi", StateSpace([[1.0]], [[0.05]], [[0.3]], D=[[0.8]], input_names=["e"], output_names=["q"],
                                    output_delay=[loop_delay]))
    p.connect("tank1.q", "pi.q")
    p.connect("tank1.d", "d")
    p.connect("pipe.h_in", "tank1.h")
    p.connect("tank2.f", "pipe.f")
    p.connect("pi.e", "r - tank2.h")
    p.add_output("level", "tank2.h")
    p.add_output("flow", "pipe.f")
    return p


def test_the_global_model_with_delays_reproduces_the_co_simulation():
    plant = _steam_pipe_loop()
    w = np.random.default_rng(0).standard_normal((300, 2))
    model = plant.global_model()
    own = sum(plant[name].model.n_states for name in plant.active_submodels)
    assert model.n_states == own + 7 + 3 == plant.n_states  # the units' own states, then 7 + 3 delay states
    assert model.state_names[-10:][0] == "pipe.h_in.delay1"
    z = model.simulate(w)
    reference = cosimulate_with_delays(plant, w)
    assert np.max(np.abs(z - reference)) <= 1e-9 * np.max(np.abs(reference))


def test_the_global_frequency_response_is_the_interconnection_with_explicit_delay_operators():
    plant = _steam_pipe_loop()
    conn = plant.interconnection()
    omega = np.linspace(0.01, 3.0, 25)
    units = [plant[name] for name in plant.active_submodels]
    G_units = [u.model.to_statespace() if isinstance(u.model, ARX) else u.model for u in units]
    L_zw, L_zy, L_uw, L_uy = (M.toarray() for M in (conn.L_zw, conn.L_zy, conn.L_uw, conn.L_uy))
    got = plant.global_model().freqresp(omega).response
    for k, w in enumerate(omega):
        blocks = []
        for g in G_units:
            rational = g.delay_free().freqresp([w]).response[0]
            blocks.append(rational * np.exp(-1j * w * np.add.outer(g.output_delay, g.input_delay)))
        G = np.zeros((sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)), complex)
        r = c = 0
        for b in blocks:
            G[r:r + b.shape[0], c:c + b.shape[1]] = b
            r, c = r + b.shape[0], c + b.shape[1]
        y = np.linalg.solve(np.eye(G.shape[0]) - G @ L_uy, G @ L_uw)
        np.testing.assert_allclose(got[k], L_zw + L_zy @ y, rtol=1e-9, atol=1e-12)


def test_a_loop_closed_through_feedthrough_with_zero_delay_is_an_algebraic_loop():
    plant = _steam_pipe_loop()
    plant.replace_submodel("pipe", plant["pipe"].model.with_delays(None))
    plant.replace_submodel("tank2", StateSpace([[0.7]], [[0.5]], [[1.0]], D=[[-1.25]], input_names=["f"],
                                               output_names=["h"]))
    plant.replace_submodel("tank1", StateSpace([[0.9]], [[0.2, 0.1]], [[1.0]], D=[[10.0, 0.0]],
                                               input_names=["q", "d"], output_names=["h"]))
    plant.global_model()  # loop gain 1 through the feedthroughs: the controller's delay of 3 samples breaks it
    plant.replace_submodel("pi", plant["pi"].model.with_delays(output_delay=0))
    with pytest.raises(AlgebraicLoopError):
        plant.global_model()


def test_plants_with_delays_round_trip_through_their_description(tmp_path):
    import json

    from plantwise.store import ModelStore, to_document

    plant = _steam_pipe_loop()
    with ModelStore(tmp_path / "m.db") as store:
        store.put("loop", plant)
        back = store.get("loop")
    assert json.dumps(to_document(back)) == json.dumps(to_document(plant))
    assert back["pipe"].model.input_delay.tolist() == [7]
    w = np.random.default_rng(1).standard_normal((50, 2))
    np.testing.assert_array_equal(back.global_model().simulate(w), plant.global_model().simulate(w))


def test_delays_are_checked():
    with pytest.raises(ModelError, match="whole numbers of samples"):
        StateSpace([[0.5]], [[1.0]], [[1.0]], input_delay=[1.5])
    with pytest.raises(ModelError, match="one per channel"):
        StateSpace([[0.5]], [[1.0]], [[1.0]], input_delay=[1, 2])
    with pytest.raises(ModelError, match="discretize it first"):
        StateSpace([[-0.5]], [[1.0]], [[1.0]], Ts=None, output_delay=2)
    with pytest.raises(ModelError, match="10\\^6 samples"):
        StateSpace([[0.5]], [[1.0]], [[1.0]], input_delay=10**7)


def test_reduction_keeps_the_delays_outside_the_reduced_dynamics():
    from plantwise.reduce import balanced_truncation

    rng = np.random.default_rng(2)
    A = np.diag([0.9, 0.5, 0.2, -0.3]) + 0.05 * rng.standard_normal((4, 4))
    g = StateSpace(A, rng.standard_normal((4, 2)), rng.standard_normal((1, 4)), input_delay=[4, 0], output_delay=[2])
    result = balanced_truncation(g, 2)
    plain = balanced_truncation(g.delay_free(), 2)
    assert result.model.input_delay.tolist() == [4, 0] and result.model.output_delay.tolist() == [2]
    assert result.model.n_states == 2
    np.testing.assert_array_equal(result.model.A, plain.model.A)
    np.testing.assert_array_equal(result.hsv, plain.hsv)
    # Input delays differ per channel, so the error is not the delay-free one; the bound still holds.
    omega = np.linspace(0.0, np.pi, 64)
    error = g.freqresp(omega).response - result.model.freqresp(omega).response
    assert np.max(np.linalg.norm(error, ord=2, axis=(1, 2))) <= result.error_bound


def test_fault_detection_residuals_see_the_delays():
    """On noise-free data of the delayed plant, each unit's residual is zero after the start-up; with its
    delays ignored it is not."""
    from plantwise.detect import unit_residuals

    plant = _steam_pipe_loop()
    w = np.random.default_rng(3).standard_normal((400, 2))
    plant.add_output("tank1_h", "tank1.h")
    plant.add_output("pi_q", "pi.q")
    y = plant.global_model().simulate(w)
    signals = {"r": w[:, 0], "d": w[:, 1], "tank2.h": y[:, 0], "pipe.f": y[:, 1], "tank1.h": y[:, 2],
               "pi.q": y[:, 3]}
    gen = unit_residuals(plant, {name: 1e-3 for name in signals})
    r, _ = gen.run(np.column_stack([signals[n] for n in gen.signals]))
    assert np.max(np.abs(r[50:])) < 1e-6 * np.max(np.abs(y))
    plant.replace_submodel("pipe", plant["pipe"].model.delay_free())
    r, _ = unit_residuals(plant, {name: 1e-3 for name in signals}).run(
        np.column_stack([signals[n] for n in gen.signals]))
    assert np.max(np.abs(r[50:])) > 1e-2 * np.max(np.abs(y))


def test_parallel_units_with_delays_are_reduced_with_their_delays_kept_outside():
    from plantwise.reduce import structured_reduction

    rng = np.random.default_rng(0)
    p = Plant(Ts=1.0)
    p.add_input("w")
    for k in range(3):
        A = np.diag([0.9, 0.6, 0.3]) + 0.02 * rng.standard_normal((3, 3))
        p.add_submodel(f"b{k}", StateSpace(A, rng.standard_normal((3, 1)), rng.standard_normal((1, 3)),
                                           input_names=["u"], output_names=["y"], input_delay=[k + 1]))
        p.connect(f"b{k}.u", "w")
    p.add_submodel("hdr", StateSpace([[0.8]], [[0.1]], [[1.0]], input_names=["s"], output_names=["p"]))
    p.connect("hdr.s", "sum(b*.y)")
    p.add_output("z", "hdr.p")
    result = structured_reduction(p, {"g": ["b0", "b1", "b2"]}, 4)
    assert result.groups["g"].input_delay.tolist() == [1, 2, 3] and result.groups["g"].n_states == 4
    full = p.global_model()
    assert (full.n_states, result.model.n_states) == (9 + 1 + 6, 4 + 1 + 6)
    omega = np.linspace(0.0, np.pi, 200)
    error = np.max(np.abs(full.freqresp(omega).response - result.model.freqresp(omega).response))
    assert error <= result.error_bound


def test_merging_estimates_of_a_delayed_unit_keeps_the_delay():
    from plantwise.combine import merge
    from plantwise.identify import arx, estimate_delay

    rng = np.random.default_rng(4)
    estimates = []
    for _ in range(2):
        u = np.repeat(rng.choice([-1.0, 1.0], 300), 5)
        y = np.zeros(u.size)
        for t in range(6, u.size):
            y[t] = 0.7 * y[t - 1] + 0.5 * u[t - 6]
        data = (y + 0.05 * rng.standard_normal(u.size), u)
        found = estimate_delay(data, max_delay=10)
        estimates.append(arx(data, (1, [1], [found.nk])).model)
    assert [list(m.nk) for m in estimates] == [[6], [6]]
    merged = merge(estimates).model
    assert list(merged.nk) == [6]
    np.testing.assert_allclose([merged.a[1], merged.b[0][0]], [-0.7, 0.5], atol=0.02)
