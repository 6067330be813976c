"""Combining models: merging models of one unit (seed Sec. 2.2) and uncertainty through
interconnections (seed Sec. 2.3): exact moments (propagation) and first-order propagation through the
sparse interconnection, with its Monte Carlo check (delta)."""

from plantwise.combine.band import BandData, band_data
from plantwise.combine.delta import PlantResponseUncertainty, delta_method, monte_carlo_response, plant_response
from plantwise.combine.merging import (
    Consistency,
    EquivalentData,
    MergeResult,
    equivalent_data,
    fir_from_statespace,
    merge,
    merge_floor,
    merge_frequency,
    merge_outputs,
    merge_parameters,
)
from plantwise.combine.moments import (
    collapse_convolution,
    convolution_moments,
    convolve_pair,
    gaussian_moment,
    product_cross_covariance,
)
from plantwise.combine.propagation import (
    MonteCarloResult,
    Propagation,
    monte_carlo,
    propagate,
)

__all__ = [
    "equivalent_data", "EquivalentData", "band_data", "BandData", "merge", "MergeResult", "Consistency",
    "merge_parameters", "merge_floor", "merge_frequency", "merge_outputs", "fir_from_statespace",
    "gaussian_moment", "collapse_convolution", "convolve_pair", "product_cross_covariance", "convolution_moments",
    "propagate", "monte_carlo", "Propagation", "MonteCarloResult",
    "delta_method", "monte_carlo_response", "plant_response", "PlantResponseUncertainty",
]
