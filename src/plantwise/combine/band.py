"""Band-limited equivalent data: a source model as steady-state sinusoids in its excitation band (seed Sec. 2.2).

A model estimated from N samples of an input with spectrum Phi_u carries the information of
that spectrum, through that model. Its band-limited equivalent data are sinusoids at
frequencies inside the recorded excitation band (:mod:`plantwise.data.spectrum`), each with the
model's exact steady-state response, so the records are consistent with the model and carry no
information from outside its band. A sinusoid of squared amplitude p at omega contributes
``p / 2 Re(w w^H)`` to the regressor Gram of an ARX structure, w the phasor of the regressor
(``-G z^k`` for the lagged outputs, ``z^(nk + i)`` for the inputs, ``z = exp(-i omega Ts)``), and
``p / 2 Re(w conj(G))`` to its right-hand side: each frequency is two rows of a least-squares
problem (the cosine and the sine component), of any target structure.

The powers: for an ARX/FIR source, non-negative least squares on the input-input and
output-input blocks of P^-1 (noise-free in expectation; the output-output block mostly
reflects the noise, and fitting it misleads); for other sources, the recorded spectrum times N.
The floor (:func:`merge_floor`) is the same fit with every source's recorded spectrum times
N_i, weighted 1/s_i^2: the infinite-length, information-weighted merge, the best the sources
can give in the target structure.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from plantwise.data.spectrum import ExcitationSpectrum
from plantwise.errors import ModelError, NumericalError, PlantwiseWarning
from plantwise.models import ARX

__all__ = ["BandData", "band_data", "band_rows", "floor_data", "q_inverse", "source_spectrum", "response_jacobian",
           "residual_sensitivity"]

_FALLBACK_GRID = 64


@dataclass(frozen=True)
class BandData:
    """A source model's band-limited equivalent data: sinusoids and its steady-state responses.

    Attributes
    ----------
    omega : ndarray (K,)
        Frequencies in rad/s.
    inputs : ndarray (K,) of int
        The input each sinusoid drives (one input at a time).
    power : ndarray (K,)
        Squared amplitudes (the information of N samples included).
    response : ndarray (K,) complex
        The source's frequency response from that input at that frequency.
    Ts : float
        Sample time.
    n_inputs : int
        Inputs of the source.
    spectrum_source : str
        ``"recorded"`` (the model's provenance), ``"given"``, or ``"estimated"`` (from P^-1).
    """

    omega: np.ndarray
    inputs: np.ndarray
    power: np.ndarray
    response: np.ndarray
    Ts: float
    n_inputs: int
    spectrum_source: str

    def rows(self, na: int, nb: Sequence[int], nk: Sequence[int], a_filter: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """Regressor rows and right-hand side in the ARX structure (na, nb, nk).

        ``a_filter``: the monic A of a previous fit; the records are then filtered by 1/A
        (one Steiglitz-McBride pass).
        """
        return band_rows(self.omega, self.inputs, self.power, self.response, self.Ts, self.n_inputs, na, nb, nk,
                         a_filter)



def q_inverse(omega: np.ndarray, Ts: float) -> np.ndarray:
    """``q^-1`` on the unit circle, ``exp(-i omega Ts)``, at each frequency (rad/s)."""
    return np.exp(-1j * omega * Ts)


def _poly(coefficients: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``sum_k c_k z^k`` for each z (z = :func:`q_inverse`: powers of q^-1)."""
    return np.polynomial.polynomial.polyval(z, coefficients)


def band_rows(omega: np.ndarray, inputs: np.ndarray, power: np.ndarray, response: np.ndarray, Ts: float,
              n_inputs: int, na: int, nb: Sequence[int], nk: Sequence[int], a_filter: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Two least-squares rows per sinusoid (cosine and sine parts) of the ARX structure (na, nb, nk)."""
    z = q_inverse(omega, Ts)
    scale = 1.0 if a_filter is None else 1.0 / _poly(np.asarray(a_filter, dtype=float), z)
    G = response * scale
    cols = [-response * z**k * scale for k in range(1, na + 1)]
    for j in range(n_inputs):
        on = (inputs == j)
        cols += [np.where(on, z ** (nk[j] + i) * scale, 0.0) for i in range(nb[j])]
    W = np.column_stack(cols) if cols else np.zeros((omega.size, 0), dtype=complex)
    amp = np.sqrt(power / 2.0)
    rows = np.vstack([amp[:, None] * W.real, amp[:, None] * W.imag])
    return rows, np.concatenate([amp * G.real, amp * G.imag])


def source_spectrum(model: Any, spectrum: ExcitationSpectrum | dict[str, Any] | None = None
                    ) -> tuple[ExcitationSpectrum | None, str]:
    """The excitation spectrum of a source: given, else from its provenance, else None."""
    if spectrum is not None:
        return (spectrum if isinstance(spectrum, ExcitationSpectrum) else ExcitationSpectrum.from_dict(spectrum)), \
            "given"
    provenance = getattr(model, "provenance", None)
    recorded = getattr(provenance, "excitation", None)
    if recorded:
        return ExcitationSpectrum.from_dict(recorded), "recorded"
    return None, "estimated"


def _responses(model: Any, omega: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    G = np.zeros(omega.size, dtype=complex)
    for j in np.unique(inputs):
        on = inputs == j
        G[on] = model.freqresp(omega[on]).response[:, 0, j]
    return G


def _grid(spectrum: ExcitationSpectrum | None, m: int, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    if spectrum is None:  # every frequency: P^-1 alone must say where the information is
        omega = np.pi / Ts * (np.arange(_FALLBACK_GRID) + 0.5) / _FALLBACK_GRID
        return np.tile(omega, m), np.repeat(np.arange(m), omega.size)
    grids = [spectrum.band_frequencies(j) for j in range(m)]
    return np.concatenate(grids), np.concatenate([np.full(g.size, j) for j, g in enumerate(grids)])


def _fitted_powers(model: Any, omega: np.ndarray, inputs: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Non-negative powers whose Gram matches the input-input and output-input blocks of the ARX source's P^-1."""
    na, nb, nk = model.na, list(model.nb), list(model.nk)
    d = na + sum(nb)
    try:
        P_inv = np.linalg.inv(model.normalized_covariance)
    except np.linalg.LinAlgError:
        raise NumericalError(
            "the source's normalized covariance P is singular: band-limited data are fitted to P^-1 (a model with "
            "an unidentifiable parameter cannot be merged)."
        ) from None
    unit = np.ones(omega.size)
    rows, _ = band_rows(omega, inputs, 2.0 * unit, G, model.Ts, model.n_inputs, na, nb, nk)
    K = omega.size
    Wre, Wim = rows[:K], rows[K:]  # per sinusoid of power 2: its Gram is re re^T + im im^T
    iu, ju = np.triu_indices(d)
    keep = ju >= na  # the blocks with an input column: input-input and output-input
    iu, ju = iu[keep], ju[keep]
    design = (Wre[:, iu] * Wre[:, ju] + Wim[:, iu] * Wim[:, ju]).T * 0.5  # power p adds p/2 Re(w w^H)
    target = P_inv[iu, ju]
    norm = np.maximum(np.abs(target).max(initial=0.0), 1e-300)
    return optimize.nnls(design / norm, target / norm, maxiter=50 * K)[0]


def _records(model: Any, found: ExcitationSpectrum | None, origin: str, fitted: bool) -> BandData:
    """Sinusoids on the band grid with the source's responses: powers fitted to P^-1 or the recorded ones."""
    m, Ts = model.n_inputs, float(model.Ts)
    omega, inputs = _grid(found, m, Ts)
    G = _responses(model, omega, inputs)
    if fitted:
        power = _fitted_powers(model, omega, inputs, G)
    else:
        power = np.concatenate([found.powers(j, omega[inputs == j]) for j in range(m)])
    keep = power > 0
    return BandData(omega[keep], inputs[keep], power[keep], G[keep], Ts, m, origin)


def band_data(model: Any, spectrum: ExcitationSpectrum | dict[str, Any] | None = None) -> BandData:
    """Band-limited equivalent data of one source model.

    Parameters
    ----------
    model : ARX, FIR, OE, BJ, PolynomialModel or StateSpace
        A SISO or MISO discrete-time source. ARX/FIR sources need their covariance.
    spectrum : ExcitationSpectrum or dict, optional
        The excitation of the source's data; default the one in its provenance. An ARX/FIR
        source without one falls back to the band estimated from P^-1, with a warning.

    Returns
    -------
    BandData
        Sinusoids inside the band, their powers and the source's responses.

    Raises
    ------
    ModelError
        A source that is neither ARX/FIR with covariance nor has a spectrum, a continuous-time
        model, or a spectrum whose inputs or sample time do not match the model.
    """
    Ts = getattr(model, "Ts", None)
    if not Ts:
        raise ModelError("band-limited equivalent data need a discrete-time model (Ts > 0).")
    m = model.n_inputs
    found, origin = source_spectrum(model, spectrum)
    if found is not None:
        if found.n_inputs != m:
            raise ModelError(f"the excitation spectrum has {found.n_inputs} inputs; the model has {m}.")
        if not np.isclose(found.Ts, Ts):
            raise ModelError(f"the excitation spectrum's sample time {found.Ts} differs from the model's {Ts}.")
    is_arx = isinstance(model, ARX)
    if found is None:
        if not is_arx:
            raise ModelError(
                f"a {type(model).__name__} source without an excitation spectrum cannot give band-limited data: "
                "pass spectrum= (plantwise.data.spectrum.excitation_spectrum of its estimation inputs)."
            )
        warnings.warn(
            "the source model carries no excitation spectrum: its band is estimated from P^-1 alone, which "
            "spreads wide bands; estimate it with plantwise (which records the spectrum) or pass spectrum=.",
            PlantwiseWarning, stacklevel=3,
        )
    if is_arx and not model.has_covariance:
        raise ModelError("an ARX/FIR source needs its parameter covariance (theta ~ N(theta, s^2 P)).")
    return _records(model, found, origin, fitted=is_arx)


def response_jacobian(model: Any, data: BandData) -> np.ndarray | None:
    """d G(omega_k) / d theta of a polynomial source at the band data's sinusoids (central differences).

    Returns (K, d) complex, or None for a source without parameters and covariance.
    """
    if not getattr(model, "has_covariance", False) or not hasattr(model, "with_parameters"):
        return None
    theta = np.asarray(model.parameters, dtype=float)
    J = np.zeros((data.omega.size, theta.size), dtype=complex)
    for p in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[p]))
        step = np.zeros_like(theta)
        step[p] = h
        up = _responses(model.with_parameters(theta + step), data.omega, data.inputs)
        down = _responses(model.with_parameters(theta - step), data.omega, data.inputs)
        J[:, p] = (up - down) / (2 * h)
    return J


def residual_sensitivity(data: BandData, jacobian: np.ndarray, a: np.ndarray, a_filter: np.ndarray | None
                         ) -> np.ndarray:
    """d (b - Z theta) / d theta_source of the band rows at the target's A (rows as :meth:`BandData.rows`).

    The residual of a sinusoid is ``amp (A(z) G - B(z)) / A_f(z)``; only G depends on the source.
    """
    z = q_inverse(data.omega, data.Ts)
    factor = np.sqrt(data.power / 2.0) * _poly(np.asarray(a, dtype=float), z)
    if a_filter is not None:
        factor = factor / _poly(np.asarray(a_filter, dtype=float), z)
    E = factor[:, None] * jacobian
    return np.vstack([E.real, E.imag])


def floor_data(model: Any, spectrum: ExcitationSpectrum | dict[str, Any] | None = None) -> BandData | None:
    """The source's records at its recorded spectrum times N (the floor's data); None without a spectrum."""
    found, origin = source_spectrum(model, spectrum)
    return None if found is None else _records(model, found, origin, fitted=False)
