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

__all__ = [
    "gramians", "hankel_singular_values", "balanced_truncation", "ReductionResult", "error_bound",
    "require_stable", "stable_part",
]
