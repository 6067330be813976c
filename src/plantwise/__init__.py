"""plantwise: identification and model management of large interconnected plants.

Layers (imports point downward only): ``workflows`` > ``identify`` >
``models``/``data`` > ``validation``/``errors``. See DESIGN.md.
"""

from __future__ import annotations

import importlib

from plantwise import errors

__version__ = "0.1.0"

# The data and model classes load on first use, so that ``import plantwise.scripting`` does not load
# NumPy: the example scripts set the BLAS thread count before NumPy reads it.
_LAZY = {"IOData": "plantwise.data", "StateSpace": "plantwise.models", "PolynomialModel": "plantwise.models",
         "ARX": "plantwise.models", "FIR": "plantwise.models", "OE": "plantwise.models", "ARMAX": "plantwise.models"}


def __getattr__(name: str) -> object:
    if name not in _LAZY:
        raise AttributeError(f"module 'plantwise' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


__all__ = ["errors", "IOData", "StateSpace", "PolynomialModel", "ARX", "FIR", "OE", "ARMAX", "__version__"]
