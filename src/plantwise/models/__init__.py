"""Models: state-space and polynomial (ARX/FIR/...) models with named signals."""

from plantwise.models.polynomial import ARMAX, ARX, FIR, OE, FrequencyResponse, PolynomialModel, nrmse_fit
from plantwise.models.provenance import Provenance
from plantwise.models.statespace import StateSpace, feedback, parallel, series

__all__ = [
    "StateSpace",
    "series",
    "parallel",
    "feedback",
    "PolynomialModel",
    "ARX",
    "FIR",
    "OE",
    "ARMAX",
    "FrequencyResponse",
    "Provenance",
    "nrmse_fit",
]
