"""The opening plant map: a unit's place from groups and name prefixes, one level per box, arrows aggregated."""

from __future__ import annotations

import re

import pytest

from plantwise.errors import StructureError
from plantwise.report import Report, plant_map, unit_paths
from plantwise.workflows.steam_network import network_spec, steam_network


def _houses(n: int):
    plant = steam_network(network_spec(houses=n))
    return plant, {f"h{h}": [f"h{h}_boiler{b}" for b in (1, 2, 3)] for h in range(1, n + 1)}


def test_units_are_placed_by_group_then_by_name_prefix():
    units = ["h1_boiler1", "h1_boiler2", "h1_header", "h2_pump", "h2_valve", "feed_pump", "main"]
    paths = unit_paths(units, groups={"fired": ["h1_boiler1", "h1_boiler2"], "h2": ["h2_pump"]})
    assert paths == {"h1_boiler1": ("h1", "fired"), "h1_boiler2": ("h1", "fired"), "h1_header": ("h1",),
                     "h2_pump": ("h2",), "h2_valve": ("h2",), "feed_pump": (), "main": ()}
    assert unit_paths(units, separator=None) == dict.fromkeys(units, ())
    mixed = unit_paths(["a_x", "b_x"], groups={"pair": ["a_x", "b_x"]})
    assert mixed == {"a_x": ("pair",), "b_x": ("pair",)}  # a group across prefixes stays whole, at the top


def test_bad_groups_are_structure_errors():
    with pytest.raises(StructureError, match="does not have"):
        unit_paths(["a"], groups={"g": ["b"]})
    with pytest.raises(StructureError, match="one group"):
        unit_paths(["a", "b"], groups={"g": ["a"], "h": ["a", "b"]})


def test_top_level_shows_houses_as_boxes_and_each_house_waits_in_a_template():
    plant, groups = _houses(3)
    fragment = plant_map(plant, groups=groups, unit_href={"main": "units/main.html"})
    top, templates = fragment.split("<template", 1)
    assert re.findall(r'data-open="(L\d+)"', top) == ["L1", "L2", "L3"]
    assert 'href="units/main.html"' in top and ">h1_boiler1<" not in top
    assert re.findall(r'<template data-level="(L\d)" data-parent="L0" data-title="(h\d)"', fragment) == [
        ("L1", "h1"), ("L2", "h2"), ("L3", "h3")]
    house = re.search(r'data-level="L2".*?</template>', fragment, flags=re.S).group(0)
    assert all(f">h2_{u}<" in house for u in ("boiler1", "boiler2", "boiler3", "header", "pipe"))
    assert 'stroke-dasharray="5 3"' in house and ">main<" in house  # the neighbour outside, dashed
    assert "h2_pipe.F \u2192 main.F" in house


def test_arrows_between_boxes_carry_every_signal_once():
    plant, groups = _houses(2)
    top = plant_map(plant, groups=groups).split("<template", 1)[0]
    tips = re.findall(r"<path [^>]*><title>([^<]*)</title>", top)
    into_main = [t for t in tips if t.startswith("h1 \u2192 main")]
    assert into_main == ["h1 \u2192 main: h1_pipe.F \u2192 main.F"]
    assert len(tips) == len(set(t.split(":")[0] for t in tips))  # one arrow per pair of boxes


def test_a_tall_layer_wraps_into_a_frame_that_takes_its_arrows():
    plant, groups = _houses(40)
    top = plant_map(plant, groups=groups).split("<template", 1)[0]
    assert "40 boxes of one layer" in top
    tips = re.findall(r"<path [^>]*><title>([^<]*)</title>", top)
    assert len(tips) < 10  # inputs -> frame, frame -> main, main -> frame, ..., not 40 of each


def test_report_with_a_map_carries_its_script_and_a_plain_report_none():
    plant, groups = _houses(1)
    with_map = Report("t")
    with_map.plant_map(plant, groups=groups)
    assert "<script>" in with_map.to_html() and "<script>" not in Report("t").to_html()
