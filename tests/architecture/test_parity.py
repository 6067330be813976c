"""The comparison rules of benchmarks/architecture_parity.py: leaves, performance figures, changes."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "architecture_parity.py"
_SPEC = importlib.util.spec_from_file_location("architecture_parity", _PATH)
parity = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(parity)


def test_flatten_names_nested_leaves_by_path() -> None:
    assert parity.flatten({"a": {"b": [1, {"c": 2}]}, "d": "x", "e": []}) == {"a.b[0]": 1, "a.b[1].c": 2, "d": "x"}


@pytest.mark.parametrize("key", ["setup_s", "time_s_n_max", "by_channels[3].hankel_peak_MiB", "samples_per_second",
                                 "dask_speedup", "ratio", "largest.memory_ratio", "targets_met.rss_10000_under_1GiB",
                                 "seconds_per_fit[1]", "load_average_1min", "n_max"])
def test_time_memory_and_budget_figures_are_performance(key: str) -> None:
    assert parity.is_performance(key)


@pytest.mark.parametrize("key", ["runs", "median_ratio_to_pooled", "method1_v_ratio_to_simo", "max_abs_z_std_simple",
                                 "failed_runs.method1", "frac_runs_better_than_each", "hinf_full_vs_structured_r2",
                                 "median_delay_samples.fuel_gain", "T_spreads", "nfev[0]", "default_order.x.cva.order"])
def test_results_of_the_method_are_headline_values(key: str) -> None:
    assert not parity.is_performance(key)


def test_relative_change() -> None:
    assert parity.relative_change(0.0, 0.0) == 0.0
    assert parity.relative_change(2.0, 2.5) == 0.25
    assert parity.relative_change(-4.0, -3.0) == 0.25
    assert parity.relative_change(0.0, 1e-300) == math.inf
    assert parity.relative_change(math.nan, math.nan) == 0.0
    assert parity.relative_change(1.0, math.nan) == math.inf


def test_compare_sorts_leaves_into_headline_performance_and_mismatches() -> None:
    before = {"runs": 10, "fit": {"a": 0.5}, "run_s": 1.0, "same": True, "gone": 1, "name": "x"}
    after = {"runs": 10, "fit": {"a": 0.55}, "run_s": 3.0, "same": False, "new": [2], "name": "x"}
    rows = parity.compare(before, after)
    assert [(r["key"], r["rel_change"]) for r in rows["headline"]] == [("fit.a", pytest.approx(0.1)), ("runs", 0.0)]
    assert rows["performance"] == [{"key": "run_s", "before": 1.0, "after": 3.0, "change_percent": 200.0}]
    assert [(r["key"], r["why"]) for r in rows["mismatches"]] == [
        ("gone", "only at the base"), ("new[0]", "only at the working tree"), ("same", "differs")]
