"""Estimators: least squares (ARX, FIR) and subspace methods (MOESP, N4SID, CVA)."""

from plantwise.identify.arx import arx, arx_regressor, fir, information_criteria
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
    "subspace_id", "moesp", "n4sid", "cva", "select_order", "SubspaceResult", "input_regression", "InputEstimate",
]
