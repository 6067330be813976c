"""Priors become the rows and kernels the seed's Sec. 2.4 says: checked against hand-written ones."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.errors import ModelError
from plantwise.identify.priors import (
    GainRatio,
    Layout,
    NoFeedthrough,
    PriorTerms,
    SettlingTime,
    StaticGain,
    TimeConstant,
)

LAYOUT = Layout(("fuel", "demand"), ("pressure", "level"), future=4, Ts=2.0)


def _terms(prior, output=0) -> PriorTerms:
    out = PriorTerms.empty()
    prior.terms(LAYOUT, output, out)
    return out


def test_theta_holds_the_markov_parameters_lag_by_lag():
    # theta_o = [h0[o, fuel], h0[o, demand], h1[o, fuel], ...]
    assert LAYOUT.size == 8
    assert LAYOUT.index(2, 1) == 5
    np.testing.assert_array_equal(LAYOUT.channel_rows(1), [1, 3, 5, 7])


def test_a_static_gain_is_the_sum_of_its_channels_markov_parameters():
    terms = _terms(StaticGain("demand", "pressure", -3.0, std=0.5))
    np.testing.assert_array_equal(terms.soft_C[0], [0, 1, 0, 1, 0, 1, 0, 1])
    assert terms.soft_d == [-3.0] and terms.soft_std == [0.5] and not terms.hard_C
    assert not _terms(StaticGain("demand", "pressure", -3.0), output=1).hard_C  # another output: nothing


def test_a_gain_ratio_is_one_hard_row():
    terms = _terms(GainRatio("pressure", "fuel", "demand", 2.0))
    np.testing.assert_array_equal(terms.hard_C[0], [1, -2, 1, -2, 1, -2, 1, -2])
    assert terms.hard_d == [0.0]


def test_no_feedthrough_and_settling_time_pin_single_markov_parameters():
    nf = _terms(NoFeedthrough(input="fuel"))
    np.testing.assert_array_equal(nf.hard_C[0], np.eye(8)[0])
    settled = _terms(SettlingTime("fuel", "pressure", time=3.0))  # 3 s = 1.5 samples: h2, h3 are zero
    np.testing.assert_array_equal(np.vstack(settled.hard_C), np.eye(8)[[4, 6]])


def test_a_time_constant_gives_the_tuned_correlated_kernel():
    terms = _terms(TimeConstant(4.0, input="demand"))
    (rows, K), = terms.kernels
    lam = np.exp(-2.0 / 4.0)
    np.testing.assert_array_equal(rows, [1, 3, 5, 7])
    np.testing.assert_allclose(K, [[lam ** max(a, b) for b in range(4)] for a in range(4)])


def test_channels_the_data_do_not_have_are_named_in_the_error():
    with pytest.raises(ModelError, match=r"no input 'steam'.*\['fuel', 'demand'\]"):
        _terms(StaticGain("steam", "pressure", 1.0))
    with pytest.raises(ModelError, match="beyond the future window"):
        _terms(SettlingTime("fuel", "pressure", time=8.0))


def test_describe_is_json_safe_and_leaves_out_unset_fields():
    assert NoFeedthrough(input="fuel").describe() == {"kind": "NoFeedthrough", "input": "fuel"}
