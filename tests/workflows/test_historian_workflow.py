"""The workflow on a historian export ([data] table): segmented, screened, feedback-tested, identified.

The oracle is the log of what :func:`historian_record` injected: the run must report every defect
of it, choose SSARX for the units whose data show feedback, and identify a plant that validates.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from plantwise.errors import FileFormatError, InsufficientDataError
from plantwise.workflows.historian_demo import historian_record
from plantwise.workflows.run import run_workflow
from plantwise.workflows.steam_network import HISTORIAN_PIPE_DELAY, network_spec, write_demo

SPEC = network_spec(houses=1, seed=0, pipe_delay=HISTORIAN_PIPE_DELAY)  # the plant write_demo(historian=True) runs
pytestmark = pytest.mark.filterwarnings("ignore::plantwise.errors.PlantwiseWarning")  # SSARX's unstable-A notes


@pytest.fixture(scope="module")
def historian_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("historian")
    paths = write_demo(folder / "data", houses=1, seed=0, n_samples=2000, historian=True)
    result = run_workflow(paths["plant"], [paths["historian"]], validation=paths["validation"],
                          monitoring=paths["monitoring"], store=folder / "models.db", output_dir=folder / "out",
                          report=True)
    return paths, result


def test_every_injected_defect_is_reported_and_cut_out(historian_run):
    paths, result = historian_run
    _, log, _ = historian_record(SPEC, 20_000, seed=1)
    quality = result.data_quality["historian"]
    counts = {kind: count for kind, count, _ in quality.rows()}
    for kind in ("gap", "frozen", "saturation", "outlier", "quiet"):
        assert counts[kind] >= sum(d["kind"] == kind for d in log), (kind, counts)
    assert counts["frozen"] + counts["saturation"] + counts["outlier"] == sum(
        d["kind"] in ("frozen", "saturation", "outlier") for d in log)
    assert 0.6 * quality.samples < quality.kept < quality.samples
    assert result.experiments["historian"].n_experiments == quality.experiments > 1
    assert "data 'historian'" in result.table()


def test_auto_chooses_the_closed_loop_estimator_where_the_feedback_test_finds_feedback(historian_run):
    _, result = historian_run
    for name, unit in result.units.items():
        assert unit.feedback is not None
        assert unit.settings.method == ("ssarx" if unit.feedback.feedback else "moesp"), name
    assert sum(u.feedback.feedback for u in result.units.values()) >= 4
    assert result.summary()["feedback_units"] == sorted(n for n, u in result.units.items() if u.feedback.feedback)


def test_what_screening_keeps_is_exactly_the_clean_record_there(historian_run):
    """Every defect is cut out: each kept stretch equals the clean record at its time, sample for sample
    (so the screened plant is the plant of those clean samples)."""
    _, result = historian_run
    _, _, clean = historian_record(SPEC, 20_000, seed=1)
    data = result.experiments["historian"]
    t0 = result.data_quality["historian"].segmentation.segments[0].tstart
    for stretch in data.experiments:
        k = int(round(stretch.tstart - t0))
        piece = clean[k:k + stretch.n_samples]
        assert piece.input_names == stretch.input_names and piece.output_names == stretch.output_names
        np.testing.assert_array_equal(stretch.u, piece.u)
        np.testing.assert_array_equal(stretch.y, piece.y)
    assert result.validation.median_fit > 80.0  # 13,000 samples in 18 stretches; the example runs 10^6


def test_the_pipes_transport_delay_is_estimated_and_carried_by_its_model(historian_run):
    _, result = historian_run
    pipe = result.units["h1_pipe"].model
    assert pipe.input_delay.tolist() == [HISTORIAN_PIPE_DELAY] * 2
    assert result.identified.global_model().n_states == sum(
        u.model.n_states for u in result.units.values()) + 2 * HISTORIAN_PIPE_DELAY
    assert result.units["h1_pipe"].fit["F"] > 99.0


def test_the_report_has_the_data_section(historian_run):
    _, result = historian_run
    html = result.report.read_text(encoding="utf-8")
    assert "What was read and kept" in html and "Defects (the first 200 per file)" in html


def test_a_segment_shorter_than_the_horizon_is_an_error_naming_it(tmp_path):
    paths = write_demo(tmp_path / "data", houses=1, seed=0, n_samples=2000, historian=True)
    text = paths["plant"].read_text(encoding="utf-8").replace("min_samples = 200", "min_samples = 12")
    paths["plant"].write_text(text, encoding="utf-8")
    frame = pd.read_parquet(paths["historian"])
    seconds = (frame["time"] - frame["time"].iloc[0]).dt.total_seconds().to_numpy()
    # A clean stretch (no missing row or value) of 1000 s; cut two gaps 15 s apart in its middle.
    complete = frame.notna().all(axis=1).to_numpy() & np.r_[True, np.diff(seconds) == 1.0]
    start = next(k for k in range(len(frame) - 1000) if complete[k:k + 1000].all()) + 500
    frame = frame.drop(index=list(range(start, start + 5)) + list(range(start + 20, start + 25)))
    frame.reset_index(drop=True).to_parquet(paths["historian"])
    with pytest.raises(InsufficientDataError, match=r"historian#\d+.* 15 samples, but a horizon of 10"):
        run_workflow(paths["plant"], [paths["historian"]], store=None, output_dir=tmp_path / "out", report=False)


@pytest.mark.parametrize("table, match", [
    ("[data]\nfill_gap = 3\n", r"unknown keys \['fill_gap'\] in \[data\]"),
    ("[data]\nexclude = [\"noise\"]\n", "data.exclude must be a list of"),
    ("[data]\nlimits = {\"nosuch\" = [0, 1]}\n", "data.limits must map measured signals"),
    ("[data]\nquiet_fraction = -1\n", "data.quiet_fraction must be a positive number"),
])
def test_bad_data_tables_are_refused_naming_the_key(tmp_path, table, match):
    from plantwise.plant import read_plant
    from plantwise.workflows.settings import read_settings

    paths = write_demo(tmp_path / "data", houses=1, seed=0, n_samples=1200)
    paths["plant"].write_text(paths["plant"].read_text(encoding="utf-8") + table, encoding="utf-8")
    with pytest.raises(FileFormatError, match=match):
        read_settings(paths["plant"], read_plant(paths["plant"]))


def test_auto_needs_an_order(tmp_path):
    from plantwise.plant import read_plant
    from plantwise.workflows.settings import read_settings

    paths = write_demo(tmp_path / "data", houses=1, seed=0, n_samples=1200)
    text = paths["plant"].read_text(encoding="utf-8").replace(
        '[identification.main]\nmethod = "arx"\nna = 1\nnb = [1, 1]\nnk = [1, 1]',
        '[identification.main]\nmethod = "auto"\nhorizon = 10')
    paths["plant"].write_text(text, encoding="utf-8")
    with pytest.raises(FileFormatError, match=r"lacks \['order'\] for method 'auto'"):
        read_settings(paths["plant"], read_plant(paths["plant"]))


def test_a_delay_list_of_the_wrong_length_names_the_unit():
    from plantwise.errors import StructureError
    from plantwise.workflows.settings import UnitSettings
    from plantwise.workflows.steam_network import steam_network
    from plantwise.workflows.steps import boundary_datasets, identify_unit

    _, _, clean = historian_record(SPEC, 20_000, seed=1)
    local = boundary_datasets(steam_network(SPEC), clean, ["h1_pipe"])["h1_pipe"]
    with pytest.raises(StructureError, match=r"unit 'h1_pipe'.*delay lists 1 delays for its 2 inputs"):
        identify_unit("h1_pipe", UnitSettings("auto", {"order": 1, "delay": [1]}), [local])
    given = identify_unit("h1_pipe", UnitSettings("subspace", {"order": 1, "horizon": 10, "delay": [1, 1]}), [local])
    assert given.model.input_delay.tolist() == [1, 1] and given.settings.method == "subspace"
