"""Units identified through the estimator registry from workflow settings: greyest and the cascade methods."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from support.workflow_demo import copy_demo, topology_text
from plantwise.data import IOData
from plantwise.errors import DataError, FileFormatError
from plantwise.identify import ESTIMATORS
from plantwise.plant import read_plant
from plantwise.workflows.settings import methods, read_settings
from plantwise.workflows.steam_network import network_spec
from plantwise.workflows.steps import boundary_data, identify_unit, read_experiment

GOOD = '[identification."*"]\nmethod = "arx"\nna = 1\nnb = [1, 1]\nnk = [1, 1]\n'
GREYBOX = '''
[identification.h1_boiler2]
method = "greyest"
structure = "support.unit_structures:boiler"
mix = 0.0
'''


@pytest.fixture
def describe(demo2, tmp_path):
    paths = copy_demo(demo2, tmp_path / "plant")
    base = topology_text(demo2)

    def read(tables: str):
        paths["plant"].write_text(base + tables, encoding="utf-8")
        plant = read_plant(paths["plant"])
        return plant, read_settings(paths["plant"], plant)

    return read


def test_every_registered_estimator_is_a_method_of_the_settings():
    assert set(ESTIMATORS) <= set(methods())
    assert {"greyest", "cascade_method1", "cascade_simo", "arx", "p4sid", "subspace"} <= set(methods())


def test_a_greybox_unit_from_settings_recovers_the_demo_boiler(describe, demo2):
    plant, settings = describe(GOOD + GREYBOX)
    unit = settings.identification["h1_boiler2"]
    assert unit.method == "greyest" and unit.estimator_options() == {"mix": 0.0}
    local = [boundary_data(plant, read_experiment(demo2[e], plant), "h1_boiler2") for e in ("step_test", "routine")]
    result = identify_unit("h1_boiler2", unit, local)
    assert result.model.provenance.method == "greyest"
    assert result.model.input_names == ("FF", "p") and result.model.output_names == ("SF",)
    # oracle: the physical parameters the demo plant was simulated with (equation noise: ARMAX-type predictor)
    truth = network_spec(houses=2, seed=0).boilers["h1_boiler2"]
    estimated = result.model.provenance.options["parameters"]
    for key in ("T", "V", "K"):
        assert estimated[key] == pytest.approx(truth[key], rel=0.1), key
    assert len(result.individual) == 2


@pytest.mark.parametrize(("tables", "message"), [
    (GREYBOX.replace("mix = 0.0", "mixture = 0.0"), r"unknown keys \['mixture'\].*greyest takes"),
    (GREYBOX.replace("mix = 0.0", 'mix = "half"'), r"mix must be int or float"),
    (GREYBOX + "prediction_horizon = 2.5\n", r"prediction_horizon must be int \(its default is None\)"),
    (GREYBOX.replace('structure = "support.unit_structures:boiler"\n', ""), r"lacks \['structure'\]"),
    (GREYBOX.replace(":boiler", ":not_a_factory"), r"structure = .*cannot be loaded"),
    (GREYBOX.replace("support.unit_structures", "support.no_such_module"), r"cannot be loaded"),
    (GREYBOX.replace('"greyest"', '"greyest2"'), r"method must be one of .*greyest"),
])
def test_bad_registered_tables_are_refused_naming_the_key(describe, tables, message):
    with pytest.raises(FileFormatError, match=message):
        describe(GOOD + tables)


TANKS = '''
inputs = ["v"]

[plant]
name = "two tanks"
Ts = 1

[submodels.tanks]
inputs = ["q"]
outputs = ["h_upper", "h_lower"]

[connections]
"tanks.q" = "v"

[outputs]
h_lower = "tanks.h_lower"
'''
G1 = ([0.0, 0.3], [1.0, -0.7])
G2 = ([0.0, 0.5], [1.0, -0.6])


@pytest.mark.parametrize(("method", "structure"), [("cascade_method1", "[1, 2]"), ("cascade_method2", "[1, 2]"),
                                                   ("cascade_two_step", "[1, 1]"), ("cascade_hinf", "[1, 2]"),
                                                   ("cascade_simo", "2")])
def test_a_cascade_unit_from_settings_is_the_cascade_realization_with_the_unit_names(tmp_path, method, structure):
    path = tmp_path / "tanks.toml"
    path.write_text(TANKS + f'\n[identification.tanks]\nmethod = "{method}"\nstructure = {structure}\nhorizon = 8\n',
                    encoding="utf-8")
    plant = read_plant(path)
    settings = read_settings(path, plant)
    rng = np.random.default_rng(3)
    v = rng.standard_normal(600)
    upper = signal.lfilter(*G1, v)
    lower = signal.lfilter(*G2, upper)
    y = np.column_stack([upper, lower]) + 0.01 * rng.standard_normal((600, 2))
    local = boundary_data(plant, IOData(y, v[:, None], output_names=["tanks.h_upper", "tanks.h_lower"],
                                        input_names=["v"], name="step"), "tanks")
    result = identify_unit("tanks", settings.identification["tanks"], [local])
    model = result.model
    assert model.input_names == ("q",) and model.output_names == ("h_upper", "h_lower")
    assert model.provenance.method == method and model.provenance.options["horizon"] == 8
    # oracle: the transfer functions the data were filtered with
    z = np.exp(1j * np.linspace(0.05, 3.0, 40))
    g1 = np.polyval(G1[0], z) / np.polyval(G1[1], z)
    response = model.freqresp(np.linspace(0.05, 3.0, 40)).response[:, :, 0]
    np.testing.assert_allclose(response[:, 0], g1, atol=0.02)
    np.testing.assert_allclose(response[:, 1], g1 * np.polyval(G2[0], z) / np.polyval(G2[1], z), atol=0.02)


def test_identify_method_filter_takes_its_choices_from_the_registry(demo1, tmp_path):
    from click.testing import CliRunner

    from plantwise.cli import cli

    paths = copy_demo(demo1, tmp_path / "data")
    plant = read_plant(paths["plant"])
    expected = sorted(n for n, s in read_settings(paths["plant"], plant).identification.items() if s.method == "p4sid")
    assert expected
    args = ["identify", str(paths["plant"]), str(paths["step_test"]), "--store", str(tmp_path / "m.db")]
    result = CliRunner().invoke(cli, [*args, "--method", "p4sid"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert sorted(json.loads(result.stdout.strip().splitlines()[-1])["models"]) == expected
    with pytest.raises(DataError, match=r"--method \['lasso'\] are not estimators; choose from .*greyest"):
        CliRunner().invoke(cli, [*args, "--method", "lasso"], catch_exceptions=False)
