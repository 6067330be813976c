"""Every exported name documents itself numpy-style (issue 19, item 8)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import plantwise

_PACKAGES = sorted(
    name for _, name, is_pkg in pkgutil.iter_modules(plantwise.__path__, "plantwise.") if is_pkg
)


def _exported() -> list[tuple[str, object]]:
    seen: dict[int, tuple[str, object]] = {}
    for package in _PACKAGES:
        module = importlib.import_module(package)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                seen.setdefault(id(obj), (f"{package}.{name}", obj))
    return sorted(seen.values(), key=lambda item: item[0])


def _missing_sections(obj: object) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    if inspect.isclass(obj):
        return [] if ("Parameters\n---" in doc or "Attributes\n---" in doc) else ["Parameters or Attributes"]
    missing = []
    params = [p for p in inspect.signature(obj).parameters.values() if p.name not in ("self", "cls")]
    if params and "Parameters\n---" not in doc:
        missing.append("Parameters")
    if "Returns\n---" not in doc and "Yields\n---" not in doc:
        missing.append("Returns")
    return missing


@pytest.mark.parametrize(("name", "obj"), _exported(), ids=[n for n, _ in _exported()])
def test_exported_name_has_numpy_docstring(name: str, obj: object) -> None:
    missing = _missing_sections(obj)
    assert not missing, f"{name}: docstring lacks numpy-style {', '.join(missing)} section(s)"
