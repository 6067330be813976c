"""The demo plant: stable, its data obey every unit's equation, deterministic, and the fault is where it says."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy import stats

from plantwise.plant import read_plant
from plantwise.workflows.steps import boundary_data, read_experiment

sn = importlib.import_module("plantwise.workflows.steam_network")  # the package exports a function of that name

SPEC2 = sn.network_spec(2, 0)
UNITS2 = sn._units(SPEC2)


def equation_residual(unit, data) -> np.ndarray:
    """A(q) y - sum_j B_j(q) q^-nk_j u_j by explicit sums (valid from the largest lag on)."""
    y, u = data.y[:, 0], data.u
    lag = max(len(unit.a) - 1, *(nk + len(b) - 1 for nk, b in zip(unit.nk, unit.b)))
    t = np.arange(lag, len(y))
    e = sum(a_i * y[t - i] for i, a_i in enumerate(unit.a))
    for j, (b, nk) in enumerate(zip(unit.b, unit.nk)):
        e = e - sum(b_k * u[t - nk - k, j] for k, b_k in enumerate(b))
    return e


@pytest.fixture(scope="module")
def plant2(demo2):
    return read_plant(demo2["plant"])


def _noise_std(unit: str) -> float:
    return SPEC2.noise_std["boiler" if "boiler" in unit else unit.split("_")[-1]]


def test_true_plant_is_stable():
    for houses in (1, 2, 5, 10, 15, 40):  # the main header grows with the plant beyond 10 houses
        model = sn.steam_network(sn.network_spec(houses, 0)).global_model(sparse=False)
        rho = np.max(np.abs(np.linalg.eigvals(np.asarray(model.A))))
        assert model.is_stable() and rho < 1.0, (houses, rho)
    assert sn.steam_network(sn.network_spec(5, 0)).global_model(sparse=False).n_states == 41  # as documented


@pytest.mark.parametrize("experiment", ["step_test", "routine"])
def test_unit_equation_residuals_have_the_injected_noise_level(demo2, plant2, experiment):
    data = read_experiment(demo2[experiment], plant2)
    for name, unit in UNITS2.items():
        e = equation_residual(unit, boundary_data(plant2, data, name))
        n, sigma = e.size, _noise_std(name)
        # (n-1) s^2 / sigma^2 ~ chi2(n-1): two-sided 1e-4 per unit, 22 units -> false failure < 2.2e-3
        lo, hi = stats.chi2.ppf([0.5e-4, 1 - 0.5e-4], n - 1)
        ratio = (n - 1) * np.var(e, ddof=1) / sigma**2
        assert lo < ratio < hi, (name, np.std(e), sigma)
        assert abs(e.mean()) < 4.5 * sigma / np.sqrt(n), name


def test_validation_data_are_noise_free(demo2, plant2):
    data = read_experiment(demo2["validation"], plant2)
    for name, unit in UNITS2.items():
        e = equation_residual(unit, boundary_data(plant2, data, name))
        scale = np.max(np.abs(boundary_data(plant2, data, name).y))
        assert np.max(np.abs(e)) < 1e-9 * max(scale, 1.0), name


def test_demo_files_are_deterministic_in_the_seed(tmp_path):
    a = sn.write_demo(tmp_path / "a", houses=1, seed=4, n_samples=400)
    b = sn.write_demo(tmp_path / "b", houses=1, seed=4, n_samples=400)
    c = sn.write_demo(tmp_path / "c", houses=1, seed=5, n_samples=400)
    assert set(a) == {"plant", "step_test", "routine", "validation", "monitoring"}
    for role in a:
        assert a[role].read_bytes() == b[role].read_bytes(), role
    for role in ("step_test", "routine", "validation", "monitoring"):
        assert a[role].read_bytes() != c[role].read_bytes(), role
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "b").iterdir())
    for name in files:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_one_house_demo_puts_the_fault_in_its_last_boiler():
    spec = sn.network_spec(1, 0)
    assert sn.fault_unit(spec) == "h1_boiler3" and sn.fault_unit(SPEC2) == sn.FAULT_UNIT


def test_fault_shifts_only_the_faulty_boilers_fuel_balance(demo2, plant2):
    data = read_experiment(demo2["monitoring"], plant2)
    start = data.n_samples // 2
    for name, unit in UNITS2.items():
        e = equation_residual(unit, boundary_data(plant2, data, name))
        offset = data.n_samples - e.size  # residual k is sample k + offset
        settle = max(unit.nk) + max(len(b) for b in unit.b)
        before, after = e[: start - offset], e[start - offset + settle:]
        shift = after.mean() - before.mean()
        j = unit.input_names.index("FF") if "FF" in unit.input_names else None
        expected = sn.FAULT_SIZE * float(np.sum(unit.b[j])) if name == sn.FAULT_UNIT else 0.0
        # difference of two means of white noise: 5 standard errors (two-sided 6e-7 per unit)
        bound = 5 * _noise_std(name) * np.sqrt(1 / before.size + 1 / after.size)
        assert abs(shift - expected) < bound, (name, shift, expected, bound)
    assert abs(sn.FAULT_SIZE * np.sum(UNITS2[sn.FAULT_UNIT].b[0])) > 20 * bound  # the shift is not lost in noise


def test_the_closed_loop_record_is_the_open_loop_plant_driven_by_its_recorded_fuels():
    # Co-simulation: the open-loop network fed with the controllers' recorded fuels and the
    # demand reproduces the closed loop's outputs (noise-free), and every boiler of a house gets
    # the same fuel, a PI of that house's pressure read one sample late.
    from plantwise.workflows.steam_network import (
        PRESSURE_GAIN,
        PRESSURE_INTEGRAL,
        closed_loop_network,
        closed_loop_record,
        network_spec,
        simulate_network,
    )

    spec = network_spec(houses=2, seed=0)
    system, _, _ = closed_loop_network(spec)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(system.A)))) < 1.0
    loop = closed_loop_record(spec, 800, seed=3, noise=False)
    open_loop = simulate_network(spec, loop.u, noise=False)
    np.testing.assert_allclose(open_loop.y, loop.y, atol=1e-9)
    fuel = loop.u[:, :-1]
    np.testing.assert_allclose(fuel[:, :3], fuel[:, [0]] * np.ones((1, 3)), atol=1e-12)
    p = loop.y[:, loop.output_names.index("h1_header.p")]
    # fuel(t) - fuel(t-1) = g (r(t) - r(t-1)) - g (p(t-1) - p(t-2)) + ki (r(t-1) - p(t-2)), so
    # fuel increments + g dp(t-1) + ki p(t-2) = g dr(t) + ki r(t-1): constant between set-point steps
    rest = np.diff(fuel[:, 0])[1:] + PRESSURE_GAIN * np.diff(p)[:-1] + PRESSURE_INTEGRAL * p[:-2]
    changes = np.abs(np.diff(rest)) > 1e-9
    assert 0 < changes.sum() < 0.05 * changes.size


def test_the_closed_loop_demo_identifies_every_unit_by_ssarx_and_the_main_headers_integrator(tmp_path):
    import warnings

    from plantwise.errors import PlantwiseWarning
    from plantwise.workflows.run import run_workflow
    from plantwise.workflows.steam_network import write_demo

    paths = write_demo(tmp_path / "data", houses=1, n_samples=2000, closed_loop=True)
    assert "step_test" not in paths and "routine" not in paths
    with warnings.catch_warnings():
        # the boundary signals of a controlled plant are nearly collinear: SSARX says what it truncates
        warnings.simplefilter("ignore", PlantwiseWarning)
        run = run_workflow(paths["plant"], [paths["closed_loop"]], validation=paths["validation"],
                           monitoring=paths["monitoring"], store=None, output_dir=tmp_path / "out", report=False)
    assert {u.settings.method for u in run.units.values()} == {"ssarx"}
    main = run.units["main"].model
    assert abs(main.poles()[0].real - 1.0) < 0.01
    g = main.freqresp(np.array([0.01])).response[0, 0]
    assert abs((g[0] / g[1]).real + 1.0) < 0.05  # the gain ratio F : SD of the true integrator is -1
    assert run.validation.median_fit > 90.0
