"""Workflow tables of the plant description: which entry a unit gets, and how bad tables are refused."""

from __future__ import annotations

import re

import pytest

from support.workflow_demo import copy_demo, topology_text
from plantwise.errors import FileFormatError
from plantwise.identify import priors
from plantwise.plant import read_plant
from plantwise.workflows.settings import read_settings

REST = '''
[identification."h*_header"]
method = "arx"
na = 1
nb = [1, 1]
nk = [1, 1]

[identification."h*_pipe"]
method = "p4sid"
order = 1
priors = [{kind = "GainRatio", output = "F", numerator = "p_out", denominator = "p_in", ratio = -1.0}]

[identification.main]
method = "arx"
na = 1
nb = [1, 1]
nk = [1, 1]
'''
BOILERS = '''
[identification."h*_boiler*"]
method = "arx"
na = 2
nb = [2, 3]
nk = [1, 0]
'''
GOOD = BOILERS + REST


@pytest.fixture
def describe(demo2, tmp_path):
    """Write the demo topology with the given workflow tables; return a reader of its settings."""
    paths = copy_demo(demo2, tmp_path / "plant")
    base = topology_text(demo2)

    def read(tables: str):
        paths["plant"].write_text(base + tables, encoding="utf-8")
        return read_settings(paths["plant"], read_plant(paths["plant"]))

    return read


def test_exact_name_beats_every_pattern_and_the_last_matching_pattern_wins(describe):
    settings = describe(BOILERS + '''
[identification.h1_boiler2]
method = "arx"
na = 1
nb = [1, 1]

[identification."h1_boiler*"]
method = "subspace"
order = 2
''' + REST)
    ident = settings.identification
    assert ident["h1_boiler1"].method == "subspace" and ident["h1_boiler3"].method == "subspace"
    assert ident["h1_boiler2"].method == "arx" and ident["h1_boiler2"].options["na"] == 1  # exact, though earlier
    assert ident["h2_boiler1"].method == "arx" and ident["h2_boiler1"].options["na"] == 2
    assert ident["h2_pipe"].method == "p4sid" and ident["main"].options == {"na": 1, "nb": [1, 1], "nk": [1, 1]}
    assert set(ident) == {*(f"h{h}_boiler{b}" for h in (1, 2) for b in (1, 2, 3)), "h1_header", "h2_header",
                          "h1_pipe", "h2_pipe", "main"}


def test_a_broad_pattern_after_a_narrow_one_overrides_it(describe):
    settings = describe('''
[identification."h1_boiler*"]
method = "subspace"
order = 2
''' + BOILERS + REST)
    assert {settings.identification[f"h1_boiler{b}"].method for b in (1, 2, 3)} == {"arx"}


def test_defaults_and_priors_of_a_good_description(describe):
    settings = describe(GOOD)
    assert settings.draws == 200 and settings.uncertainty_method == "auto" and settings.reduction.groups == {} and settings.reduction.outputs is None
    assert settings.detection.false_alarm_rate == 1e-3 and settings.detection.calibration is None
    (prior,) = settings.identification["h1_pipe"].priors()
    assert isinstance(prior, priors.GainRatio)
    # the reuse key changes with any option
    other = describe(GOOD.replace("na = 2", "na = 3"))
    assert other.identification["h1_boiler1"].key() != settings.identification["h1_boiler1"].key()
    assert other.identification["h1_header"].key() == settings.identification["h1_header"].key()


