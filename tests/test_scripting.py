"""The script harness: BLAS threads before NumPy, --quick/--output, figures, the last-line JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plantwise.scripting import (
    BLAS_THREAD_VARIABLES,
    ScriptParser,
    default_output,
    json_ready,
    print_headline,
    pyplot,
    save_figure,
    single_threaded_blas,
)


def test_importing_the_harness_does_not_load_numpy() -> None:
    # The scripts pin the BLAS threads after this import and before NumPy's: NumPy must not be loaded yet.
    code = "import sys, plantwise.scripting; print(sorted(m for m in ('numpy', 'scipy') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_single_threaded_blas_sets_one_thread_but_keeps_a_given_count(monkeypatch: pytest.MonkeyPatch) -> None:
    for variable in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(variable, raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    single_threaded_blas()
    assert [os.environ[v] for v in BLAS_THREAD_VARIABLES] == ["3", "1", "1"]


def test_default_output_is_the_scripts_own_folder(tmp_path: Path) -> None:
    assert default_output(tmp_path / "examples" / "lqid.py") == tmp_path.resolve() / "examples" / "output" / "lqid"
    assert default_output(tmp_path / "benchmarks" / "reduce.py") == tmp_path.resolve() / "benchmarks" / "results"


def test_parser_has_quick_output_and_the_scripts_arguments(tmp_path: Path) -> None:
    script = tmp_path / "examples" / "demo.py"
    parser = ScriptParser("Demo of the harness.\n\nMore text.", script, quick="2 runs instead of 20")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args(["--quick", "--runs", "3", "--output", str(tmp_path / "out")])
    assert (args.quick, args.runs, args.output) == (True, 3, tmp_path / "out")
    assert args.output.is_dir()
    default = parser.parse_args([])
    assert (default.quick, default.output) == (False, tmp_path.resolve() / "examples" / "output" / "demo")
    assert default.output.is_dir()
    assert parser.description == "Demo of the harness."


def test_json_ready_turns_numpy_values_into_python_ones() -> None:
    value = {"a": np.float64(0.1), "b": np.arange(3), "c": (np.int64(2), np.bool_(True)), np.int64(4): None,
             "d": {"e": np.array([[1.5], [np.inf]])}, "f": "text"}
    ready = json_ready(value)
    assert json.dumps(ready) == ('{"a": 0.1, "b": [0, 1, 2], "c": [2, true], "4": null, '
                                 '"d": {"e": [[1.5], [Infinity]]}, "f": "text"}')
    assert type(ready["a"]) is float and type(ready["c"][0]) is int and type(ready["c"][1]) is bool


def test_print_headline_prints_one_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    printed = print_headline({"runs": np.int64(5), "fit": [np.float32(0.5)]})
    out = capsys.readouterr().out
    assert out == '{"runs": 5, "fit": [0.5]}\n'
    assert printed == json.loads(out)


def test_save_figure_writes_into_a_new_folder_and_closes_the_figure(tmp_path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = save_figure(fig, tmp_path / "figures" / "line.png", dpi=50)
    assert path == tmp_path / "figures" / "line.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.number not in plt.get_fignums()
