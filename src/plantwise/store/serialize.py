"""Model documents: the JSON-safe dictionaries a model store keeps, and back.

A *document* is the dictionary a model's own ``to_dict()`` returns. This module
names the kind of a document and turns documents into models again, so the
store needs no knowledge of the model classes. Documents are written as JSON
text: Python's :mod:`json` writes the shortest ``repr`` of a float, which reads
back to the same IEEE double, so models round-trip bit for bit. No pickle.

Non-finite floats in a document (e.g. the ``NaN`` of a provenance figure that was
not computed) are written as the ``NaN``/``Infinity`` tokens Python's json reads
back; strict JSON parsers in other languages may reject them.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from typing import Any

from plantwise.errors import PlantwiseError, StoreError
from plantwise.models import ARMAX, ARX, FIR, OE, PolynomialModel, StateSpace

__all__ = ["document_kind", "to_document", "from_document", "dumps", "loads"]


def _load_statespace(doc: Mapping[str, Any]) -> StateSpace:
    return StateSpace.from_dict(doc)


def _load_polynomial(doc: Mapping[str, Any]) -> PolynomialModel:
    return PolynomialModel.from_dict(dict(doc))


def _plant_class() -> type | None:
    """The Plant class, or None while :mod:`plantwise.plant` is not installed."""
    try:
        # Imported on use: plant and store are one layer and must not import each other at load time.
        from plantwise.plant import Plant
    except ModuleNotFoundError as exc:
        if exc.name != "plantwise.plant":
            raise
        return None
    return Plant


def _load_plant(doc: Mapping[str, Any]) -> Any:
    plant = _plant_class()
    if plant is None:
        raise StoreError("this document describes a plant, but plantwise.plant is not available.")
    return plant.from_dict(doc)


_LOADERS: dict[str, Callable[[Mapping[str, Any]], Any]] = {
    "statespace": _load_statespace,
    **{cls.structure: _load_polynomial for cls in (ARX, FIR, OE, ARMAX, PolynomialModel)},
    "plant": _load_plant,
}


def document_kind(doc: Any) -> str:
    """Return the kind of a model document: ``"statespace"``, a polynomial structure or ``"plant"``.

    Polynomial structures are ``"arx"``, ``"fir"``, ``"oe"``, ``"armax"`` and
    ``"polynomial"`` (the general model).

    Parameters
    ----------
    doc : object
        A model document, the ``to_dict()`` of a StateSpace, polynomial model or
        Plant (anything else raises).

    Returns
    -------
    str
        The kind, as kept in the store's ``kind`` column.

    Raises
    ------
    StoreError
        ``doc`` is not a mapping of a known kind.

    Notes
    -----
    The store is the model management of the seed (Background; Sec. 1,
    subtask T3.1.1, self-maintaining models).

    Examples
    --------
    >>> from plantwise.models import ARX, StateSpace
    >>> document_kind(ARX(a=[1, -0.5], b=[[1.0]]).to_dict())
    'arx'
    >>> document_kind(StateSpace([[0.5]], [[1.0]], [[1.0]]).to_dict())
    'statespace'
    """
    if isinstance(doc, Mapping):
        if doc.get("kind") == "StateSpace":
            kind = "statespace"
        elif "structure" in doc:
            kind = doc["structure"]
        else:
            kind = doc.get("kind")
        if kind in _LOADERS:
            return kind
    raise StoreError(
        "not a plantwise model document: expected the to_dict() of a StateSpace, "
        f"a polynomial model ({', '.join(k for k in _LOADERS if k not in ('statespace', 'plant'))}) "
        "or a Plant."
    )


def to_document(obj: Any) -> dict[str, Any]:
    """Return the JSON-safe document of a StateSpace, polynomial model or Plant.

    Parameters
    ----------
    obj : StateSpace, PolynomialModel or Plant
        The model; ARX, FIR, OE and ARMAX are polynomial models.

    Returns
    -------
    dict
        ``obj.to_dict()``: parameters (with covariance and provenance for an
        estimated model) as plain Python values.

    Raises
    ------
    StoreError
        ``obj`` is of another type.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.1 (model management). No pickle: documents are
    JSON, and floats round-trip bit for bit.

    Examples
    --------
    >>> from plantwise.models import FIR
    >>> to_document(FIR(b=[[1.0, 0.5]]))["structure"]
    'fir'
    """
    if isinstance(obj, (StateSpace, PolynomialModel)):
        return obj.to_dict()
    plant = _plant_class()
    if plant is not None and isinstance(obj, plant):
        return obj.to_dict()
    raise StoreError(
        f"cannot store a {type(obj).__name__}; the store keeps StateSpace, "
        "PolynomialModel (ARX, FIR, OE, ARMAX) and Plant objects."
    )


def from_document(doc: Mapping[str, Any]) -> Any:
    """Rebuild the model a document describes (inverse of :func:`to_document`).

    Parameters
    ----------
    doc : mapping
        A model document, e.g. parsed from a file :meth:`ModelStore.export` wrote.

    Returns
    -------
    StateSpace, PolynomialModel or Plant
        The model, equal to the one the document was made from.

    Raises
    ------
    StoreError
        The document is of an unknown kind or does not load; the message
        carries the model class's own explanation.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.1 (model management).

    Examples
    --------
    >>> import json
    >>> from plantwise.models import StateSpace
    >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]], name="g")
    >>> from_document(json.loads(json.dumps(to_document(g)))).name
    'g'
    """
    kind = document_kind(doc)
    try:
        return _LOADERS[kind](doc)
    except StoreError:
        raise
    except (PlantwiseError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise StoreError(f"the {kind} document does not load: {exc}") from exc


def dumps(doc: Mapping[str, Any]) -> str:
    """Return ``doc`` as compact JSON text.

    Parameters
    ----------
    doc : mapping
        A model document.

    Returns
    -------
    str
        JSON without spaces; floats as their shortest ``repr``.

    Raises
    ------
    StoreError
        The document holds a value JSON cannot represent (e.g. a NumPy integer
        in provenance options).

    Examples
    --------
    >>> dumps({"a": [0.1, 1e-300]})
    '{"a":[0.1,1e-300]}'
    """
    try:
        return json.dumps(doc, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise StoreError(
            f"the model document is not JSON-safe: {exc}; convert such values to plain Python types."
        ) from exc


def loads(text: str) -> dict[str, Any]:
    """Parse JSON text written by :func:`dumps`.

    Parameters
    ----------
    text : str
        JSON text of one object.

    Returns
    -------
    dict
        The document.

    Raises
    ------
    StoreError
        The text is not JSON or not a JSON object.

    Examples
    --------
    >>> loads('{"Ts": 0.1}')
    {'Ts': 0.1}
    """
    try:
        doc = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"the stored document is not valid JSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise StoreError(f"the stored document is a JSON {type(doc).__name__}, not an object.")
    return doc
