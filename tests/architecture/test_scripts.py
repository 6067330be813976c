"""Every example and benchmark runs with ``--quick`` and prints the keys its docstring names (issue 19).

Each script (``examples/*.py``, ``benchmarks/*.py``) runs in a subprocess into a temporary
``--output``; its last line must be one JSON object whose keys are those of the docstring's
"Last line printed:" paragraph (every ``name`` in double backticks there), less the ones marked
"(full run only)". The fast tests check the docstrings and the harness use without running
anything.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from plantwise.data.daisy import default_data_root

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted((ROOT / "examples").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
IDS = [f"{p.parent.name}/{p.name}" for p in SCRIPTS]
# The parity script runs other scripts at two commits: here on the cheapest one only.
EXTRA_ARGS = {"architecture_parity.py": ["--scripts", "examples/merge_oracle.py"]}
NEEDS_DAISY = {"daisy_subspace.py"}
TIMEOUT_S = 1200


def headline_keys(script: Path) -> tuple[set[str], set[str]]:
    """(keys of the quick run, keys printed only by the full run) named in the script's docstring."""
    doc = ast.get_docstring(ast.parse(script.read_text())) or ""
    paragraphs = [p for p in doc.split("\n\n") if p.startswith("Last line printed:")]
    assert len(paragraphs) == 1, f"{script.name}: the docstring needs one 'Last line printed:' paragraph"
    text = " ".join(paragraphs[0].split())
    named = set(re.findall(r"``(\w+)``", text))
    full_only = set(re.findall(r"``(\w+)`` \(full run only\)", text))
    return named - full_only, full_only


@pytest.mark.parametrize("script", SCRIPTS, ids=IDS)
def test_docstring_names_the_headline_keys(script: Path) -> None:
    quick, _ = headline_keys(script)
    assert quick, f"{script.name}: the 'Last line printed:' paragraph names no ``key``"


@pytest.mark.parametrize("script", SCRIPTS, ids=IDS)
def test_script_uses_the_harness(script: Path) -> None:
    source = script.read_text()
    assert "ScriptParser(__doc__, __file__" in source, f"{script.name}: parse arguments with ScriptParser"
    assert "print_headline(" in source, f"{script.name}: print the last line with print_headline"
    assert "argparse.ArgumentParser(" not in source and "os.environ.setdefault" not in source


def test_headline_keys_reads_the_paragraph(tmp_path: Path) -> None:
    script = tmp_path / "x.py"
    script.write_text('"""Title.\n\nWrites ``x.json``.\n\nLast line printed: one JSON object with ``a``\n'
                      '(a number), ``b_c`` and ``d`` (full run only).\n"""\n')
    assert headline_keys(script) == ({"a", "b_c"}, {"d"})


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=IDS)
def test_quick_run_prints_its_headline_keys(script: Path, tmp_path: Path) -> None:
    if script.name in NEEDS_DAISY and not (default_data_root() / "daisy").is_dir():
        pytest.skip(f"shared DaISy data not found at {default_data_root()}")
    quick, _ = headline_keys(script)
    command = [sys.executable, str(script), "--quick", "--output", str(tmp_path / "out"),
               *EXTRA_ARGS.get(script.name, [])]
    done = subprocess.run(command, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    assert lines, f"{script.name} printed nothing"
    headline = json.loads(lines[-1])
    assert isinstance(headline, dict), lines[-1]
    assert set(headline) == quick, (f"printed but not named: {sorted(set(headline) - quick)}; "
                                    f"named but not printed: {sorted(quick - set(headline))}")
