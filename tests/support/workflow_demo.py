"""Helpers of the workflow tests: private copies of a demo folder, its topology without the workflow tables."""

from __future__ import annotations

import shutil
from pathlib import Path

SETTINGS_MARK = "# ---- workflow settings"


def copy_demo(paths: dict[str, Path], folder: Path) -> dict[str, Path]:
    """A private copy of a demo folder (for tests that edit the description or the data)."""
    folder.mkdir(parents=True, exist_ok=True)
    src = paths["plant"].parent
    for item in src.iterdir():
        if item.is_file():
            shutil.copy2(item, folder / item.name)
    return {role: folder / p.name for role, p in paths.items()}


def topology_text(paths: dict[str, Path]) -> str:
    """The plant description without its workflow tables."""
    return paths["plant"].read_text(encoding="utf-8").split(SETTINGS_MARK)[0]
