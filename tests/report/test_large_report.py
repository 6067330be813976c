"""A run report stays usable at 1,000 units: bounded main page, a page per unit, figures of bounded count."""

from __future__ import annotations

import re

import pytest

from plantwise.report import Report
from plantwise.workflows.report import MAX_REPORT_BYTES, UNITS_DIR, write_report


@pytest.fixture
def cheap_figures(monkeypatch):
    """Figures drawn (matplotlib) but not rasterized: each becomes a 1 kB stand-in image; calls are counted."""
    made: list[str] = []

    def figure(self, fig, caption=None, alt=None):
        made.append(alt or caption or "")
        self._body().append(f'<figure><img src="data:image/png;base64,{"A" * 1000}" alt="stand-in"></figure>')

    monkeypatch.setattr(Report, "figure", figure)
    return made


def _sizes(run, cheap_figures) -> tuple[int, int]:
    cheap_figures.clear()
    path = write_report(run, run.output_dir / "report.html")
    return path.stat().st_size, len(cheap_figures)


def test_main_page_grows_by_a_bounded_amount_per_unit_and_figures_do_not_grow(make_run, cheap_figures):
    small, large = make_run(6), make_run(20)  # both past the number of groups with figures
    (bytes_small, figures_small), (bytes_large, figures_large) = _sizes(small, cheap_figures), _sizes(large, cheap_figures)
    per_unit = (bytes_large - bytes_small) / (len(large.units) - len(small.units))
    assert figures_large == figures_small
    assert per_unit < 2500, per_unit  # table row, map boxes and arrows, reduction and fit rows of a unit
    # the budget at 1,000 units leaves 2 MB for the figures, whose number does not grow
    assert bytes_small + 1000 * per_unit < MAX_REPORT_BYTES - 2_000_000


def test_every_unit_has_its_own_page_linked_from_table_and_map(make_run, cheap_figures):
    run = make_run(3)
    path = write_report(run, run.output_dir / "report.html")
    text = path.read_text(encoding="utf-8")
    pages = {p.name for p in (path.parent / UNITS_DIR).glob("*.html")}
    assert pages == {f"{name}.html" for name in run.units}
    links = set(re.findall(rf'href="{UNITS_DIR}/([^"]+)"', text))
    assert links == pages
    page = (path.parent / UNITS_DIR / "h2_boiler1.html").read_text(encoding="utf-8")
    assert 'href="../report.html"' in page and "<svg" in page and "b[FF]1" in page
    assert 'href="h2_header.html"' in page  # the other end of a connection links to its page
    assert "b[FF]1" not in text  # parameters are on the unit pages only


def test_a_rerun_removes_pages_of_units_no_longer_there(make_run, cheap_figures):
    run = make_run(2)
    folder = run.output_dir / UNITS_DIR
    folder.mkdir()
    (folder / "gone_unit.html").write_text("old", encoding="utf-8")
    write_report(run, run.output_dir / "report.html")
    assert not (folder / "gone_unit.html").exists() and (folder / "main.html").exists()


@pytest.mark.slow
def test_main_page_of_a_1000_unit_run_stays_under_the_documented_limit(make_run):
    run = make_run(200)
    path = write_report(run, run.output_dir / "report.html")
    assert len(run.units) == 1001
    assert path.stat().st_size < MAX_REPORT_BYTES
    assert len(list((path.parent / UNITS_DIR).glob("*.html"))) == 1001


def test_reductions_without_plant_wide_models_are_drawn_from_the_plant(make_run, cheap_figures, monkeypatch):
    # above PORT_NORM_STATES a configuration carries only its reduced group: the report assembles
    # the full and reduced plant-wide models of the two configurations it draws
    import dataclasses

    from plantwise.workflows import steps

    run = make_run(3)
    monkeypatch.setattr(steps, "GRAMIAN_UPDATE_STATES", 0)
    monkeypatch.setattr(steps, "PORT_NORM_STATES", 0)
    settings = dataclasses.replace(run.settings.reduction, groups={"h1": run.settings.reduction.groups["h1"]})
    reductions = steps.reduce_groups(run.identified, settings)
    assert all(r.full is None and r.group_model is not None for r in reductions)
    run = dataclasses.replace(run, reductions=reductions,
                              settings=dataclasses.replace(run.settings, reduction=settings))
    drawn = []
    original = steps.configuration_models
    monkeypatch.setattr("plantwise.workflows.report.configuration_models",
                        lambda *a, **k: drawn.append(a[1].units_on) or original(*a, **k))
    write_report(run, run.output_dir / "report.html")
    assert drawn == [reductions[0].units_on, reductions[1].units_on]
    assert sum("reduction of h1" in alt for alt in cheap_figures) == 2
