"""A run result of the demo steam network at any size, made without identifying anything.

Every unit's "identified" model is its true ARX model, the reductions are stand-ins with one-state
models, the validation signals are short: what the report writes per unit is real, at a cost of
seconds for 1,000 units.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.models import StateSpace
from plantwise.workflows.run import RunResult
from plantwise.workflows.settings import DetectionSettings, ReductionSettings, UnitSettings, WorkflowSettings
from plantwise.workflows.steam_network import BOILERS_PER_HOUSE, network_spec, steam_network
from plantwise.workflows.steps import ConfigurationReduction, UnitResult, Validation

_ARX = {"na": 2, "nb": [2, 3], "nk": [1, 0]}


def _reductions(groups: dict[str, tuple[str, ...]]) -> list[ConfigurationReduction]:
    full = StateSpace([[0.9]], [[0.1]], [[1.0]], Ts=1.0, input_names=["w"], output_names=["z"])
    reduced = StateSpace([[0.89]], [[0.11]], [[1.0]], Ts=1.0, input_names=["w"], output_names=["z"])
    return [ConfigurationReduction(group=g, units_on=on, states_group=2 * len(on), order=2, states_full=40,
                                   states_reduced=40 - 2 * len(on) + 2, hinf_error=1e-3, hinf_full=1.0, stable=True,
                                   full=full, reduced=reduced)
            for g, members in groups.items() for k in range(len(members), 0, -1) for on in combinations(members, k)]


def fake_run(houses: int, folder: Path) -> RunResult:
    """The run result of a demo network of ``houses`` houses (5 units each, and the main header)."""
    plant = steam_network(network_spec(houses=houses))
    groups = {f"h{h}": tuple(f"h{h}_boiler{b}" for b in range(1, BOILERS_PER_HOUSE + 1))
              for h in range(1, houses + 1)}
    settings = WorkflowSettings(identification={n: UnitSettings("arx", dict(_ARX)) for n in plant.submodels},
                                reduction=ReductionSettings(groups=groups), detection=DetectionSettings(), draws=0)
    units = {}
    for name, sub in plant.submodels.items():
        model = sub.polynomial
        units[name] = UnitResult(name=name, settings=settings.identification[name], model=model,
                                 individual={"step_test": model, "routine": model},
                                 consistency={"statistic": 3.2, "dof": 7, "p_value": 0.87, "consistent": True},
                                 fit={y: 95.0 for y in model.output_names},
                                 fit_one_step={y: 99.0 for y in model.output_names}, store_version=1)
    time = np.arange(200.0)
    outputs = list(plant.outputs)
    measured = {z: np.sin(time / (20 + i % 7)) for i, z in enumerate(outputs)}
    validation = Validation(name="validation", time=time, measured=measured,
                            simulated={z: 0.98 * m for z, m in measured.items()}, fit={z: 93.0 for z in outputs})
    data = IOData(np.sin(np.arange(100.0))[:, None], np.cos(np.arange(100.0))[:, None], output_names=["y"],
                  input_names=["u"])
    return RunResult(plant_file=folder / "plant.toml", plant=plant, identified=plant, settings=settings,
                     experiments={"step_test": data, "routine": data}, units=units, uncertainty=None,
                     reductions=_reductions(groups), validation=validation, monitoring=None, store_url=None,
                     output_dir=folder)


@pytest.fixture
def make_run(tmp_path):
    """``make_run(houses)``: a fake run result in a fresh folder of ``tmp_path``."""
    def make(houses: int) -> RunResult:
        folder = tmp_path / f"houses{houses}"
        folder.mkdir()
        return fake_run(houses, folder)
    return make
