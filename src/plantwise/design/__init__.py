"""Experiment design: LQID, identification inputs from a relaxed LQ controller (seed Sec. 2.8)."""

from plantwise.design.lq import RelaxedLQ, RelaxedLQConstraint, is_stabilizable
from plantwise.design.lqid import (
    OBJECTIVES,
    LQIDResult,
    arx_state_space,
    arx_steady_state,
    discrimination_objective,
    information_objective,
    lqid_input,
    model_pair,
    output_prediction,
    regressor_prediction,
    simulate_lqid,
)
from plantwise.design.qcqp import EllipsoidMaximum, maximize_norm_on_ellipsoid, maximize_quadratic_on_ellipsoid
from plantwise.design.recursive import PredictionMonitor, RecursiveARX, arx_regressor_from_state

__all__ = [
    "RelaxedLQ", "RelaxedLQConstraint", "is_stabilizable",
    "EllipsoidMaximum", "maximize_quadratic_on_ellipsoid", "maximize_norm_on_ellipsoid",
    "RecursiveARX", "PredictionMonitor", "arx_regressor_from_state",
    "arx_state_space", "arx_steady_state", "output_prediction", "regressor_prediction", "model_pair",
    "discrimination_objective", "information_objective", "lqid_input", "LQIDResult", "simulate_lqid",
    "OBJECTIVES",
]
