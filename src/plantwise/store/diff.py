"""Structured differences between two model documents.

One recursive walk over the JSON documents serves every kind: mappings are
compared key by key, lists index by index, scalars by value (``NaN`` equals
``NaN``). Two kinds of node get a more readable view on the way down:

- a StateSpace document: matrices are compared entry by entry (``A[0,1]``),
  dense or sparse alike, and a change of size is one change of ``A.shape``;
- a polynomial model document: parameters are compared by
  :attr:`~plantwise.models.PolynomialModel.parameter_names`
  (``parameters."b[FF]1"``), so a change of orders reads as parameters added
  or removed, not as shifted list positions.

A plant document needs nothing of its own: its submodels and connections are
mappings by name, so the walk reports ``submodels.boiler3`` added,
``submodels.boiler2.active`` switched or ``connections."header.inflow"."boiler1.steam"``
changed, and descends into each submodel's StateSpace document.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from plantwise.models import PolynomialModel, StateSpace

__all__ = ["Change", "ModelDiff", "diff_documents", "format_path"]

Key = str | int | tuple[int, int]
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_MATRICES = ("A", "B", "C", "D")
_POLYNOMIALS = ("a", "b", "c", "d", "f")


def format_path(keys: Sequence[Key]) -> str:
    """Return a readable path: ``.name`` for keys, ``[i]`` for list items, ``[i,j]`` for matrix entries.

    Keys that are not identifiers are quoted.

    Parameters
    ----------
    keys : sequence of str, int or (int, int)
        Path from the document root (:attr:`Change.keys`).

    Returns
    -------
    str
        The path as text.

    Examples
    --------
    >>> format_path(["connections", "header.inflow", "boiler1.steam"])
    'connections."header.inflow"."boiler1.steam"'
    >>> format_path(["submodels", "boiler2", "model", "A", (0, 1)])
    'submodels.boiler2.model.A[0,1]'
    """
    parts: list[str] = []
    for key in keys:
        if isinstance(key, tuple):
            parts.append(f"[{','.join(str(i) for i in key)}]")
        elif isinstance(key, int):
            parts.append(f"[{key}]")
        else:
            text = key if _IDENTIFIER.match(key) else '"' + key.replace("\\", "\\\\").replace('"', '\\"') + '"'
            parts.append(f".{text}" if parts else text)
    return "".join(parts)


@dataclass(frozen=True)
class Change:
    """One difference between two documents.

    Attributes
    ----------
    keys : tuple
        Path from the document root: mapping keys (str), list positions (int)
        and matrix entries ((row, column)).
    kind : {"added", "removed", "changed"}
        What happened at the path.
    old, new : object
        The JSON values before and after (None where the value is absent).
    """

    keys: tuple[Key, ...]
    kind: Literal["added", "removed", "changed"]
    old: Any = None
    new: Any = None

    @property
    def path(self) -> str:
        """The readable path, see :func:`format_path`."""
        return format_path(self.keys)

    def __str__(self) -> str:
        if self.kind == "added":
            return f"+ {self.path}: {_short(self.new)}"
        if self.kind == "removed":
            return f"- {self.path}: {_short(self.old)}"
        return f"~ {self.path}: {_short(self.old)} -> {_short(self.new)}"


@dataclass(frozen=True)
class ModelDiff:
    """The changes from one model document to another, in document order.

    Iterating gives the :class:`Change` objects; ``str()`` lists them one per
    line (``+`` added, ``-`` removed, ``~`` changed) under a title line.

    Attributes
    ----------
    changes : tuple of Change
        The differences, in the order the documents are walked.
    old_label, new_label : str
        Names of the two sides in ``str()``, e.g. ``"boiler1 v1"``.
    paths : tuple of str
        The readable path of every change.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.1 (model management: what changed between two
    versions of a model). Made by :func:`diff_documents` and
    :meth:`ModelStore.diff`; ``bool()`` is False when nothing differs.

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> v1 = ARX(a=[1, -0.5], b=[[1.0]]).to_dict()
    >>> v2 = ARX(a=[1, -0.6], b=[[1.0]]).to_dict()
    >>> diff = diff_documents(v1, v2)
    >>> len(diff), diff.paths
    (1, ('parameters.a1',))
    >>> bool(diff_documents(v1, v1))
    False
    """

    changes: tuple[Change, ...]
    old_label: str = "old"
    new_label: str = "new"

    def __iter__(self) -> Iterator[Change]:
        return iter(self.changes)

    def __len__(self) -> int:
        return len(self.changes)

    def __bool__(self) -> bool:
        return bool(self.changes)

    @property
    def paths(self) -> tuple[str, ...]:
        """The readable path of every change."""
        return tuple(c.path for c in self.changes)

    def __str__(self) -> str:
        title = f"{self.old_label} -> {self.new_label}: "
        if not self.changes:
            return title + "no differences"
        count = f"{len(self.changes)} change" + ("s" if len(self.changes) > 1 else "")
        return "\n".join([title + count, *(str(c) for c in self.changes)])


def diff_documents(
    old: Mapping[str, Any], new: Mapping[str, Any], old_label: str = "old", new_label: str = "new"
) -> ModelDiff:
    """Compare two model documents (``to_dict()`` output) and return their differences.

    Parameters
    ----------
    old, new : mapping
        Model documents of any kind; StateSpace and polynomial documents are
        compared by matrix entries and named parameters, also when nested in a
        plant document.
    old_label, new_label : str
        Names for the two sides in ``str()`` of the result, e.g. ``"boiler v1"``.

    Returns
    -------
    ModelDiff
        Every added, removed and changed value, in document order.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.1 (model management). ``NaN`` equals ``NaN``;
    a change of matrix size is one change of ``shape``.

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> v1 = ARX(a=[1, -0.5], b=[[1.0]], input_names=["FF"]).to_dict()
    >>> v2 = ARX(a=[1, -0.6], b=[[1.0, 0.2]], input_names=["FF"]).to_dict()
    >>> print(diff_documents(v1, v2, "v1", "v2"))
    v1 -> v2: 2 changes
    ~ parameters.a1: -0.5 -> -0.6
    + parameters."b[FF]2": 0.2
    """
    changes: list[Change] = []
    _walk((), old, new, changes)
    return ModelDiff(tuple(changes), old_label, new_label)


def _walk(keys: tuple[Key, ...], old: Any, new: Any, out: list[Change]) -> None:
    if _is_statespace(old) and _is_statespace(new):
        _diff_statespace(keys, old, new, out)
    elif _is_polynomial(old) and _is_polynomial(new):
        _diff_polynomial(keys, old, new, out)
    elif isinstance(old, Mapping) and isinstance(new, Mapping):
        _diff_mapping(keys, old, new, out)
    elif isinstance(old, list) and isinstance(new, list):
        for i, (a, b) in enumerate(zip(old, new)):
            _walk((*keys, i), a, b, out)
        out += [Change((*keys, i), "removed", old=a) for i, a in enumerate(old[len(new):], len(new))]
        out += [Change((*keys, i), "added", new=b) for i, b in enumerate(new[len(old):], len(old))]
    elif not _same(old, new):
        out.append(Change(keys, "changed", old, new))


def _diff_mapping(keys: tuple[Key, ...], old: Mapping[str, Any], new: Mapping[str, Any], out: list[Change]) -> None:
    for key, value in old.items():
        if key in new:
            _walk((*keys, key), value, new[key], out)
        else:
            out.append(Change((*keys, key), "removed", old=value))
    out += [Change((*keys, key), "added", new=value) for key, value in new.items() if key not in old]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b or (math.isnan(a) and math.isnan(b))
    return type(a) is type(b) and a == b


def _same_json(a: Any, b: Any) -> bool:
    found: list[Change] = []
    _walk((), a, b, found)
    return not found


def _is_statespace(doc: Any) -> bool:
    return isinstance(doc, Mapping) and doc.get("kind") == "StateSpace"


def _is_polynomial(doc: Any) -> bool:
    return isinstance(doc, Mapping) and "structure" in doc and "b" in doc


def _without(doc: Mapping[str, Any], fields: Sequence[str]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k not in fields}


def _diff_statespace(keys: tuple[Key, ...], old: Mapping[str, Any], new: Mapping[str, Any], out: list[Change]) -> None:
    a, b = StateSpace.from_dict(old), StateSpace.from_dict(new)
    for name in _MATRICES:
        _diff_matrix((*keys, name), getattr(a, name), getattr(b, name), out)
        if old[name].get("format") != new[name].get("format"):
            out.append(Change((*keys, name, "format"), "changed", old[name].get("format"), new[name].get("format")))
    _diff_mapping(keys, _without(old, _MATRICES), _without(new, _MATRICES), out)


def _diff_matrix(keys: tuple[Key, ...], old: Any, new: Any, out: list[Change]) -> None:
    """Entry changes of two matrices of one shape, or one change of their shape."""
    if old.shape != new.shape:
        out.append(Change((*keys, "shape"), "changed", list(old.shape), list(new.shape)))
        return
    if sp.issparse(old) or sp.issparse(new):
        old, new = sp.csr_array(old), sp.csr_array(new)
        rows, cols = (old != new).nonzero()
        before = np.asarray(old[rows, cols]).ravel()
        after = np.asarray(new[rows, cols]).ravel()
    else:
        rows, cols = np.nonzero(old != new)
        before, after = old[rows, cols], new[rows, cols]
    out += [
        Change((*keys, (int(i), int(j))), "changed", float(x), float(y))
        for i, j, x, y in zip(rows, cols, before, after)
    ]


def _diff_polynomial(keys: tuple[Key, ...], old: Mapping[str, Any], new: Mapping[str, Any], out: list[Change]) -> None:
    a, b = PolynomialModel.from_dict(dict(old)), PolynomialModel.from_dict(dict(new))
    _diff_mapping((*keys, "parameters"), _named_parameters(a), _named_parameters(b), out)
    if a.has_covariance and b.has_covariance and a.parameter_names == b.parameter_names:
        _diff_matrix((*keys, "covariance"), a.normalized_covariance, b.normalized_covariance, out)
    elif not _same_json(old["covariance"], new["covariance"]):
        # Without a common parameter list, entries at one position mean different things.
        out.append(Change((*keys, "covariance"), "changed", old["covariance"], new["covariance"]))
    fields = (*_POLYNOMIALS, "covariance")
    _diff_mapping(keys, _without(old, fields), _without(new, fields), out)


def _named_parameters(model: PolynomialModel) -> dict[str, float]:
    return dict(zip(model.parameter_names, model.parameters.tolist()))


def _short(value: Any, limit: int = 6) -> str:
    """One-line rendering: scalars in full, documents and long lists abbreviated."""
    if _is_statespace(value):
        shape = value["B"]["shape"], value["C"]["shape"]
        return f"<StateSpace {shape[0][0]} states, {shape[0][1]} inputs, {shape[1][0]} outputs>"
    if _is_polynomial(value):
        return f"<{value['structure']} model, inputs {value.get('input_names')}>"
    if isinstance(value, Mapping):
        if len(value) <= limit and all(not isinstance(v, (Mapping, list)) for v in value.values()):
            return "{" + ", ".join(f"{k!r}: {v!r}" for k, v in value.items()) + "}"
        return f"{{... {len(value)} keys}}"
    if isinstance(value, list):
        if len(value) <= limit and all(not isinstance(v, (Mapping, list)) for v in value):
            return repr(value)
        return f"[... {len(value)} items]"
    return repr(value)
