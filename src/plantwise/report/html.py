"""A self-contained HTML report page: sections, text, tables, figures and an opening plant map in one file.

The page has inline CSS, figures as ``data:image/png;base64`` URIs or inline
SVG, and no reference to anything on a network (no scripts, fonts or style
sheets from outside), so it can be mailed, archived or opened offline as it
is. Interactive tables and the plant map bring one small inline script
(:mod:`plantwise.report.scripts`); without JavaScript the page stays readable.
Links to other pages (:class:`Link`) are relative, e.g. per-unit pages in a
folder beside the report.
"""

from __future__ import annotations

import base64
import html
import io
import numbers
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from plantwise import __version__
from plantwise._files import atomic_write
from plantwise.errors import DataError
from plantwise.report import scripts
from plantwise.report.plant_map import plant_map

if TYPE_CHECKING:
    from plantwise.plant import Plant

__all__ = ["Report", "Link"]

_DPI = 110

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0;
       color: #1d2733; background: #fafbfc; line-height: 1.45; }
header, nav, main, footer { max-width: 1100px; margin: 0 auto; padding: 0 1.5rem; }
header { padding-top: 1.5rem; }
h1 { margin-bottom: 0.2rem; }
.subtitle { margin-top: 0; color: #566577; }
nav { border-bottom: 1px solid #d8dee6; padding-bottom: 0.8rem; }
nav ol { columns: 2; margin: 0.3rem 0; }
section { margin: 2rem 0; }
h2 { border-bottom: 2px solid #2b4c7e; padding-bottom: 0.2rem; }
figure { margin: 1rem 0; background: white; border: 1px solid #e1e6ec; padding: 0.6rem; }
figure img { max-width: 100%; height: auto; display: block; margin: 0 auto; }
figure.chart svg { max-width: 100%; height: auto; display: block; margin: 0 auto; }
.links { font-size: 0.9rem; }
figcaption { font-size: 0.9rem; color: #3b4a5c; margin-top: 0.4rem; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; background: white; }
caption { text-align: left; font-weight: 600; padding-bottom: 0.3rem; }
th, td { border: 1px solid #d8dee6; padding: 0.25rem 0.6rem; }
th { background: #eef3fa; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f1f3f6; border: 1px solid #e1e6ec; padding: 0.7rem; overflow-x: auto; font-size: 0.85rem; }
footer { color: #7a8796; font-size: 0.8rem; padding-bottom: 2rem; }
"""


_SCHEME = re.compile(r"^([a-z][a-z0-9+.-]*:|//)", re.IGNORECASE)


@dataclass(frozen=True)
class Link:
    """A table cell or a line of text that links to another file of the report (a relative URL).

    Parameters
    ----------
    text : str
        What the reader sees (escaped).
    href : str
        A relative URL such as ``units/h1_boiler1.html`` or ``#s2-plant``.

    Raises
    ------
    DataError
        ``href`` has a scheme or starts with ``//``: the report would depend on something outside it.
    """

    text: str
    href: str

    def __post_init__(self) -> None:
        if _SCHEME.match(str(self.href)):
            raise DataError(f"link {self.href!r} leaves the report; give a relative URL (e.g. units/name.html).")

    def html(self) -> str:
        """The ``<a>`` element."""
        return f'<a href="{html.escape(str(self.href))}">{html.escape(str(self.text))}</a>'


def _paragraphs(text: str) -> str:
    blocks = [block.strip() for block in re.split(r"\n\s*\n", str(text))]
    return "\n".join(f"<p>{html.escape(block)}</p>" for block in blocks if block)


def _slug(title: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")[:40] or "section"


def _cell(value: Any, float_format: str) -> str:
    if value is None:
        return "<td></td>"
    if isinstance(value, Link):
        return f"<td>{value.html()}</td>"
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return f'<td class="num">{int(value)}</td>'
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return f'<td class="num">{html.escape(float_format.format(float(value)))}</td>'
    return f"<td>{html.escape(str(value))}</td>"


class Report:
    """An HTML report built section by section and written as one self-contained file.

    Parameters
    ----------
    title : str
        Page title and heading.
    subtitle : str, optional
        A line under the heading (e.g. the plant and the date of the run).

    Notes
    -----
    Content is added in order: :meth:`section` starts a section (listed in the
    table of contents); :meth:`paragraph`, :meth:`table`, :meth:`figure` and
    :meth:`preformatted` append to the current one. All text is escaped, so
    signal names such as ``<b>`` show literally. Figures are rendered to PNG
    when added, which keeps memory flat however many a report holds.

    Examples
    --------
    >>> report = Report("Run 7", subtitle="boiler house")
    >>> report.section("Summary", "Three units identified.")
    >>> report.table([{"unit": "boiler1", "fit": 97.123456}], caption="Fits")
    >>> page = report.to_html()
    >>> page.startswith("<!DOCTYPE html>"), '<td class="num">97.12</td>' in page
    (True, True)
    """

    def __init__(self, title: str, subtitle: str | None = None) -> None:
        self.title = str(title)
        self.subtitle = None if subtitle is None else str(subtitle)
        self._preamble: list[str] = []
        self._sections: list[tuple[str, str, list[str]]] = []
        self._images: list[tuple[str, bytes]] = []
        self._scripted = False

    def _body(self) -> list[str]:
        return self._sections[-1][2] if self._sections else self._preamble

    def section(self, title: str, text: str | None = None) -> None:
        """Start a new section, with optional plain text (paragraphs separated by blank lines).

        Parameters
        ----------
        title : str
            Section heading, also listed in the table of contents.
        text : str, optional
            Plain text appended as by :meth:`paragraph`.
        """
        anchor = f"s{len(self._sections) + 1}-{_slug(str(title))}"
        self._sections.append((anchor, str(title), []))
        if text is not None:
            self.paragraph(text)

    def paragraph(self, text: str) -> None:
        """Append plain text; blank lines separate paragraphs.

        Parameters
        ----------
        text : str
            Plain text (escaped, not HTML).
        """
        self._body().append(_paragraphs(text))

    def preformatted(self, text: str) -> None:
        """Append text in a fixed-width block, whitespace kept (e.g. ``Plant.describe()``).

        Parameters
        ----------
        text : str
            The text (escaped).
        """
        self._body().append(f"<pre>{html.escape(str(text))}</pre>")

    def table(
        self,
        rows: Sequence[Mapping[str, Any]],
        columns: Sequence[str] | None = None,
        caption: str | None = None,
        float_format: str = "{:.4g}",
        interactive: bool = False,
    ) -> None:
        """Append a table with one row per mapping; ``interactive`` makes it sortable and filterable.

        Parameters
        ----------
        rows : sequence of mapping str -> value
            Row values by column name; a missing value is an empty cell.
        columns : sequence of str, optional
            Columns in order; default every key of the rows in order of appearance.
        caption : str, optional
            Table caption.
        float_format : str
            ``str.format`` pattern for real numbers; integers print in full,
            a :class:`Link` as a link, anything else as escaped ``str(value)``.
        interactive : bool
            Sort by clicking a column header (again: descending; numbers as
            numbers, empty cells last) and filter rows with a text box (every
            word must occur in the row). Long tables scroll inside a frame with
            the header kept in view. Without JavaScript the table is as usual.

        Raises
        ------
        DataError
            A row is not a mapping, or ``float_format`` cannot format a number.
        """
        rows = list(rows)
        if not all(isinstance(row, Mapping) for row in rows):
            raise DataError("rows must be a sequence of mappings column -> value (e.g. a list of dicts).")
        try:
            float_format.format(1.5)
        except (ValueError, IndexError, KeyError) as exc:
            raise DataError(f"float_format {float_format!r} cannot format a number: {exc}.") from None
        cols = list(columns) if columns is not None else list(dict.fromkeys(k for row in rows for k in row))
        head = "".join(f'<th scope="col">{html.escape(str(c))}</th>' for c in cols)
        body = "\n".join(
            "<tr>" + "".join(_cell(row.get(c), float_format) for c in cols) + "</tr>" for row in rows
        )
        cap = "" if caption is None else f"<caption>{html.escape(str(caption))}</caption>"
        table = f"<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody></table>"
        if interactive:
            self._scripted = True
            self._body().append(f'<div class="pw-scroll"><table data-pw-table>{cap}{table}</div>')
        else:
            self._body().append(f"<table>{cap}{table}")

    def links(self, links: Sequence[Link]) -> None:
        """Append a line of links to other files of the report (e.g. back to the main page).

        Parameters
        ----------
        links : sequence of Link
        """
        items = list(links)
        if not all(isinstance(link, Link) for link in items):
            raise DataError("links needs a sequence of plantwise.report.Link.")
        self._body().append('<p class="links">' + " \u00b7 ".join(link.html() for link in items) + "</p>")

    def chart(self, svg: str, caption: str | None = None) -> None:
        """Append an inline SVG chart made by :mod:`plantwise.report.svgchart` (small, crisp, no PNG).

        Parameters
        ----------
        svg : str
            The ``<svg>`` element, as :func:`plantwise.report.svgchart.line_chart` returns it.
        caption : str, optional
            Caption under the chart.

        Raises
        ------
        DataError
            ``svg`` is not an ``<svg>`` element.
        """
        if not str(svg).lstrip().startswith("<svg"):
            raise DataError("chart needs an <svg> element (plantwise.report.svgchart.line_chart).")
        cap = "" if caption is None else f"<figcaption>{html.escape(str(caption))}</figcaption>"
        self._body().append(f'<figure class="chart">{svg}{cap}</figure>')

    def plant_map(
        self,
        plant: Plant,
        groups: Mapping[str, Sequence[str]] | None = None,
        separator: str | None = "_",
        unit_href: Mapping[str, str] | None = None,
    ) -> None:
        """Append the plant as an opening diagram: groups are boxes that open when clicked.

        Parameters are those of :func:`plantwise.report.plant_map.plant_map`.
        """
        self._scripted = True
        self._body().append(plant_map(plant, groups=groups, separator=separator, unit_href=unit_href))

    def figure(self, fig: Any, caption: str | None = None, alt: str | None = None) -> None:
        """Append a matplotlib figure as an embedded PNG, then close it.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            The figure (e.g. from :mod:`plantwise.report.figures`).
        caption : str, optional
            Caption under the image.
        alt : str, optional
            Alternative text; default the caption, else "Figure <n>".

        Raises
        ------
        DataError
            ``fig`` has no ``savefig``.
        """
        if not callable(getattr(fig, "savefig", None)):
            raise DataError(f"figure needs a matplotlib Figure; got {type(fig).__name__}.")
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=_DPI, facecolor="white")
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None:  # a figure made with pyplot stays in its registry until closed
            pyplot.close(fig)
        text = alt or caption or f"Figure {len(self._images) + 1}"
        self._images.append((f"{len(self._images) + 1:02d}-{_slug(text)[:60]}.png", buffer.getvalue()))
        uri = "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")
        cap = "" if caption is None else f"<figcaption>{html.escape(str(caption))}</figcaption>"
        self._body().append(f'<figure><img src="{uri}" alt="{html.escape(str(text))}">{cap}</figure>')

    def to_html(self) -> str:
        """The complete HTML5 document.

        Returns
        -------
        str
            One page with styles, images (PNG data URIs, SVG) and, for
            interactive tables and the plant map, its script inline.
        """
        toc = "\n".join(f'<li><a href="#{a}">{html.escape(t)}</a></li>' for a, t, _ in self._sections)
        sections = "\n".join(
            f'<section id="{a}">\n<h2>{html.escape(t)}</h2>\n' + "\n".join(blocks) + "\n</section>"
            for a, t, blocks in self._sections
        )
        subtitle = "" if self.subtitle is None else f'<p class="subtitle">{html.escape(self.subtitle)}</p>'
        nav = f'<nav aria-label="Contents">\n<h2>Contents</h2>\n<ol>\n{toc}\n</ol>\n</nav>' if self._sections else ""
        return (
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{html.escape(self.title)}</title>\n<style>{_CSS}{scripts.CSS if self._scripted else ''}</style>\n"
            "</head>\n<body>\n"
            f"<header>\n<h1>{html.escape(self.title)}</h1>\n{subtitle}\n</header>\n{nav}\n"
            "<main>\n" + "\n".join(self._preamble) + f"\n{sections}\n</main>\n"
            f"<footer>Written by plantwise {__version__}.</footer>\n"
            + (f"<script>{scripts.SCRIPT}</script>\n" if self._scripted else "")
            + "</body>\n</html>\n"
        )

    def write_figures(self, folder: str | os.PathLike[str]) -> list[Path]:
        """Write every figure of the page as its own PNG file (``01-<alt text>.png``, ...) into ``folder``.

        Parameters
        ----------
        folder : str or path-like
            Destination folder, created if missing; files of the same name are replaced.

        Returns
        -------
        list of Path
            The files written, in the order the figures were added.
        """
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for name, png in self._images:
            (out / name).write_bytes(png)
            paths.append(out / name)
        return paths

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the page to ``path`` atomically and return the path.

        The page goes to a temporary file in the same folder, is flushed to
        disk and then renamed over ``path`` (:func:`os.replace`), so a reader
        sees the old report or the new one, never a partial file; on any error
        the temporary file is removed and an existing report is left as it was.

        Parameters
        ----------
        path : str or path-like
            The HTML file; its folder must exist.

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        DataError
            The folder of ``path`` does not exist.
        """
        target = Path(path)
        if not target.parent.is_dir():
            raise DataError(f"cannot write {target}: the folder {target.parent} does not exist; create it first.")
        data = self.to_html().encode("utf-8")
        atomic_write(target, data)
        return target
