"""Estimators: least squares (ARX, FIR), subspace methods (MOESP, N4SID, CVA, the robust subid), P4SID with
prior information, grey-box and cascade methods; the book's relative error (``relative_error``); dead-time
estimation (``estimate_delay``) and the feedback test run before estimation (``feedback_test``).

Every estimator is called ``estimator(data, structure, *, <options>, execution=...)``, returns an
:class:`Estimate` (or a documented subclass) made by :func:`make_estimate`, and is listed in
:data:`ESTIMATORS` (:func:`get_estimator` looks one up by name).
"""

from plantwise.identify import priors
from plantwise.identify.arx import arx, arx_regressor, fir
from plantwise.identify.closed_loop import ssarx
from plantwise.identify.delay import DelayEstimate, delay_from_impulse, delay_search, estimate_delay
from plantwise.identify.feedback import FeedbackTest, feedback_test
from plantwise.identify.comparison import ResidualAnalysis, compare, predict_k_step, relative_error, resid
from plantwise.identify.estimate import information_criteria, json_safe, make_estimate, state_space_figures
from plantwise.identify.registry import ESTIMATORS, EstimatorSpec, OptionSpec, get_estimator, register_estimator
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.identify.cascade import (
    CascadeEstimate,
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
from plantwise.identify.greybox import GreyBoxEstimate, GreyBoxModel, greyest
from plantwise.identify.pem import armax, bj, oe, pem, ssest
from plantwise.identify.p4sid import MarkovPosterior, P4sidEstimate, markov_posterior, p4sid
from plantwise.identify.subspace import (
    InputEstimate,
    SubspaceEstimate,
    cva,
    input_regression,
    moesp,
    n4sid,
    select_order,
    subid,
    subspace_id,
)

__all__ = [
    "CascadeModel", "CascadeEstimate", "cascade_realization", "cascade_form_residual", "is_cascade_form",
    "cascade_method1", "cascade_method2", "cascade_two_step", "cascade_simo", "cascade_hinf", "cascade_criterion",
    "refine_cascade",
    "ESTIMATORS", "get_estimator", "register_estimator", "EstimatorSpec", "OptionSpec",
    "Estimate", "ParameterCovariance", "NoiseDescription", "make_estimate", "information_criteria", "json_safe",
    "state_space_figures",
    "arx", "fir", "arx_regressor",
    "p4sid", "markov_posterior", "P4sidEstimate", "MarkovPosterior", "priors",
    "subspace_id", "moesp", "n4sid", "cva", "subid", "select_order", "SubspaceEstimate", "input_regression",
    "InputEstimate",
    "greyest", "GreyBoxModel", "GreyBoxEstimate",
    "oe", "armax", "bj", "pem", "ssest",
    "relative_error", "resid", "ResidualAnalysis", "compare", "predict_k_step", "ssarx",
    "estimate_delay", "delay_search", "delay_from_impulse", "DelayEstimate", "feedback_test", "FeedbackTest",
]
