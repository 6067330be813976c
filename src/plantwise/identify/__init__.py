"""Estimators: least squares (ARX, FIR), subspace methods (MOESP, N4SID, CVA) and P4SID with prior information."""

from plantwise.identify import priors
from plantwise.identify.arx import arx, arx_regressor, fir, information_criteria
from plantwise.identify.cascade import (
    CascadeModel,
    cascade_criterion,
    cascade_form_residual,
    cascade_hinf,
    cascade_method1,
    cascade_method2,
    cascade_realization,
    cascade_simo,
    cascade_two_step,
    is_cascade_form,
    refine_cascade,
)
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
    "CascadeModel", "cascade_realization", "cascade_form_residual", "is_cascade_form", "cascade_method1",
    "cascade_method2", "cascade_two_step", "cascade_simo", "cascade_hinf", "cascade_criterion", "refine_cascade",
    "arx", "fir", "arx_regressor", "information_criteria",
    "p4sid", "markov_posterior", "P4sidResult", "MarkovPosterior", "priors",
    "subspace_id", "moesp", "n4sid", "cva", "select_order", "SubspaceResult", "input_regression", "InputEstimate",
    "greyest", "GreyBoxModel", "GreyBoxResult",
]
