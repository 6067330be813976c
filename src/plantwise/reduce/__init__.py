"""Model reduction: balanced truncation and singular perturbation, and reduction of a plant's
parallel units with respect to the plant-wide model (seed Sec. 2.7)."""

from plantwise.reduce.balanced import (
    ReductionResult,
    balanced_truncation,
    error_bound,
    gramians,
    hankel_singular_values,
    require_stable,
    stable_part,
)

from plantwise.reduce.lyapunov import LyapunovFactor, lyapunov_dense, lyapunov_factor
from plantwise.reduce.structured import (
    StructuredReduction,
    global_reduction,
    h2_norm,
    hinf_norm,
    naive_reduction,
    reduce_configurations,
    stable_gramians,
    structured_gramians,
    structured_reduction,
)

__all__ = [
    "lyapunov_dense", "lyapunov_factor", "LyapunovFactor",
    "structured_reduction", "naive_reduction", "global_reduction", "reduce_configurations", "StructuredReduction",
    "stable_gramians", "structured_gramians", "hinf_norm", "h2_norm",
    "gramians", "hankel_singular_values", "balanced_truncation", "ReductionResult", "error_bound",
    "require_stable", "stable_part",
]
