"""Model reduction: balanced truncation and singular perturbation, and reduction of a plant's
parallel units with respect to the plant-wide model (seed Sec. 2.7).

The Lyapunov solvers (dense and low-rank ADI) and the stability test these methods rely on are
those of :mod:`plantwise.linalg` (:func:`plantwise.linalg.solve_lyapunov`,
:func:`plantwise.linalg.lyapunov_factor`, :func:`plantwise.linalg.require_stable`)."""

from plantwise.reduce.balanced import (
    ReductionResult,
    balanced_truncation,
    error_bound,
    gramians,
    hankel_singular_values,
    stable_part,
)
from plantwise.reduce.structured import (
    StructuredReduction,
    global_reduction,
    h2_norm,
    hinf_norm,
    insert_group,
    naive_reduction,
    reduce_configurations,
    reduced_group,
    stable_gramians,
    structured_gramians,
    structured_reduction,
    structured_reduction_from_blocks,
)
from plantwise.reduce.gramian_update import ConfigurationGramians
from plantwise.reduce.ports import ConfigurationNorms, PortResponses, group_model

__all__ = [
    "structured_reduction", "structured_reduction_from_blocks", "reduced_group", "insert_group",
    "ConfigurationGramians", "PortResponses", "ConfigurationNorms", "group_model",
    "naive_reduction", "global_reduction", "reduce_configurations", "StructuredReduction",
    "stable_gramians", "structured_gramians", "hinf_norm", "h2_norm",
    "gramians", "hankel_singular_values", "balanced_truncation", "ReductionResult", "error_bound",
    "stable_part",
]
