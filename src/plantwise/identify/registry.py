"""The registry of estimators: the one place where the workflow, the CLI and the report learn what exists.

An estimator is registered with :func:`register_estimator` next to its definition; its option
schema (the keyword-only parameters, their defaults and annotations) is read from its signature,
so the schema cannot drift from the function.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from plantwise.errors import StructureError

__all__ = ["EstimatorSpec", "OptionSpec", "ESTIMATORS", "register_estimator", "get_estimator"]

_NO_DEFAULT = inspect.Parameter.empty


@dataclass(frozen=True)
class OptionSpec:
    """One keyword-only option of an estimator: its name, default and annotation (as written).

    Attributes
    ----------
    name : str
        The keyword.
    default : object
        Its default (``inspect.Parameter.empty`` if it has none: see :attr:`required`).
    annotation : str
        The type annotation as written in the signature ("" without one).
    """

    name: str
    default: Any
    annotation: str

    @property
    def required(self) -> bool:
        """True if the option has no default."""
        return self.default is _NO_DEFAULT


@dataclass(frozen=True)
class EstimatorSpec:
    """A registered estimator.

    Attributes
    ----------
    name : str
        Registered name, e.g. ``"arx"``.
    function : callable
        ``function(data, structure, *, <options>, execution=...) -> Estimate``.
    structure : str
        What the second positional argument is, in words (e.g. ``"orders (na, nb, nk)"``).
    data_forms : tuple of str
        Accepted data forms: ``"iodata"``, ``"arrays"`` ((y, u)), ``"chunks"`` (chunk sources).
    options : mapping of str to OptionSpec
        The keyword-only options, read from the signature.
    streams : bool
        True if the method reads the data in one pass (accepts ``execution=``).
    """

    name: str
    function: Callable[..., Any]
    structure: str
    data_forms: tuple[str, ...]
    options: Mapping[str, OptionSpec] = field(default_factory=dict)
    streams: bool = False

    def __call__(self, data: Any, structure: Any, **options: Any) -> Any:
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise StructureError(
                f"{self.name} has no option(s) {unknown}; its options are {sorted(self.options)}."
            )
        return self.function(data, structure, **options)


_REGISTRY: dict[str, EstimatorSpec] = {}
ESTIMATORS: Mapping[str, EstimatorSpec] = MappingProxyType(_REGISTRY)


def _options(function: Callable[..., Any]) -> dict[str, OptionSpec]:
    params = list(inspect.signature(function).parameters.values())
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(positional) != 2:
        raise StructureError(
            f"estimator {function.__name__} must take exactly (data, structure) positionally and every "
            f"option keyword-only; its positional parameters are {[p.name for p in positional]}."
        )
    return {
        p.name: OptionSpec(p.name, p.default, str(p.annotation) if p.annotation is not _NO_DEFAULT else "")
        for p in params if p.kind is p.KEYWORD_ONLY
    }


def register_estimator(
    name: str, *, structure: str, data_forms: tuple[str, ...] = ("iodata", "arrays")
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register ``function`` under ``name`` in :data:`ESTIMATORS`.

    Parameters
    ----------
    name : str
        The name the workflow settings and the CLI use.
    structure : str
        What the second positional argument is, in words.
    data_forms : tuple of str
        Data forms the estimator accepts (see :class:`EstimatorSpec`).

    Returns
    -------
    callable
        The decorator; it returns ``function`` unchanged after registering it.

    Raises
    ------
    StructureError
        If another function is registered under ``name``, or ``function`` does not take
        exactly ``(data, structure)`` positionally.
    """

    def decorate(function: Callable[..., Any]) -> Callable[..., Any]:
        known = _REGISTRY.get(name)
        # A module imported twice (doctest collection) registers the same function again: that is no clash.
        if known is not None and (known.function.__module__, known.function.__qualname__) != (
                function.__module__, function.__qualname__):
            raise StructureError(f"an estimator named {name!r} is registered already.")
        options = _options(function)
        _REGISTRY[name] = EstimatorSpec(
            name=name, function=function, structure=structure, data_forms=tuple(data_forms),
            options=MappingProxyType(options), streams="execution" in options,
        )
        return function

    return decorate


def get_estimator(name: str) -> EstimatorSpec:
    """The registered estimator ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`ESTIMATORS`, e.g. ``"moesp"``.

    Returns
    -------
    EstimatorSpec
        Callable as ``spec(data, structure, **options)``; unknown options raise StructureError.

    Raises
    ------
    StructureError
        If no estimator has that name; the message lists the registered ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise StructureError(f"unknown estimator {name!r}; registered: {sorted(_REGISTRY)}.") from None
