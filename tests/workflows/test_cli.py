"""The workflow commands end to end (identify -> assemble -> reduce -> report) and through the real entry point
with bad input: one ``error:`` line, a non-zero status, nothing half-written."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from plantwise.cli import cli
from plantwise.errors import DataError
from plantwise.plant import read_plant
from plantwise.store import ModelStore
from plantwise.workflows.cli import COMMANDS, _check_store
from plantwise.workflows.settings import read_settings
from plantwise.workflows.steps import assemble, boundary_data, identify_unit, read_experiment, reduce_groups
from support.workflow_demo import copy_demo

PNG = b"\x89PNG\r\n\x1a\n"


def _invoke(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result, json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def pipeline(demo1, tmp_path_factory):
    """identify -> assemble -> reduce -> report on the one-house demo, each command's JSON last line."""
    folder = tmp_path_factory.mktemp("cli")
    paths = copy_demo(demo1, folder / "data")
    store = folder / "models.db"
    data = [paths["step_test"], paths["routine"]]
    out = {"paths": paths, "store": store, "folder": folder}
    out["identify"] = _invoke("identify", paths["plant"], *data, "--store", store)
    out["assemble"] = _invoke("assemble", paths["plant"], "--store", store, "--draws", 0, "--output",
                              folder / "identified.toml")
    out["reduce"] = _invoke("reduce", paths["plant"], "--store", store)
    out["report"] = _invoke("report", paths["plant"], *data, "--validation", paths["validation"], "--monitor",
                            paths["monitoring"], "--store", store, "--output", folder / "out")
    return out


@pytest.fixture(scope="module")
def direct(pipeline):
    """The same steps called directly."""
    paths = pipeline["paths"]
    plant = read_plant(paths["plant"])
    settings = read_settings(paths["plant"], plant)
    data = [read_experiment(paths[e], plant) for e in ("step_test", "routine")]
    units = {n: identify_unit(n, s, [boundary_data(plant, d, n) for d in data])
             for n, s in settings.identification.items()}
    return plant, settings, units


def _same(a, b):
    if hasattr(a, "parameters"):
        np.testing.assert_array_equal(a.parameters, b.parameters)
        np.testing.assert_array_equal(a.covariance, b.covariance)
    else:
        for m in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(np.asarray(getattr(a, m)), np.asarray(getattr(b, m)))


def test_identify_stores_the_models_identify_unit_gives(pipeline, direct):
    _, summary = pipeline["identify"]
    _, settings, units = direct
    assert summary["units"] == len(units) == 6
    assert summary["store"].endswith("models.db")
    store = ModelStore(pipeline["store"], create=False)
    for name, row in summary["models"].items():
        assert row["method"] == settings.identification[name].method
        assert row["version"] == 1
        _same(store.get(name, 1), units[name].model)
        for exp, model in units[name].individual.items():
            _same(store.get(f"{name}@{exp}", 1), model)
        p = units[name].consistency["p_value"] if units[name].consistency else None
        assert row["merge_p_value"] == p


def test_assemble_reports_the_plants_states(pipeline, direct):
    _, summary = pipeline["assemble"]
    plant, _, units = direct
    identified = assemble(plant, units)
    assert summary["states_full"] == identified.global_model(sparse=False).n_states
    assert summary["submodels"] == 6 and summary["store_version"] == 1
    written = read_plant(pipeline["folder"] / "identified.toml")
    assert written.global_model(sparse=False).n_states == summary["states_full"]
    assert [str(p) for p in summary["files"]] and all(pipeline["folder"].joinpath(p).exists() for p in summary["files"])


def test_reduce_reports_the_errors_reduce_groups_computes(pipeline, direct):
    _, summary = pipeline["reduce"]
    plant, settings, units = direct
    expected = reduce_groups(assemble(plant, units), settings.reduction)
    assert summary["configurations"] == len(expected) == 7
    for row, r in zip(summary["reductions"], expected):
        assert tuple(row["units_on"]) == r.units_on and row["states_reduced"] == r.states_reduced
        assert row["hinf_error"] == pytest.approx(r.hinf_error, rel=1e-9, abs=1e-12)
        assert row["states_full"] == r.states_full


def test_report_is_self_contained_with_one_image_per_figure(pipeline):
    _, summary = pipeline["report"]
    assert summary["reused"] == 6  # identify stored the same data and settings
    html = (pipeline["folder"] / "out" / "report.html").read_text(encoding="utf-8")
    assert summary["report"] == str(pipeline["folder"] / "out" / "report.html")
    figures = re.findall(r"<figure.*?</figure>", html, flags=re.S)
    assert len(figures) >= 5
    for figure in figures:
        (src,) = re.findall(r'<img[^>]*\ssrc="([^"]*)"', figure)
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG)
    assert html.count("<img") == len(figures)
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", html)
    assert not re.search(r"url\(\s*[\"']?(https?:)?//", html)


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: c.name)
def test_every_command_help_shows_an_example(command):
    result = CliRunner().invoke(cli, [command.name, "--help"])
    assert result.exit_code == 0
    assert "Example" in result.output
    example = result.output.split("Example", 1)[1]
    assert f"plantwise {command.name}" in example


