"""Connection expressions: which signals, with which gains, feed a target signal.

A connection defines a target (a submodel input or an external output) as a
weighted sum of sources (external inputs and submodel outputs), written as

    "boiler1.steam_flow"
    "sum(boiler*.steam_flow) - demand"
    "0.5*pump1.flow + 0.5 * pump2.flow"

or as a mapping ``{"boiler*.steam_flow": 1.0, "demand": -1.0}``. A source with
the glob characters ``* ? [`` is a pattern over signal names; ``sum(pattern)``
is the same pattern written for readers. Patterns are resolved when the plant
is assembled, so a unit added later joins the sums it matches.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Iterable, Mapping, Sequence, Set as AbstractSet
from dataclasses import dataclass
from typing import Any

from plantwise.errors import StructureError

__all__ = ["Term", "parse_terms", "format_terms", "is_pattern", "resolve"]

_TOKEN = re.compile(
    r"(?P<gain>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*\*"
    r"|(?P<sum>sum\s*\()"
    r"|(?P<name>[A-Za-z_*?\[][\w.*?\[\]!]*)"
    r"|(?P<op>[-+()])"
)


@dataclass(frozen=True)
class Term:
    """One source of a connection: ``gain * source``; ``source`` may be a glob pattern.

    Parameters
    ----------
    source : str
        An external input (``"demand"``), a submodel output (``"boiler1.SF"``),
        or a glob pattern over such names (``"boiler*.SF"``).
    gain : float
        Weight of the source in the sum, an entry of the interconnection
        matrix L (seed Sec. 2.1).

    Attributes
    ----------
    is_pattern : bool
        Whether ``source`` is a glob pattern (resolved when the plant is assembled).

    Examples
    --------
    >>> Term("boiler*.SF").is_pattern
    True
    >>> format_terms([Term("boiler*.SF"), Term("demand", -1.0)])
    'sum(boiler*.SF) - demand'
    """

    source: str
    gain: float = 1.0

    @property
    def is_pattern(self) -> bool:
        """Whether ``source`` holds a glob character (``* ? [``)."""
        return is_pattern(self.source)


def is_pattern(name: str) -> bool:
    """Whether a source name is a glob pattern."""
    return any(ch in name for ch in "*?[")


def _tokens(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    text = text.strip()
    while pos < len(text):
        if text[pos].isspace():
            pos += 1
            continue
        match = _TOKEN.match(text, pos)
        if match is None or match.end() == pos:
            raise StructureError(
                f"cannot read the connection {text!r} at {text[pos:]!r}; write sums of "
                "[gain *] signal terms, e.g. 'sum(boiler*.steam_flow) - demand'."
            )
        kind = match.lastgroup
        out.append((kind, match.group(kind)))
        pos = match.end()
    return out


def _parse_expression(text: str) -> tuple[Term, ...]:
    tokens = _tokens(text)
    terms: list[Term] = []
    i, sign = 0, 1.0
    expect_term = True
    while i < len(tokens):
        kind, value = tokens[i]
        if expect_term and kind == "op" and value in "+-":
            sign *= -1.0 if value == "-" else 1.0
            i += 1
            continue
        if not expect_term:
            if kind == "op" and value in "+-":
                sign = -1.0 if value == "-" else 1.0
                expect_term = True
                i += 1
                continue
            raise StructureError(f"in the connection {text!r}: expected + or - before {value!r}.")
        gain = 1.0
        if kind == "gain":
            gain = float(value)
            i += 1
            if i >= len(tokens):
                raise StructureError(f"in the connection {text!r}: a signal must follow {value}*.")
            kind, value = tokens[i]
        if kind == "sum":
            if i + 2 >= len(tokens) or tokens[i + 1][0] != "name" or tokens[i + 2] != ("op", ")"):
                raise StructureError(f"in the connection {text!r}: write sum(pattern), e.g. sum(boiler*.steam_flow).")
            terms.append(Term(tokens[i + 1][1], sign * gain))
            i += 3
        elif kind == "name":
            terms.append(Term(value, sign * gain))
            i += 1
        else:
            raise StructureError(f"in the connection {text!r}: expected a signal name, got {value!r}.")
        sign, expect_term = 1.0, False
    if expect_term:
        raise StructureError(f"the connection {text!r} ends without a signal.")
    return tuple(terms)


def parse_terms(expression: str | Mapping[str, float] | Iterable[Term]) -> tuple[Term, ...]:
    """Read a connection given as text, a mapping ``{source: gain}`` or Terms.

    Parameters
    ----------
    expression : str, mapping of str to float, or iterable of Term
        Text such as ``"sum(boiler*.SF) - demand"`` or ``"0.5*pump1.flow +
        0.5*pump2.flow"`` (gains are unsigned numbers before ``*``, signs come
        from ``+``/``-``), a mapping ``{source: gain}``, or Terms.

    Returns
    -------
    tuple of Term
        The terms in the order written; names are not checked against a plant
        here (:meth:`Plant.connect` does that).

    Raises
    ------
    StructureError
        The text cannot be parsed, a gain is not a finite number, the
        connection is empty, or a source appears twice.

    Notes
    -----
    Each term is an entry of the interconnection matrix L of seed Sec. 2.1,
    ``[z; u] = L [w; y]``, written by signal names instead of indices.

    Examples
    --------
    >>> parse_terms("sum(boiler*.steam_flow) - 2*demand")
    (Term(source='boiler*.steam_flow', gain=1.0), Term(source='demand', gain=-2.0))
    >>> parse_terms({"header.p": 100.0})
    (Term(source='header.p', gain=100.0),)
    """
    if isinstance(expression, str):
        terms = _parse_expression(expression)
    elif isinstance(expression, Mapping):
        terms = tuple(Term(str(k), _gain(v, k)) for k, v in expression.items())
    else:
        terms = tuple(expression)
        if not all(isinstance(t, Term) for t in terms):
            raise StructureError("a connection must be a string, a mapping {source: gain} or Terms.")
    if not terms:
        raise StructureError("a connection needs at least one source.")
    sources = [t.source for t in terms]
    dup = sorted({s for s in sources if sources.count(s) > 1})
    if dup:
        raise StructureError(f"the sources {dup} appear twice in one connection; combine their gains.")
    return terms


def _gain(value: Any, source: str) -> float:
    try:
        gain = float(value)
    except (TypeError, ValueError):
        raise StructureError(f"the gain of {source!r} must be a number; got {value!r}.") from None
    if gain != gain or gain in (float("inf"), float("-inf")):
        raise StructureError(f"the gain of {source!r} must be finite; got {value!r}.")
    return gain


def format_terms(terms: Iterable[Term]) -> str:
    """Write terms back as a connection expression.

    Parameters
    ----------
    terms : iterable of Term
        The terms of one connection.

    Returns
    -------
    str
        Text that :func:`parse_terms` reads back as the same terms for names
        without spaces or operators; patterns are written as ``sum(pattern)``
        and unit gains are left out.

    Notes
    -----
    Seed Sec. 2.1: a row of the interconnection matrix L, written by names.

    Examples
    --------
    >>> format_terms(parse_terms({"boiler*.SF": 1.0, "demand": -1.0, "header.p": 0.5}))
    'sum(boiler*.SF) - demand + 0.5*header.p'
    """
    parts = []
    for t in terms:
        name = f"sum({t.source})" if t.is_pattern else t.source
        mag = abs(t.gain)
        gain = str(int(mag)) if mag.is_integer() and mag < 1e15 else repr(mag)
        body = name if mag == 1.0 else f"{gain}*{name}"
        parts.append(("- " if t.gain < 0 else "+ ") + body)
    text = " ".join(parts)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def resolve(
    terms: Iterable[Term],
    sources: Sequence[str],
    known: AbstractSet[str] | None = None,
    cache: dict[str, list[str]] | None = None,
) -> dict[str, float]:
    """Map terms onto concrete source names; patterns expand, gains of repeats add up.

    ``known`` (the set of ``sources``) and ``cache`` (pattern -> matches) let a
    caller resolving many connections against the same sources avoid rescans.
    """
    known = set(sources) if known is None else known
    out: dict[str, float] = {}
    for term in terms:
        if term.is_pattern:
            if cache is None or term.source not in cache:
                matches = fnmatch.filter(sources, term.source)
                if cache is not None:
                    cache[term.source] = matches
            else:
                matches = cache[term.source]
        else:
            matches = [term.source] if term.source in known else []
        for name in matches:
            out[name] = out.get(name, 0.0) + term.gain
    return out
