"""The layers of docs/architecture.md hold: import-linter's contract in pyproject.toml (issue 19, item 5)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint(package_root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    return subprocess.run(
        [str(LINT_IMPORTS), str(ROOT / "pyproject.toml"), "--no-cache"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )


def test_no_package_imports_from_a_layer_above_it() -> None:
    result = _lint(ROOT / "src")
    assert result.returncode == 0, result.stdout + result.stderr


def test_an_upward_import_breaks_the_contract(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "src" / "plantwise", tmp_path / "plantwise",
                    ignore=shutil.ignore_patterns("__pycache__"))
    kernel = tmp_path / "plantwise" / "linalg" / "__init__.py"
    kernel.write_text(kernel.read_text() + "\nfrom plantwise.workflows import steps  # noqa: E402,F401\n")
    result = _lint(tmp_path)
    assert result.returncode != 0
    assert "plantwise.linalg is not allowed to import plantwise.workflows" in result.stdout
