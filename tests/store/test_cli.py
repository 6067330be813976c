"""The ``store`` command group, run through click's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from plantwise.errors import StoreError
from plantwise.models import ARX, Provenance, StateSpace
from plantwise.store import ModelStore, from_document
from plantwise.store.cli import store as store_group


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "models.db"
    prov = Provenance(method="arx", data_fingerprint="ab" * 32, fit_percent=93.456)
    with ModelStore(path) as s:
        s.put("boiler1", ARX(a=[1.0, -0.5], b=[[0.25]], input_names=["FF"], covariance=np.diag([4.0, 1.0]),
                             noise_variance=0.01, provenance=prov), note="step test")
        s.put("boiler1", ARX(a=[1.0, -0.6], b=[[0.25]], input_names=["FF"]), note="refit")
        s.tag_active("boiler1", 1)
        s.put("header", StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["inflow"], output_names=["p"]))
    return str(path)


def _run(*args: str) -> str:
    result = CliRunner().invoke(store_group, list(args))
    assert result.exit_code == 0, result.output + repr(result.exception)
    return result.output


def test_ls_lists_names_with_latest_and_active_versions(db):
    lines = _run("ls", db).splitlines()
    assert lines[0].split() == ["name", "kind", "latest", "active"]
    assert lines[1].split() == ["boiler1", "arx", "2", "1"]
    assert lines[2].split() == ["header", "statespace", "1", "-"]


def test_ls_with_name_lists_versions_and_marks_the_active_one(db):
    lines = _run("ls", db, "--name", "boiler1").splitlines()
    assert lines[1].split()[0] == "1*" and lines[1].split()[-3:] == ["93.46", "step", "test"]
    assert lines[2].split()[0] == "2" and lines[2].endswith("refit")


def test_ls_defaults_to_models_db_in_the_working_folder(db, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert "boiler1" in _run("ls")


def test_show_summarizes_provenance_and_tabulates_parameters_with_std(db):
    out = _run("show", db, "boiler1")
    assert "boiler1 v1 (active)" in out
    for expected in ("kind:        arx", "method:      arx", "fit:         93.46", "fingerprint: " + "ab" * 32,
                     "note:        step test"):
        assert expected in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.startswith("  ")}
    assert rows["a1"] == ["-0.5", "0.2"]  # std = sqrt(s^2 P) = sqrt(0.01 * 4)
    assert rows["b[FF]1"] == ["0.25", "0.1"]


def test_show_of_a_model_without_covariance_or_of_a_state_space(db):
    out = _run("show", db, "boiler1", "--version", "2")
    assert "a1" in out and "-0.6" in out and " -\n" in out
    out = _run("show", db, "header")
    assert "state space: 1 states, 1 inputs ['inflow'], 1 outputs ['p'], Ts = 1.0 s" in out


def test_diff_prints_the_changes(db):
    assert _run("diff", db, "boiler1", "1", "2").splitlines()[1] == "~ parameters.a1: -0.5 -> -0.6"


def test_export_writes_the_active_version_by_default(db, tmp_path):
    out = tmp_path / "boiler1.json"
    assert _run("export", db, "boiler1", str(out)).strip() == f"wrote boiler1 v1 to {out}"
    assert from_document(json.loads(out.read_text())).a[1] == -0.5
    _run("export", db, "boiler1", "--version", "2", str(out))
    assert from_document(json.loads(out.read_text())).a[1] == -0.6


def test_commands_raise_store_error_for_unknown_files_and_names_without_creating_files(db, tmp_path):
    result = CliRunner().invoke(store_group, ["ls", str(tmp_path / "typo.db")])
    assert isinstance(result.exception, StoreError) and "no model store file" in str(result.exception)
    assert not (tmp_path / "typo.db").exists()
    result = CliRunner().invoke(store_group, ["show", db, "boiler9"])
    assert isinstance(result.exception, StoreError) and "no model named 'boiler9'" in str(result.exception)
