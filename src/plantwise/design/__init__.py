"""Experiment design on the models of :mod:`plantwise.models`: LQID, identification inputs from a
relaxed LQ controller (seed Sec. 2.8), and least-costly application-oriented input spectra by
semidefinite programming (seed Secs. 2.10, 2.11).

ARX, FIR, OE and state-space models go in (the information of their estimates, the relaxed LQ
controller of their realization, the MPC built on them) and models come out (the recursive
estimate, the model pair of LQID)."""

from plantwise.design.information import (
    InformationModel,
    arx_information,
    cascade_fir_information,
    fir_information,
    oe_information,
    state_space_information,
)
from plantwise.design.input_design import InputDesign, design_input, scenario_count
from plantwise.design.lq import RelaxedLQ, RelaxedLQConstraint, is_stabilizable
from plantwise.design.lqid import (
    OBJECTIVES,
    LQIDResult,
    arx_steady_state,
    discrimination_objective,
    information_objective,
    lqid_input,
    model_pair,
    output_prediction,
    regressor_prediction,
    simulate_lqid,
)
from plantwise.design.mpc import MPC, application_cost, application_hessian, closed_loop, draw_scenarios
from plantwise.design.qcqp import EllipsoidMaximum, maximize_norm_on_ellipsoid, maximize_quadratic_on_ellipsoid
from plantwise.design.recursive import PredictionMonitor, RecursiveARX
from plantwise.design.spectrum import POSITIVITY, FIRSpectrum, Spectrum, WhiteSpectrum, sample_autocovariance

__all__ = [
    "RelaxedLQ", "RelaxedLQConstraint", "is_stabilizable",
    "EllipsoidMaximum", "maximize_quadratic_on_ellipsoid", "maximize_norm_on_ellipsoid",
    "RecursiveARX", "PredictionMonitor",
    "arx_steady_state", "output_prediction", "regressor_prediction", "model_pair",
    "discrimination_objective", "information_objective", "lqid_input", "LQIDResult", "simulate_lqid",
    "OBJECTIVES",
    "WhiteSpectrum", "FIRSpectrum", "Spectrum", "POSITIVITY", "sample_autocovariance",
    "InformationModel", "fir_information", "arx_information", "oe_information", "state_space_information",
    "cascade_fir_information", "design_input", "InputDesign", "scenario_count",
    "MPC", "closed_loop", "application_cost", "application_hessian", "draw_scenarios",
]
