"""Models: state-space, polynomial (ARX/FIR/...) and uncertain transfer-function models with named signals.

Every model offers the one interface :class:`LTIModel` (frequency, step and impulse
responses as :class:`FrequencyResponse` / :class:`TimeResponse`, DC gain, poles, names,
conversion to python-control and SciPy).
"""

from plantwise.models.lti import FrequencyResponse, LTIModel, TimeResponse
from plantwise.models.polynomial import ARMAX, ARX, FIR, OE, PolynomialModel, nrmse_fit
from plantwise.models.provenance import Provenance
from plantwise.models.statespace import StateSpace, feedback, parallel, series
from plantwise.models.uncertain import UncertainTransferFunction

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
    "UncertainTransferFunction",
    "LTIModel",
    "FrequencyResponse",
    "TimeResponse",
    "Provenance",
    "nrmse_fit",
]
