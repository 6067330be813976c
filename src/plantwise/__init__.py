"""plantwise: identification and model management of large interconnected plants.

Layers (imports point downward only): ``workflows`` > ``identify`` >
``models``/``data`` > ``validation``/``errors``. See DESIGN.md.
"""

from plantwise import errors
from plantwise.data import IOData
from plantwise.models import ARMAX, ARX, FIR, OE, PolynomialModel, StateSpace

__version__ = "0.1.0"

__all__ = ["errors", "IOData", "StateSpace", "PolynomialModel", "ARX", "FIR", "OE", "ARMAX", "__version__"]
