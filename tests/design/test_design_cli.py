"""The ``plantwise design`` command: input design for one input of a stored ARX unit (seed Sec. 2.10)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from plantwise.design import FIRSpectrum, design_input, sample_autocovariance
from plantwise.models import ARX, StateSpace
from plantwise.store import ModelStore
from plantwise.workflows.cli import design as design_command

UNIT = ARX(a=[1.0, -0.8], b=[[0.5, 0.2], [0.3]], nk=[1, 2], noise_variance=0.04, input_names=["FF", "p"])


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "models.db"
    with ModelStore(path) as s:
        s.put("boiler1", UNIT)
        s.put("header", StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["inflow"], output_names=["p"]))
    return str(path)


def test_design_command_designs_the_input_of_the_named_channel(db, tmp_path):
    out = tmp_path / "ff.csv"
    result = CliRunner().invoke(design_command, ["--unit", "boiler1", "--input", "p", "--store", db, "--samples",
                                                 "4000", "--lags", "3", "--output", str(out)])
    assert result.exit_code == 0, result.output + repr(result.exception)
    summary = json.loads(result.output.strip().splitlines()[-1])
    # oracle: the SISO ARX of the excited channel (the other input rests at zero)
    siso = ARX(a=UNIT.a, b=[UNIT.b[1]], nk=UNIT.nk[1], noise_variance=UNIT.noise_variance)
    expected = design_input(siso, FIRSpectrum(1, 3), 4000, 100.0, np.eye(2))
    assert summary["power"] == pytest.approx(expected.power, rel=1e-6)
    u = pd.read_csv(out)["p"].to_numpy()
    assert u.size == 4000
    # the written signal has the designed power: Bartlett's standard error of a sample variance of
    # an MA process, sqrt(2/N sum_{|k|<=M} R_k^2), five times
    R = expected.spectrum.autocovariance[:, 0, 0]
    se = np.sqrt(2 / u.size * (R[0] ** 2 + 2 * np.sum(R[1:] ** 2)))
    assert abs(sample_autocovariance(u, 0)[0, 0, 0] - expected.power) < 5 * se


@pytest.mark.parametrize(("unit", "channel", "message"), [("boiler1", "q", "has inputs"), ("header", "inflow", "ARX")])
def test_design_command_rejects_unknown_inputs_and_other_models(db, tmp_path, unit, channel, message):
    result = CliRunner().invoke(design_command, ["--unit", unit, "--input", channel, "--store", db,
                                                 "--output", str(tmp_path / "u.csv")])
    assert result.exit_code != 0
    assert message in result.output + str(result.exception)
