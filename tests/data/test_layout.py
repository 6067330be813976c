"""SignalLayout: the one description of a data set's channels, shared by IOData and the chunk sources."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data import ArraySource, IOData, SignalLayout, as_chunk_source
from plantwise.errors import DataError


def test_default_and_given_names_counts_and_positions():
    layout = SignalLayout.of(2, 3, output_names=["T", "p", "L"])
    assert layout.input_names == ("u0", "u1") and layout.output_names == ("T", "p", "L")
    assert (layout.n_inputs, layout.n_outputs) == (2, 3)
    assert layout.indices(["L", "T"], "output") == [2, 0]
    assert layout.indices(None, "input") == [0, 1]
    assert layout.named and not SignalLayout.of(2, 3).named


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda: SignalLayout(("a", "a"), ("y",)), "duplicate"),
        (lambda: SignalLayout(("a",), ("a",)), "both an input and an output"),
        (lambda: SignalLayout.of(2, 1, input_names=["a"]), "1 names for 2 channels"),
        (lambda: SignalLayout.of(1, 1).indices(["q"], "output"), r"unknown output names \['q'\]; valid output names"),
        (lambda: SignalLayout.of(1, 2).indices(["y0", "y0"], "output"), "more than once"),
        (lambda: SignalLayout.of(1, 1).indices(["u0"], "state"), "kind must be"),
    ],
)
def test_bad_layouts_and_lookups_raise_data_errors(make, fragment):
    with pytest.raises(DataError, match=fragment):
        make()


def test_iodata_and_its_chunk_source_carry_the_same_layout():
    rng = np.random.default_rng(0)
    data = IOData(rng.standard_normal((8, 2)), rng.standard_normal((8, 1)), output_names=["T", "p"],
                  input_names=["FF"])
    assert data.layout == SignalLayout(("FF",), ("T", "p"))
    assert as_chunk_source(data).layout == data.layout
    assert data.channels(outputs=["p"]).layout == SignalLayout(("FF",), ("p",))
    assert ArraySource(u=np.ones((3, 1)), y=np.ones((3, 2))).layout == SignalLayout.of(1, 2)


def test_iodata_refuses_a_name_shared_by_an_input_and_an_output_through_the_layout():
    with pytest.raises(DataError, match="both an input and an output"):
        IOData(np.arange(4.0), np.arange(4.0) ** 2, output_names=["x"], input_names=["x"])
    with pytest.raises(DataError, match="both an input and an output"):
        ArraySource(u=np.ones((3, 1)), y=np.ones((3, 1)), input_names=["x"], output_names=["x"])
