"""Estimators: least squares (ARX, FIR), subspace methods (MOESP, N4SID, CVA) and P4SID with prior information."""

from plantwise.identify import priors
from plantwise.identify.arx import arx, arx_regressor, fir, information_criteria
from plantwise.identify.greybox import GreyBoxModel, GreyBoxResult, greyest
from plantwise.identify.p4sid import MarkovPosterior, P4sidResult, markov_posterior, p4sid
from plantwise.identify.subspace import (
    InputEstimate,
    SubspaceResult,
    cva,
    input_regression,
    moesp,
    n4sid,
    select_order,
    subspace_id,
)

__all__ = [
    "arx", "fir", "arx_regressor", "information_criteria",
    "p4sid", "markov_posterior", "P4sidResult", "MarkovPosterior", "priors",
    "subspace_id", "moesp", "n4sid", "cva", "select_order", "SubspaceResult", "input_regression", "InputEstimate",
    "greyest", "GreyBoxModel", "GreyBoxResult",
]
