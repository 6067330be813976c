"""The command line's bad-input matrix (tests/support/cli_cases.py) through the real entry point.

Every case runs ``plantwise ...`` in a folder holding a demo plant, a filled model store and a good
run's output folder, after spoiling one thing. It must exit with status 2 and print exactly one
``error:`` line that names the file, unit or signal at fault, no traceback, and leave every file of
the folder (the store and the output folder among them) bit for bit as it was.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from support.cli_cases import CASES, RUN, digest
from support.workflow_demo import copy_demo

MAIN = [sys.executable, "-c", "from plantwise.cli import main; main()"]


@pytest.fixture(scope="module")
def outcomes(demo1, tmp_path_factory):
    base = tmp_path_factory.mktemp("cli_matrix_base")
    copy_demo(demo1, base / "data")
    done = subprocess.run([*MAIN, *RUN], cwd=base, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in base.iterdir()) == ["data", "models.db", "out"]

    def one(name: str):
        folder = tmp_path_factory.mktemp(re.sub(r"\W+", "_", name))
        shutil.copytree(base, folder, dirs_exist_ok=True)
        args, pattern = CASES[name](folder)
        before = digest(folder)
        proc = subprocess.run([*MAIN, *args], cwd=folder, capture_output=True,
                              text=True, timeout=300)
        return proc, pattern, before, digest(folder)

    # Two cases at a time: each is a process that spends most of its time importing.
    with ThreadPoolExecutor(2) as pool:
        return dict(zip(CASES, pool.map(one, CASES)))


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_exits_2_with_one_error_line_naming_the_cause_and_changes_no_file(outcomes, name):
    proc, pattern, before, after = outcomes[name]
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert proc.returncode == 2, proc.stderr
    assert len(errors) == 1, proc.stderr
    assert re.search(pattern, errors[0]), errors[0]
    assert after == before, f"files changed: {sorted(set(after.items()) ^ set(before.items()))}"
