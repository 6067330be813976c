"""Lazy imports of optional dependencies, with the install command in the error."""

from __future__ import annotations

import importlib
from types import ModuleType

from plantwise.errors import MissingDependencyError

__all__ = ["import_optional"]


def import_optional(module: str, extra: str) -> ModuleType:
    """Import ``module`` or raise MissingDependencyError naming ``pip install plantwise[extra]``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependencyError(
            f"{module} is needed for this feature; install it with `pip install 'plantwise[{extra}]'`."
        ) from None
