"""The result of every estimator: an :class:`Estimate` (model, covariance, noise, provenance, diagnostics).

Every function of :mod:`plantwise.identify` returns an :class:`Estimate` or a documented
subclass of it, so that merging, the plant, the store, the workflow and the report read any
estimate the same way (DESIGN.md, "Conventions": estimated models carry their uncertainty and
provenance).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from plantwise.errors import ModelError
from plantwise.models.provenance import Provenance

__all__ = ["Estimate", "ParameterCovariance", "NoiseDescription"]


def _frozen(values: Any) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ParameterCovariance:
    """Covariance of an estimated parameter vector, with the names of its entries.

    Attributes
    ----------
    matrix : ndarray, shape (p, p)
        The covariance (not normalized: for least squares ``s^2 (Phi^T Phi)^-1``).
    names : tuple of str
        ``names[k]`` is the parameter that row and column ``k`` refer to, e.g. ``"a1"``,
        ``"b1[u]"``, ``"B[x1,u]"``, ``"tau"``.
    """

    matrix: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        matrix = _frozen(self.matrix)
        names = tuple(str(n) for n in self.names)
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] != len(names):
            raise ModelError(
                f"a parameter covariance must be square with one name per row; got shape {matrix.shape} "
                f"and {len(names)} names."
            )
        if len(set(names)) != len(names):
            raise ModelError(f"parameter names must be unique; got {list(names)}.")
        object.__setattr__(self, "matrix", matrix)
        object.__setattr__(self, "names", names)

    @property
    def size(self) -> int:
        """Number of parameters p."""
        return len(self.names)

    def std(self) -> dict[str, float]:
        """Standard deviation of every parameter, by name."""
        return dict(zip(self.names, np.sqrt(np.clip(np.diag(self.matrix), 0.0, None)).tolist()))

    def select(self, names: Sequence[str]) -> ParameterCovariance:
        """The covariance of the parameters ``names`` (a marginal: rows and columns picked)."""
        unknown = [n for n in names if n not in self.names]
        if unknown:
            raise ModelError(f"unknown parameters {unknown}; the covariance has {list(self.names)}.")
        index = [self.names.index(n) for n in names]
        return ParameterCovariance(self.matrix[np.ix_(index, index)], tuple(names))


@dataclass(frozen=True, eq=False)
class NoiseDescription:
    """The stochastic part of an estimate.

    Attributes
    ----------
    K : ndarray (n, l) or None
        Kalman gain of the innovations form ``x+ = A x + B u + K e, y = C x + D u + e``
        (state-space estimates); None where the estimator gives none.
    covariance : ndarray (l, l) or None
        Covariance of the innovations e (for a scalar output, the 1 x 1 noise variance).
    model : object or None
        A noise model in the estimate's own structure, where the method has one (ARX:
        ``1 / A(q)``, carried by the ARX model itself).
    """

    K: np.ndarray | None = None
    covariance: np.ndarray | None = None
    model: Any = None

    def __post_init__(self) -> None:
        if self.K is not None:
            object.__setattr__(self, "K", _frozen(np.atleast_2d(self.K)))
        if self.covariance is not None:
            object.__setattr__(self, "covariance", _frozen(np.atleast_2d(self.covariance)))


@dataclass(frozen=True, eq=False)
class Estimate:
    """An estimated model with its uncertainty, noise description, provenance and diagnostics.

    Attributes
    ----------
    model : StateSpace, PolynomialModel or another model of :mod:`plantwise.models`
        The estimated model (with its ``provenance`` set to :attr:`provenance`).
    covariance : ParameterCovariance or None
        Covariance of the estimated parameters with their names; None where the method gives
        none (the diagnostics then say why).
    noise : NoiseDescription
        Kalman gain and innovation covariance, or the noise model.
    provenance : Provenance
        Method, options, data fingerprint, number of samples, loss, fit and FPE/AIC,
        filled by :func:`plantwise.identify.make_estimate` for every estimator.
    diagnostics : mapping
        What the method found on the way: singular values, posterior, starts, ...
        (read-only).
    """

    model: Any
    covariance: ParameterCovariance | None
    noise: NoiseDescription
    provenance: Provenance
    diagnostics: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "diagnostics", MappingProxyType(dict(self.diagnostics)))

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters :attr:`covariance` refers to (empty without a covariance)."""
        return () if self.covariance is None else self.covariance.names

    @property
    def K(self) -> np.ndarray | None:
        """Kalman gain of the innovations form (:attr:`noise` ``.K``)."""
        return self.noise.K

    @property
    def noise_covariance(self) -> np.ndarray | None:
        """Innovation covariance (:attr:`noise` ``.covariance``)."""
        return self.noise.covariance

    def __repr__(self) -> str:
        p = self.provenance
        cov = "none" if self.covariance is None else f"{self.covariance.size} parameters"
        return (f"{type(self).__name__}(method={p.method!r}, model={type(self.model).__name__}, "
                f"covariance={cov}, n_samples={p.n_samples}, fit={p.fit_percent:.4g} %)")
