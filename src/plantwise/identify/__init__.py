"""Estimators: least squares (ARX, FIR); subspace, P4SID and grey-box methods follow."""

from plantwise.identify.arx import arx, arx_regressor, fir, information_criteria

__all__ = ["arx", "fir", "arx_regressor", "information_criteria"]
