"""Report page: one valid, self-contained HTML5 file, escaped text, atomic writes."""

from __future__ import annotations

import base64
import os
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from plantwise.errors import DataError
from plantwise.report import Report, figures

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.attrs: list[tuple[str, dict[str, str | None]]] = []
        self.doctype: str | None = None

    def handle_decl(self, decl: str) -> None:
        self.doctype = decl

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.append((tag, dict(attrs)))

    def of(self, tag: str) -> list[dict[str, str | None]]:
        return [a for t, a in self.attrs if t == tag]


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    page.close()
    return page


def _report() -> Report:
    report = Report("Run <7>", subtitle="boiler house & header")
    report.section("Summary", "First paragraph.\n\nSecond <i>paragraph</i>.")
    report.table([{"unit": "<b>", "fit": 97.1234567, "n": 3}, {"unit": "boiler2"}], caption="Fits")
    report.section("Figures")
    report.figure(figures.singular_values([3.0, 1.0, 0.01], order=2), caption="Order evidence")
    report.figure(figures.singular_values([1.0, 0.5]), alt="Second")
    report.section("Summary")  # same title again: still a distinct anchor
    report.preformatted("a  <b>\n  c")
    return report


def test_written_page_is_html5_with_charset_toc_and_embedded_pngs(tmp_path):
    path = _report().write(tmp_path / "report.html")
    text = path.read_text(encoding="utf-8")
    page = _parse(text)
    assert page.doctype == "DOCTYPE html"
    assert {"charset": "utf-8"} in page.of("meta")
    assert page.tags[:2] == ["html", "head"] and "title" in page.tags and "style" in page.tags
    images = page.of("img")
    assert len(images) == 2
    for img in images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)
        assert base64.b64decode(img["src"][len(prefix):], validate=True).startswith(PNG_SIGNATURE)
        assert img["alt"]
    assert [img["alt"] for img in images] == ["Order evidence", "Second"]


def test_page_references_nothing_outside_itself(tmp_path):
    text = _report().write(tmp_path / "report.html").read_text(encoding="utf-8")
    lowered = text.lower()
    for marker in ("http://", "https://", 'src="//', 'href="//', "<script", "<link", "@import", "url("):
        assert marker not in lowered
    assert all(a["href"].startswith("#") for a in _parse(text).of("a"))


def test_toc_anchors_resolve_to_unique_section_ids():
    page = _parse(_report().to_html())
    ids = [a["id"] for _, a in page.attrs if "id" in a]
    assert len(ids) == len(set(ids)) == 3
    hrefs = [a["href"][1:] for a in page.of("a")]
    assert hrefs == ids


def test_text_and_table_cells_are_escaped_and_numbers_formatted():
    text = _report().to_html()
    assert "<td>&lt;b&gt;</td>" in text and "<b>" not in text
    assert "<title>Run &lt;7&gt;</title>" in text and "boiler house &amp; header" in text
    assert "<p>First paragraph.</p>\n<p>Second &lt;i&gt;paragraph&lt;/i&gt;.</p>" in text
    assert '<td class="num">97.12</td><td class="num">3</td>' in text
    assert "<tr><td>boiler2</td><td></td><td></td></tr>" in text  # missing values are empty cells
    assert "<pre>a  &lt;b&gt;\n  c</pre>" in text


def test_table_uses_given_columns_and_float_format():
    report = Report("t")
    report.table([{"a": 1.0 / 3, "b": np.float64(2.5), "c": True}], columns=["b", "a"], float_format="{:.2f}")
    text = report.to_html()
    assert '<th scope="col">b</th><th scope="col">a</th>' in text
    assert '<td class="num">2.50</td><td class="num">0.33</td>' in text
    with pytest.raises(DataError, match="float_format"):
        report.table([{"a": 1.0}], float_format="{:d}")


def test_figure_closes_a_pyplot_figure():
    import matplotlib.pyplot as plt

    fig = plt.figure()
    Report("t").figure(fig)
    assert not plt.fignum_exists(fig.number)


def test_write_leaves_no_temporary_file(tmp_path):
    _report().write(tmp_path / "report.html")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_failed_render_leaves_an_existing_report_untouched(tmp_path, monkeypatch):
    path = tmp_path / "report.html"
    path.write_text("old report", encoding="utf-8")

    def broken(self):
        raise RuntimeError("render failed")

    monkeypatch.setattr(Report, "to_html", broken)
    with pytest.raises(RuntimeError, match="render failed"):
        _report().write(path)
    assert path.read_text(encoding="utf-8") == "old report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_interrupted_write_removes_the_temporary_file_and_keeps_the_old_report(tmp_path, monkeypatch):
    path = tmp_path / "report.html"
    path.write_text("old report", encoding="utf-8")

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _report().write(path)
    assert path.read_text(encoding="utf-8") == "old report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_write_into_a_missing_folder_names_the_folder(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        Report("t").write(tmp_path / "nowhere" / "report.html")


def test_write_returns_the_path_readable_by_others(tmp_path):
    path = Report("t").write(str(tmp_path / "r.html"))
    assert isinstance(path, Path) and path.stat().st_mode & 0o044 == 0o044


def test_figures_are_also_written_as_the_same_png_files(tmp_path):
    report = _report()
    page = _parse(report.to_html())
    paths = report.write_figures(tmp_path / "figures")
    assert [p.name for p in paths] == ["01-order-evidence.png", "02-second.png"]
    embedded = [base64.b64decode(img["src"].split(",", 1)[1]) for img in page.of("img")]
    assert [p.read_bytes() for p in paths] == embedded


def test_interactive_table_is_marked_for_the_script_and_still_a_plain_table():
    from plantwise.report import Link

    report = Report("t")
    report.table([{"unit": Link("h1_boiler1", "units/h1_boiler1.html"), "fit": 97.5}], interactive=True)
    text = report.to_html()
    page = _parse(text)
    assert {"data-pw-table": None} in page.of("table")
    assert '<td><a href="units/h1_boiler1.html">h1_boiler1</a></td>' in text
    assert text.count("<script>") == 1 and "table[data-pw-table]" in text
    assert "http" not in text.lower().replace("http-equiv", "")


def test_links_must_stay_inside_the_report():
    from plantwise.report import Link

    for href in ("https://example.org/x.html", "//cdn/x.js", "javascript:alert(1)", "file:///etc/passwd"):
        with pytest.raises(DataError, match="relative URL"):
            Link("x", href)
    report = Report("t")
    report.links([Link("back", "../report.html")])
    assert '<p class="links"><a href="../report.html">back</a></p>' in report.to_html()


def test_svg_chart_is_inline_and_checked():
    from plantwise.report import line_chart

    report = Report("t")
    report.chart(line_chart({"m": ([1.0, 10.0, 100.0], [1.0, 0.5, 0.01])}, xlog=True, ylog=True, marker=10.0),
                 caption="c")
    text = report.to_html()
    assert '<figure class="chart"><svg' in text and "<polyline" in text and "<img" not in text
    with pytest.raises(DataError, match="svg"):
        report.chart("<img>")
    with pytest.raises(DataError, match="two finite points"):
        line_chart({"m": ([1.0, 2.0], [1.0, -1.0])}, ylog=True)
    with pytest.raises(DataError, match="equal lengths"):
        line_chart({"m": ([1.0, 2.0], [1.0])})