# ----------------------------------------------------------------------------- bad input, real entry point
def _main(*args, cwd):
    return subprocess.run([sys.executable, "-c", "from plantwise.cli import main; main()", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


@pytest.fixture
def bad(demo1, tmp_path):
    return copy_demo(demo1, tmp_path / "data")


def _drop_column(paths):
    frame = pd.read_csv(paths["step_test"])
    frame.drop(columns=["h1_pipe.F"]).to_csv(paths["step_test"], index=False)
    return paths["step_test"], r"missing columns \['h1_pipe\.F'\]"


def _unknown_signal(paths):
    text = paths["plant"].read_text(encoding="utf-8")
    paths["plant"].write_text(text.replace('"h1_header.F" = "h1_pipe.F"', '"h1_header.F" = "h1_pipe.Q"'),
                              encoding="utf-8")
    return paths["step_test"], r"h1_pipe\.Q"


def _garbage_csv(paths):
    paths["step_test"].write_bytes(bytes(range(256)) * 40)
    return paths["step_test"], r"step_test\.csv"


def _not_parquet(paths):
    fake = paths["step_test"].with_suffix(".parquet")
    fake.write_bytes(b"PAR1 this is not a parquet file at all" * 10)
    return fake, r"step_test\.parquet: cannot read it as parquet"


@pytest.mark.parametrize("breaker", [_drop_column, _unknown_signal, _garbage_csv, _not_parquet],
                         ids=["missing column", "unknown signal", "binary csv", "fake parquet"])
@pytest.mark.parametrize("command", ["run", "identify"])
def test_bad_input_is_one_error_line_and_writes_nothing(bad, tmp_path, breaker, command):
    data, message = breaker(bad)
    store, output = tmp_path / "store" / "models.db", tmp_path / "out"
    before = sorted(p.name for p in bad["plant"].parent.iterdir())
    extra = ["--output", output] if command == "run" else []
    proc = _main(command, bad["plant"], data, bad["routine"], "--store", store, *extra, cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert re.search(message, lines[0]), lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not store.exists() and not store.parent.exists() and not output.exists()
    assert sorted(p.name for p in bad["plant"].parent.iterdir()) == before


def test_unwritable_store_is_refused_by_the_write_check_before_anything_is_written(bad, tmp_path):
    store = "/proc/plantwise/models.db"  # root ignores file modes; nothing can be created under /proc
    with pytest.raises(DataError, match="cannot write the model store /proc/plantwise/models.db"):
        _check_store(store)
    for command, extra in [("run", ["--output", tmp_path / "out"]), ("identify", [])]:
        proc = _main(command, bad["plant"], bad["step_test"], "--store", store, *extra, cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert lines[0].startswith("error: cannot write the model store /proc/plantwise/models.db: /proc/plantwise "
                                   "is not writable"), lines[0]
        assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


@pytest.mark.filterwarnings("ignore::plantwise.errors.PlantwiseWarning")  # SSARX names what it truncates
def test_demo_closed_loop_identifies_from_one_controlled_record(tmp_path):
    result, summary = _invoke("demo", "--closed-loop", "--houses", 1, "--samples", 400, "--output", tmp_path / "d",
                              "--no-progress")
    assert (tmp_path / "d" / "data" / "closed_loop.csv").exists()
    assert not (tmp_path / "d" / "data" / "routine.csv").exists()
    assert summary["submodels"] == 6
    assert "ssarx" in result.stdout


def test_an_output_folder_that_cannot_be_created_is_one_error_line_naming_it(tmp_path):
    proc = _main("demo", "--quick", "--houses", 1, "--samples", 300, "--output", "/proc/plantwise/demo",
                 "--no-progress", cwd=tmp_path)
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert proc.returncode == 2, proc.stderr
    assert len(errors) == 1 and errors[0].startswith("error: /proc/plantwise"), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_identify_again_on_the_same_data_and_settings_reuses_the_stored_versions(pipeline):
    from plantwise.store import ModelStore

    paths, store = pipeline["paths"], pipeline["store"]
    _, first = pipeline["identify"]
    before = {n: [v.version for v in ModelStore(store, read_only=True).versions(n)] for n in first["models"]}
    _, again = _invoke("identify", paths["plant"], paths["step_test"], paths["routine"], "--store", store)
    assert again["reused"] == again["units"] == len(first["models"])
    assert {n: r["version"] for n, r in again["models"].items()} == {n: r["version"] for n, r in first["models"].items()}
    assert {n: [v.version for v in ModelStore(store, read_only=True).versions(n)] for n in first["models"]} == before
