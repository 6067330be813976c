"""Provenance of an estimated model: how, from which data and with what result."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Provenance"]


@dataclass(frozen=True)
class Provenance:
    """Where an estimated model came from.

    Attributes
    ----------
    method : str
        Estimator name, e.g. ``"arx"``.
    options : dict
        The estimator's options (orders, delays, weighting) as JSON-safe values.
    data_fingerprint : str or None
        :meth:`plantwise.data.IOData.fingerprint` of the estimation data.
    n_samples : int
        Number of equations (regressor rows) the estimate used.
    loss : float
        Mean squared residual ``V = ||e||^2 / N``.
    fit_percent : float
        NRMSE fit of the one-step prediction on the estimation data, in %.
    fpe, aic : float
        Akaike's final prediction error and the (raw) information criterion,
        with the definitions of Ljung (1999), Sec. 16.4.
    sources : tuple of dict
        For combined models (merging), the models that went in and their weights.
    excitation : dict or None
        The input spectrum of the estimation data
        (:meth:`plantwise.data.spectrum.ExcitationSpectrum.to_dict`), which merging reads.
    """

    method: str
    options: dict[str, Any] = field(default_factory=dict)
    data_fingerprint: str | None = None
    n_samples: int = 0
    loss: float = float("nan")
    fit_percent: float = float("nan")
    fpe: float = float("nan")
    aic: float = float("nan")
    sources: tuple[dict[str, Any], ...] = ()
    excitation: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-safe dictionary."""
        out = dataclasses.asdict(self)
        out["sources"] = list(self.sources)
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Provenance:
        """Inverse of :meth:`to_dict`."""
        values = dict(values)
        values["sources"] = tuple(values.get("sources", ()))
        return cls(**values)
