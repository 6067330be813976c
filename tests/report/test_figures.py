"""Report figures: what they draw, checked against independently computed values."""

from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from plantwise.data import IOData
from plantwise.detect import Alarm
from plantwise.errors import DataError, MissingDependencyError, ModelError, StructureError
from plantwise.identify import arx
from plantwise.models import ARX, StateSpace, UncertainTransferFunction, nrmse_fit
from plantwise.plant import Plant
from plantwise.report import figures
from plantwise.workflows import boiler_house

TS = 0.5
TRUE = ARX(a=[1.0, -1.5, 0.7], b=[[1.0, 0.5]], nk=1, Ts=TS, input_names=["FF"], output_names=["SF"])


def _identified(n: int, seed: int) -> ARX:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 1))
    y = TRUE.simulate(u, e=0.3 * rng.standard_normal(n))
    return arx(IOData(y, u, Ts=TS, input_names=["FF"], output_names=["SF"]), (2, 2, 1)).model


def _band(ax, label: str, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper edge of the fill_between band with this label, at each omega."""
    (collection,) = [c for c in ax.collections if c.get_label() == label]
    vertices = np.concatenate([p.vertices for p in collection.get_paths()])
    lower = np.array([vertices[vertices[:, 0] == w, 1].min() for w in omega])
    upper = np.array([vertices[vertices[:, 0] == w, 1].max() for w in omega])
    return lower, upper


def _line(ax, label: str):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=60)
    return buffer.getvalue()


# ------------------------------------------------------------------ bode
def test_bode_band_of_well_identified_arx_contains_true_response_and_narrows_with_more_data():
    omega = np.logspace(-2, np.log10(np.pi / TS), 60)
    fig = figures.bode({"short": _identified(300, 1), "long": _identified(5000, 2)}, omega=omega)
    mag_ax = fig.axes[0]
    true_mag = np.abs(TRUE.freqresp(omega).response[:, 0, 0])
    lower, upper = _band(mag_ax, "long 95%", omega)
    inside = (lower <= true_mag) & (true_mag <= upper)
    assert inside.mean() >= 0.9
    short_lower, short_upper = _band(mag_ax, "short 95%", omega)
    assert np.mean(short_upper - short_lower) > 2 * np.mean(upper - lower)


def test_bode_band_is_first_order_magnitude_std_from_re_im_covariance():
    model = _identified(500, 3)
    omega = np.array([0.1, 1.0, 3.0])
    fig = figures.bode({"m": model}, omega=omega, confidence=0.95)
    fr = model.freqresp(omega)
    g, cov = fr.response[:, 0, 0], fr.covariance[:, 0, 0]
    grad = np.stack([g.real, g.imag], axis=-1) / np.abs(g)[:, None]
    std = np.sqrt(np.einsum("wi,wij,wj->w", grad, cov, grad))
    lower, upper = _band(fig.axes[0], "m 95%", omega)
    np.testing.assert_allclose(upper, np.abs(g) + 1.959964 * std, rtol=1e-6)


def test_bode_draws_lines_only_for_statespace_with_one_column_per_input_and_stops_at_lowest_nyquist():
    house = boiler_house(Ts=0.25)
    unit = house["boiler1"].model  # inputs FF, p; output SF
    fig = figures.bode({"boiler": unit, "arx": _identified(300, 4)})
    assert len(fig.axes) == 2 * 2  # magnitude + phase, two inputs
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["FF \u2192 SF", "p \u2192 SF"]
    p_axes = fig.axes[1]
    assert [ln.get_label() for ln in p_axes.get_lines() if not ln.get_label().startswith("_")] == ["boiler"]
    assert not p_axes.collections  # the StateSpace has no covariance: no band
    assert _line(fig.axes[0], "boiler").get_xdata().max() == pytest.approx(np.pi / TS)  # the ARX's, Ts 0.5 > 0.25


def test_bode_rejects_what_is_not_a_model():
    with pytest.raises(ModelError, match="'x'"):
        figures.bode({"x": np.eye(2)})
    with pytest.raises(DataError, match="confidence"):
        figures.bode({"m": TRUE}, confidence=1.5)
    with pytest.raises(ModelError, match="'steam'"):
        figures.bode({"m": TRUE}, input_names=["steam"])


# ------------------------------------------------------------------ step responses
def test_step_responses_settle_at_the_dc_gain_with_one_panel_per_channel():
    house = boiler_house(Ts=0.25)
    full = house.global_model()
    fig = figures.step_responses({"plant": full, "arx": TRUE}, n_samples=3000)
    assert len(fig.axes) == full.n_inputs * full.n_outputs  # the ARX channel FF -> SF is shared
    dc = full.dcgain()
    for i, out in enumerate(full.output_names):
        for j, inp in enumerate(full.input_names):
            (ax,) = [a for a in fig.axes if a.get_title() == f"{inp} \u2192 {out}"]
            assert _line(ax, "plant").get_ydata()[-1] == pytest.approx(dc[i, j], rel=1e-3)
    (ax,) = [a for a in fig.axes if a.get_title() == "FF \u2192 SF"]
    assert _line(ax, "arx").get_ydata()[-1] == pytest.approx(1.5 / 0.2, rel=1e-3)  # B(1)/A(1)


# ------------------------------------------------------------------ singular values
def test_figures_draw_an_uncertain_transfer_function_with_its_bands():
    num, den = np.array([0.0, 0.5, 0.2]), np.array([1.0, -1.1, 0.3])
    tf = UncertainTransferFunction(num, den, 1e-4 * np.eye(6), TS, ("w",), ("z",))
    omega = np.array([0.1, 1.0, 3.0])
    fig = figures.bode({"tf": tf}, omega=omega)
    std = tf.freqresp(omega).std_magnitude[:, 0, 0]
    np.testing.assert_allclose(_band(fig.axes[0], "tf 95%", omega)[1], np.abs(tf.freqresp(omega).response[:, 0, 0])
                               + 1.959964 * std, rtol=1e-6)
    fig = figures.step_responses({"tf": tf}, n_samples=20, confidence=0.95)
    (ax,) = fig.axes
    assert ax.get_title() == "w \u2192 z"
    np.testing.assert_allclose(_line(ax, "tf").get_ydata(), signal.lfilter(num, den, np.ones(20)), rtol=1e-12)
    step = tf.step(20)
    lower, upper = _band(ax, "tf 95%", step.t)
    np.testing.assert_allclose(upper, step.y[:, 0, 0] + 1.959964 * step.std[:, 0, 0], rtol=1e-6)


def test_singular_values_mark_the_chosen_order():
    values = [10.0, 5.0, 2.0, 1e-3, 1e-4, 0.0]
    fig = figures.singular_values(values, order=3, title="MOESP")
    ax = fig.axes[0]
    kept = _line(ax, "kept")
    np.testing.assert_array_equal(kept.get_xdata(), [1, 2, 3])
    assert _line(ax, "order 3").get_xdata()[0] == 3.5
    assert ax.get_yscale() == "log" and ax.get_title() == "MOESP"
    with pytest.raises(DataError, match="order"):
        figures.singular_values(values, order=7)


# ------------------------------------------------------------------ reduction
def test_reduced_vs_full_error_curve_equals_independent_difference_of_responses():
    rng = np.random.default_rng(5)
    A = np.diag([0.9, 0.5, -0.3, 0.1])
    B, C = rng.standard_normal((4, 1)), rng.standard_normal((1, 4))
    full = StateSpace(A, B, C, [[0.2]], Ts=TS)
    reduced = StateSpace(A[:2, :2], B[:2], C[:, :2], [[0.2]], Ts=TS)
    omega = np.array([0.05, 0.7, 2.0])
    fig = figures.reduced_vs_full(full, {"r=2": reduced}, omega=omega)
    error = _line(fig.axes[0], "error r=2").get_ydata()
    for k, w in enumerate(omega):
        z = np.exp(1j * w * TS)
        g_full = C @ np.linalg.solve(z * np.eye(4) - A, B) + 0.2
        g_red = C[:, :2] @ np.linalg.solve(z * np.eye(2) - A[:2, :2], B[:2]) + 0.2
        assert error[k] == pytest.approx(abs((g_full - g_red).item()), rel=1e-9)
    assert _line(fig.axes[0], "error r=2").get_linestyle() == "--"
    assert _line(fig.axes[0], "full (n=4)").get_ydata()[0] == pytest.approx(
        abs((C @ np.linalg.solve(np.exp(0.05j * TS) * np.eye(4) - A, B)).item() + 0.2), rel=1e-9)


def test_reduced_vs_full_rejects_a_reduced_model_with_other_channels():
    full = StateSpace([[0.5]], [[1.0, 1.0]], [[1.0]], Ts=TS)
    with pytest.raises(ModelError, match="2 inputs"):
        figures.reduced_vs_full(full, {"bad": StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=TS)})


# ------------------------------------------------------------------ validation
def test_validation_titles_carry_the_nrmse_fit_and_panels_are_capped():
    t = np.arange(200) * TS
    rng = np.random.default_rng(6)
    measured = {f"y{k}": np.sin(0.1 * t + k) + 0.1 * rng.standard_normal(t.size) for k in range(15)}
    simulated = {name: np.sin(0.1 * t + k) for k, name in enumerate(measured)}
    fig = figures.validation(t, measured, simulated, max_panels=12)
    drawn = [ax for ax in fig.axes if ax.get_lines()]
    assert len(drawn) == 12
    assert drawn[0].get_title() == f"y0: fit {nrmse_fit(measured['y0'], simulated['y0']):.1f}%"
    assert fig.get_suptitle() == "first 12 of 15 signals"
    fig = figures.validation(t, {"a": measured["y0"]}, {"a": simulated["y0"]}, fits={"a": 42.0})
    assert fig.axes[0].get_title() == "a: fit 42.0%"


def test_validation_rejects_signals_of_the_wrong_length():
    with pytest.raises(DataError, match="'a'"):
        figures.validation(np.arange(10), {"a": np.ones(10)}, {"a": np.ones(9)})


# ------------------------------------------------------------------ alarms
def test_alarm_timeline_puts_each_alarm_on_its_group_row_with_fault_line_and_delay():
    alarms = [Alarm(130, 65.0, "chi2", "boiler1", "boiler1.SF", 20.0, 9.0),
              Alarm(140, 70.0, "cusum", "header", "header.p", 8.0, 5.0),
              Alarm(20, 10.0, "chi2", "header", "header.p", 9.5, 9.0)]
    rows = ["boiler1", "boiler2", "header"]
    fig = figures.alarm_timeline(alarms, (0.0, 100.0), fault_time=60.0, signals=rows)
    ax = fig.axes[0]
    assert [label.get_text() for label in ax.get_yticklabels()] == rows
    chi2 = _line(ax, "chi2")
    assert list(zip(chi2.get_xdata(), chi2.get_ydata())) == [(65.0, 0), (10.0, 2)]
    assert list(_line(ax, "fault injected").get_xdata()) == [60.0, 60.0]
    assert "delay 5 s" in ax.get_title()
    assert ax.get_xlim() == (0.0, 100.0)


# ------------------------------------------------------------------ plant diagram
def _gids(fig, prefix: str) -> dict[str, object]:
    return {p.get_gid(): p for p in fig.axes[0].patches if (p.get_gid() or "").startswith(prefix)}


def test_plant_diagram_has_one_box_per_unit_inactive_ones_dashed_and_one_arrow_per_connected_pair():
    plant = boiler_house(Ts=0.25)
    plant.switch_off("boiler2")
    fig = figures.plant_diagram(plant)
    boxes = _gids(fig, "unit:")
    assert set(boxes) == {f"unit:{name}" for name in plant.submodels}
    active = [gid for gid, box in boxes.items() if box.get_linestyle() == "-"]
    assert sorted(active) == sorted(f"unit:{name}" for name in plant.active_submodels)
    assert boxes["unit:boiler2"].get_linestyle() == "--"
    assert set(_gids(fig, "input:")) == {"input:FF", "input:SD"}
    assert set(_gids(fig, "output:")) == {"output:p", "output:SF"}
    boilers = ["boiler1", "boiler2", "boiler3"]
    expected = {f"edge:in:FF->unit:{b}" for b in boilers} | {f"edge:unit:{b}->unit:header" for b in boilers}
    expected |= {f"edge:unit:header->unit:{b}" for b in boilers} | {f"edge:unit:{b}->out:SF" for b in boilers}
    expected |= {"edge:in:SD->unit:header", "edge:unit:header->unit:header", "edge:unit:header->out:p"}
    assert set(_gids(fig, "edge:")) == expected
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"boiler1", "boiler2\n(off)", "header", "FF", "SF"} <= texts


def test_plant_diagram_layers_follow_longest_path_with_feedback_left_out():
    unit = StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["u"], output_names=["y"])
    summer = StateSpace([[0.5]], [[1.0, 1.0]], [[1.0]], input_names=["a", "b"], output_names=["y"])
    plant = Plant("chain")
    plant.add_input("w")
    plant.add_submodel("first", summer)
    plant.add_submodel("second", unit)
    plant.add_submodel("third", summer)
    plant.connect("first.a", "w")
    plant.connect("first.b", "0.1*third.y")  # feedback
    plant.connect("second.u", "first.y")
    plant.connect("third.a", "second.y")
    plant.connect("third.b", "w")  # a shortcut: the longest path still puts third last
    plant.add_output("z", "third.y")
    boxes = _gids(figures.plant_diagram(plant), "unit:")
    x = {gid: box.get_x() for gid, box in boxes.items()}
    assert x["unit:first"] < x["unit:second"] < x["unit:third"]


def test_plant_diagram_of_fifty_units_is_larger_deterministic_and_grouped_on_request():
    unit = StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["u"], output_names=["y"])
    plant = Plant("big")
    plant.add_input("w")
    for k in range(50):
        plant.add_submodel(f"u{k}", unit)
        plant.connect(f"u{k}.u", "w" if k % 5 == 0 else f"u{k - 1}.y")
    plant.add_output("z", "sum(u*.y)")
    small = figures.plant_diagram(boiler_house(Ts=0.25))
    big = figures.plant_diagram(plant)
    assert len(_gids(big, "unit:")) == 50
    assert big.get_figheight() > small.get_figheight()
    assert max(t.get_fontsize() for t in big.axes[0].texts if t.get_text().startswith("u")) < 9
    assert _png(big) == _png(figures.plant_diagram(plant))
    groups = {f"house{g}": [f"u{k}" for k in range(5 * g, 5 * g + 5)] for g in range(10)}
    grouped = figures.plant_diagram(plant, groups=groups)
    assert set(_gids(grouped, "group:")) == {f"group:house{g}" for g in range(10)}
    x = {gid: box.get_x() for gid, box in _gids(grouped, "unit:").items()}
    assert x["unit:u0"] == x["unit:u4"] < x["unit:u5"]
    with pytest.raises(StructureError, match="nope"):
        figures.plant_diagram(plant, groups={"g": ["nope"]})


# ------------------------------------------------------------------ backend
def test_figures_never_import_pyplot():
    code = ("import sys; from plantwise.report import figures; figures.singular_values([1.0, 0.1], order=1)"
            ".savefig(__import__('io').BytesIO()); assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_missing_matplotlib_raises_missing_dependency_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(MissingDependencyError, match=r"plantwise\[plot\]"):
        figures.singular_values([1.0])
