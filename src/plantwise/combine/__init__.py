"""Combining models: merging models of one unit (seed Sec. 2.2)."""

from plantwise.combine.merging import (
    Consistency,
    EquivalentData,
    MergeResult,
    equivalent_data,
    fir_from_statespace,
    merge,
    merge_frequency,
    merge_outputs,
    merge_parameters,
)

__all__ = [
    "equivalent_data", "EquivalentData", "merge", "MergeResult", "Consistency",
    "merge_parameters", "merge_frequency", "merge_outputs", "fir_from_statespace",
]
