"""Shared demo plants for the workflow tests: written once per session (seed 0), never modified in place."""

from __future__ import annotations

from pathlib import Path

import pytest

from plantwise.workflows.steam_network import write_demo


@pytest.fixture(scope="session")
def demo2(tmp_path_factory) -> dict[str, Path]:
    """Two boiler houses (11 units), 1500 samples per estimation experiment."""
    return write_demo(tmp_path_factory.mktemp("demo2"), houses=2, seed=0, n_samples=1500)


@pytest.fixture(scope="session")
def demo1(tmp_path_factory) -> dict[str, Path]:
    """One boiler house (6 units), 1200 samples per estimation experiment."""
    return write_demo(tmp_path_factory.mktemp("demo1"), houses=1, seed=0, n_samples=1200)


@pytest.fixture(scope="session")
def run2(demo2, tmp_path_factory):
    """The whole workflow (without the report) on the two-house demo; store and record in a private folder."""
    from plantwise.workflows.run import run_workflow

    folder = tmp_path_factory.mktemp("run2")
    return run_workflow(demo2["plant"], [demo2["step_test"], demo2["routine"]], validation=demo2["validation"],
                        monitoring=demo2["monitoring"], store=folder / "models.db", output_dir=folder / "out",
                        report=False)