BAD = {
    "unknown method": (GOOD.replace('method = "p4sid"', 'method = "lasso"'), r"method.*'lasso'"),
    "unknown key": (GOOD.replace("nk = [1, 0]", "nk = [1, 0]\norder = 3"), r"unknown keys \['order'\]"),
    "missing orders": (GOOD.replace("nb = [2, 3]\n", ""), r"lacks \['nb'\]"),
    "pattern matching no unit": (GOOD + '\n[identification."boiler*"]\nmethod = "arx"\nna = 1\nnb = [1, 1]\n',
                                 r"\['boiler\*'\] match no submodel"),
    "declared unit without entry": (GOOD.split("[identification.main]")[0], r"'main' has no model"),
    "unknown prior kind": (GOOD.replace('kind = "GainRatio"', 'kind = "Bogus"'), r"priors.*Bogus"),
    "prior with wrong arguments": (GOOD.replace("ratio = -1.0", "ratio = -1.0, slope = 2"), r"priors.*slope"),
    "prior without its arguments": (GOOD.replace(', ratio = -1.0', ''), r"priors.*ratio"),
    "reduction group matching nothing": (GOOD + '\n[reduction.groups]\nh9 = "h9_boiler*"\n', r"h9.*matches no"),
    "reduction outputs matching nothing": (GOOD + '\n[reduction]\noutputs = ["nope*"]\n',
                                           r"reduction.outputs \['nope\*'\]"),
    "unknown reduction key": (GOOD + '\n[reduction]\nrank = 2\n', r"unknown keys \['rank'\] in \[reduction\]"),
    "negative reduction order": (GOOD + "\n[reduction]\norder = -1\n", r"reduction.order.*-1"),
    "fractional reduction order": (GOOD + "\n[reduction]\norder = 1.5\n", r"reduction.order.*1.5"),
    "boolean reduction order": (GOOD + "\n[reduction]\norder = true\n", r"reduction.order.*True"),
    "unknown reduction method": (GOOD + '\n[reduction]\nmethod = "hankel"\n', r"reduction.method.*hankel"),
    "unknown configurations": (GOOD + '\n[reduction]\nconfigurations = "some"\n', r"reduction.configurations"),
    "zero all_up_to": (GOOD + "\n[reduction]\nall_up_to = 0\n", r"reduction.all_up_to.*0"),
    "named configuration of an unknown group": (
        GOOD + '\n[reduction.groups]\nh1 = "h1_boiler*"\n[reduction.named_configurations]\nh7 = [["h1_boiler1"]]\n',
        r"named_configurations\] h7: not a group"),
    "named configuration matching no unit": (
        GOOD + '\n[reduction.groups]\nh1 = "h1_boiler*"\n[reduction.named_configurations]\nh1 = [["h2_boiler1"]]\n',
        r"named_configurations\] h1: \['h2_boiler1'\] matches no unit"),
    "empty named configuration": (
        GOOD + '\n[reduction.groups]\nh1 = "h1_boiler*"\n[reduction.named_configurations]\nh1 = [[]]\n',
        r"named_configurations\] h1: give a list of non-empty lists"),
    "zero false-alarm rate": (GOOD + "\n[detection]\nfalse_alarm_rate = 0\n", r"detection.false_alarm_rate"),
    "false-alarm rate above one": (GOOD + "\n[detection]\nfalse_alarm_rate = 1.5\n", r"detection.false_alarm_rate"),
    "text false-alarm rate": (GOOD + '\n[detection]\nfalse_alarm_rate = "low"\n', r"detection.false_alarm_rate"),
    "negative sensor std": (GOOD + "\n[detection]\nsensor_std = -0.1\n", r"detection.sensor_std"),
    "boolean sensor std": (GOOD + "\n[detection]\nsensor_std = true\n", r"detection.sensor_std"),
    "unknown detection key": (GOOD + "\n[detection]\nwindow = 5\n", r"unknown keys \['window'\] in \[detection\]"),
    "negative draws": (GOOD + "\n[uncertainty]\ndraws = -5\n", r"uncertainty.draws.*-5"),
    "fractional draws": (GOOD + "\n[uncertainty]\ndraws = 2.5\n", r"uncertainty.draws.*2.5"),
    "unknown uncertainty method": (GOOD + "\n[uncertainty]\nmethod = \"bootstrap\"\n", r"uncertainty.method.*bootstrap"),
    "unknown uncertainty key": (GOOD + "\n[uncertainty]\ndraw = 5\n", r"unknown keys \[.draw.\] in \[uncertainty\]"),
    "negative na": (GOOD.replace("na = 2", "na = -2"), r"na"),
    "nb of the wrong length": (GOOD.replace("nb = [2, 3]", "nb = [2, 3, 4]"), r"nb"),
    "zero subspace order": (GOOD.replace('method = "p4sid"\norder = 1', 'method = "p4sid"\norder = 0'), r"order"),
    "text future window": (GOOD.replace('order = 1\n', 'order = 1\nfuture = "ten"\n'), r"future must be a positive"),
    "subspace horizon for p4sid": (GOOD.replace('order = 1\n', 'order = 1\nhorizon = 10\n'), r"unknown keys \['horizon'\]"),
}


def test_groups_above_the_limit_reduce_all_on_and_the_named_configurations_only(describe):
    settings = describe(GOOD + '''
[reduction]
all_up_to = 2
[reduction.groups]
h1 = "h1_boiler*"
h2 = ["h2_boiler1", "h2_boiler2"]
[reduction.named_configurations]
h1 = [["h1_boiler3", "h1_boiler1"], ["h1_boiler2"], ["h1_boiler*"]]
''').reduction
    assert settings.configurations_of("h1") == [("h1_boiler1", "h1_boiler2", "h1_boiler3"),
                                                ("h1_boiler1", "h1_boiler3"), ("h1_boiler2",)]
    assert settings.configurations_of("h2") == [("h2_boiler1", "h2_boiler2"), ("h2_boiler1",), ("h2_boiler2",)]


def test_every_subset_of_a_small_group_is_a_configuration(describe):
    settings = describe(GOOD + '\n[reduction.groups]\nh1 = "h1_boiler*"\n').reduction
    configs = settings.configurations_of("h1")
    assert len(configs) == len(set(configs)) == 2**3 - 1 and configs[0] == settings.groups["h1"]


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_table_is_a_file_format_error_naming_the_key(describe, case):
    tables, message = BAD[case]
    with pytest.raises(FileFormatError, match=message) as info:
        describe(tables)
    assert "plant.toml" in str(info.value)  # the message says which file
    assert re.search(message, str(info.value).splitlines()[0])
