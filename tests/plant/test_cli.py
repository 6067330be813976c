"""``plant show``: what it prints for good plants and how it reports plants it cannot assemble."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from plantwise.models import StateSpace
from plantwise.plant import Plant, write_plant
from plantwise.plant import cli
from plantwise.plant.cli import plant as plant_group
from plantwise.workflows import BOILER_HOUSE_FILE, boiler_house


def _show(*args: str):
    return CliRunner().invoke(plant_group, ["show", *map(str, args)])


def test_show_lists_submodels_signals_connections_and_the_global_model():
    result = _show(BOILER_HOUSE_FILE)
    assert result.exit_code == 0, result.output
    out = result.output
    assert "plant 'boiler house': 4 submodels (4 on, 0 off, 0 not identified), continuous time" in out
    assert "external inputs (2): FF, SD" in out
    assert "  SF = sum(boiler*.SF)" in out
    assert "  header.SD = SD + 100*header.p" in out
    boiler1 = next(line for line in out.splitlines() if " boiler1 " in line)
    assert boiler1.split()[:3] == ["on", "boiler1", "2"] and "FF, p" in boiler1 and "stable (max Re(pole) -0.2)" in boiler1
    header = next(line for line in out.splitlines() if " header " in line)
    assert "NOT stable (max Re(pole) 0)" in header  # the header alone integrates
    assert "signals: 2 external inputs, 2 external outputs, 8 submodel inputs (8 connected), 4 submodel outputs" in out
    assert out.strip().splitlines()[-1].startswith("global model: 7 states, 2 inputs, 2 outputs; stable")


def test_show_marks_switched_off_units_and_shrinks_the_global_model(tmp_path):
    plant = boiler_house(Ts=1.0)
    plant.switch_off("boiler2")
    write_plant(plant, tmp_path / "bh.yaml")
    result = _show(tmp_path / "bh.yaml")
    assert result.exit_code == 0, result.output
    assert "(3 on, 1 off, 0 not identified), Ts = 1 s" in result.output
    assert next(line for line in result.output.splitlines() if " boiler2 " in line).split()[0] == "off"
    assert "global model: 5 states" in result.output and "spectral radius" in result.output


def test_show_explains_why_unidentified_submodels_block_the_global_model(tmp_path):
    plant = boiler_house()
    plant.remove_submodel("boiler3")
    plant.declare_submodel("boiler3", ["FF", "p"], ["SF"])
    plant.connect("boiler3.FF", "FF")
    write_plant(plant, tmp_path / "bh.toml")
    result = _show(tmp_path / "bh.toml")
    assert result.exit_code == 0, result.output
    assert "1 not identified" in result.output
    assert "boiler3" in next(line for line in result.output.splitlines() if "not identified" in line and " - " in line)
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("global model: cannot be assembled:") and "['boiler3'] have no model yet" in last
    assert "Traceback" not in result.output


def test_show_reports_an_algebraic_loop_instead_of_a_traceback(tmp_path):
    gain = StateSpace.static([[1.0]], Ts=1.0, input_names=["u"], output_names=["y"])
    plant = Plant("loop", Ts=1.0)
    plant.add_input("w")
    plant.add_submodel("a", gain)
    plant.add_submodel("b", gain)
    plant.connect("a.u", "b.y")
    plant.connect("b.u", "a.y")
    plant.add_output("z", "a.y")
    write_plant(plant, tmp_path / "loop.toml")
    result = _show(tmp_path / "loop.toml")
    assert result.exit_code == 0, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("global model: cannot be assembled: algebraic loop") and "a -> b" in last


def test_show_with_unconnected_inputs_names_them_and_can_treat_them_as_external(tmp_path):
    plant = boiler_house()
    plant.disconnect("header.SD")
    write_plant(plant, tmp_path / "bh.toml")
    result = _show(tmp_path / "bh.toml")
    assert "unconnected inputs of active submodels (1): header.SD" in result.output
    assert "cannot be assembled" in result.output and "not connected" in result.output
    result = _show(tmp_path / "bh.toml", "--unconnected", "external")
    assert result.output.strip().splitlines()[-1].startswith("global model: 7 states, 3 inputs")


def test_show_limit_shortens_long_listings(tmp_path):
    unit = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0, input_names=["u"], output_names=["y"])
    plant = Plant("chain", Ts=1.0)
    plant.add_input("w")
    for k in range(30):
        plant.add_submodel(f"u{k}", unit)
        plant.connect(f"u{k}.u", "w" if k == 0 else f"u{k - 1}.y")
    plant.add_output("z", "u29.y")
    write_plant(plant, tmp_path / "chain.toml")
    result = _show(tmp_path / "chain.toml", "--limit", "5")
    assert result.exit_code == 0, result.output
    assert result.output.count("... and 25 more (--limit)") == 2
    assert "global model: 30 states" in result.output


def test_show_of_a_bad_file_prints_one_error_line_and_exits_2(tmp_path):
    (tmp_path / "bad.toml").write_text("[plant\n")
    result = _show(tmp_path / "bad.toml")
    assert result.exit_code == 2
    assert result.output.strip().startswith("error: ") and "is not valid TOML" in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_show_of_a_missing_file_exits_2():
    result = _show("does-not-exist.toml")
    assert result.exit_code == 2 and "No such file" in result.output


def _chain(n_units: int) -> Plant:
    rng = np.random.default_rng(0)
    plant = Plant("chain", Ts=1.0)
    plant.add_input("w")
    for k in range(n_units):
        A = np.diag(rng.uniform(0.1, 0.5, 3))
        plant.add_submodel(f"u{k}", StateSpace(A, np.ones((3, 1)), np.ones((1, 3)) / 3, Ts=1.0,
                                               input_names=["u"], output_names=["y"]))
    for k in range(n_units):
        plant.connect(f"u{k}.u", "w" if k == 0 else f"u{k - 1}.y")
    plant.add_output("z", f"u{n_units - 1}.y")
    return plant


def test_show_of_a_large_chain_takes_poles_block_by_block(tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "_DENSE_POLES_MAX", 20)
    write_plant(_chain(40), tmp_path / "chain.toml")
    result = _show(tmp_path / "chain.toml", "--limit", "3")
    assert result.exit_code == 0, result.output
    radius = max(np.max(np.abs(np.diag(u.model.A))) for u in _chain(40).submodels.values())
    assert f"global model: 120 states, 1 inputs, 1 outputs; stable (spectral radius {radius:.4g})" in result.output


def _header_plant(n_units: int) -> Plant:
    """Units that all read one header, which reads their sum: a single coupled block."""
    rng = np.random.default_rng(1)
    plant = Plant("header", Ts=1.0)
    plant.add_input("w")
    for k in range(n_units):
        plant.add_submodel(f"u{k}", StateSpace(np.diag(rng.uniform(0.1, 0.5, 3)), np.ones((3, 1)), np.ones((1, 3)) / 10,
                                               Ts=1.0, input_names=["u"], output_names=["y"]))
    plant.add_submodel("hdr", StateSpace([[0.5]], [[0.5 / n_units]], [[1.0]], Ts=1.0, input_names=["s"],
                                         output_names=["p"]))
    for k in range(n_units):
        plant.connect(f"u{k}.u", "w + hdr.p")
    plant.connect("hdr.s", "sum(u*.y)")
    plant.add_output("z", "hdr.p")
    return plant


def test_show_of_a_large_coupled_plant_estimates_the_radius_with_arpack(tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "_DENSE_POLES_MAX", 20)
    plant = _header_plant(40)
    write_plant(plant, tmp_path / "header.toml")
    result = _show(tmp_path / "header.toml", "--limit", "3")
    assert result.exit_code == 0, result.output
    radius = np.max(np.abs(np.linalg.eigvals(plant.global_model(sparse=False).A)))
    assert f"global model: 121 states, 1 inputs, 1 outputs; stable (spectral radius {radius:.4g}, ARPACK)" in result.output
