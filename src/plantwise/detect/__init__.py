"""Fault detection and isolation across a plant (seed T3.1.4, issue 13).

Residual generators from a :class:`~plantwise.plant.Plant` (per submodel at its
measured boundary, and plant-wide Kalman innovations), change tests with thresholds
from a requested false-alarm rate (chi-square windows, CUSUM, GLR for mean and
variance), isolation by structured residuals with model invalidation tied to the
model store, and a :class:`Detector` with an online ``update`` and block ``update_block``/``run``.
"""

from plantwise.detect.changes import (
    ChangeTest,
    ChiSquareTest,
    CusumTest,
    GLRMeanTest,
    GLRVarianceTest,
    check_rate,
    cusum_threshold,
    glr_threshold,
)
from plantwise.detect.detector import Alarm, DetectionResult, Detector
from plantwise.detect.isolation import Candidate, Diagnosis, Isolator, candidates, flag_suspect, is_suspect, isolation_scores
from plantwise.detect.residuals import BlockFilter, ResidualGenerator, plant_innovations, unit_residuals

__all__ = [
    "BlockFilter", "ResidualGenerator", "unit_residuals", "plant_innovations",
    "ChangeTest", "ChiSquareTest", "CusumTest", "GLRMeanTest", "GLRVarianceTest",
    "check_rate", "cusum_threshold", "glr_threshold",
    "Alarm", "DetectionResult", "Detector",
    "Candidate", "Diagnosis", "Isolator", "candidates", "isolation_scores", "flag_suspect", "is_suspect",
]
