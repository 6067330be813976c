"""Asymptotic information matrix of PEM estimates, affine in the input spectrum (seed 2.10-2.11).

For a prediction-error estimate with whitened gradient ``psi(t) = sum_k Psi_u[k] u(t - k) +
sum_k Psi_e[k] w(t - k)`` (``w`` unit-variance white noise), the per-sample information
matrix is (Ljung 1999, Sec. 9.4; Jansson & Hjalmarsson 2005, reference [19])::

    I_F = sum_{k,l} Psi_u[k] R_{l-k} Psi_u[l]^T + sum_k Psi_e[k] Psi_e[k]^T

and ``N I_F`` is the inverse asymptotic covariance of the estimate from ``N`` samples. It is
affine in the autocovariances ``R_0..R_M`` of the input: :meth:`InformationModel.terms` gives
the coefficient matrices. The gradients are those of the models of :mod:`plantwise.models`
at their own parameters (FIR, ARX, OE, a state space with parameterized ``A``, and the cascade
of seed 2.10). Impulse responses of IIR gradient filters are their Markov parameters
(:func:`plantwise.linalg.markov.markov_parameters`), truncated once the tail is below
``1e-12`` of the peak.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise.errors import ModelError, StabilityError
from plantwise.linalg.markov import markov_parameters
from plantwise.models import ARX, FIR, OE, PolynomialModel, StateSpace

__all__ = [
    "InformationModel",
    "fir_information",
    "arx_information",
    "oe_information",
    "state_space_information",
    "cascade_fir_information",
]

_TAIL = 1e-12
_MAX_LENGTH = 20000


@dataclass(frozen=True)
class InformationModel:
    """Whitened gradient impulse responses of a model structure at ``theta_0``.

    Attributes
    ----------
    psi_u : ndarray, shape (L, n, p, m)
        ``Psi_u[k][i, j, a]``: response of the whitened gradient of output ``j`` w.r.t.
        ``theta_i`` to a unit impulse on input ``a`` at lag ``k``.
    psi_e : ndarray, shape (L_e, n, p, p)
        Same for the unit-variance whitened noise (zero length for output-error structures).
    parameter_names : tuple of str
        Names of the parameters ``theta``, e.g. the model's ``parameter_names``.
    theta0 : ndarray, shape (n,)
        The parameter values the gradients are taken at.
    """

    psi_u: np.ndarray
    psi_e: np.ndarray
    parameter_names: tuple[str, ...]
    theta0: np.ndarray

    @property
    def n_params(self) -> int:
        """Number of parameters ``n``."""
        return self.psi_u.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of input channels ``m`` the spectrum acts on."""
        return self.psi_u.shape[3]

    def noise_information(self) -> np.ndarray:
        """Input-independent part ``sum_k Psi_e[k] Psi_e[k]^T`` (non-zero for ARX).

        Returns
        -------
        ndarray, shape (n, n)
        """
        n = self.n_params
        if self.psi_e.shape[0] == 0:
            return np.zeros((n, n))
        return np.einsum("kipa,kjpa->ij", self.psi_e, self.psi_e)

    def terms(self, order: int) -> np.ndarray:
        """Coefficients ``C[tau, a, b]`` (n x n) with ``I_F = I_e + sum C[tau,a,b] R_tau[a, b]``.

        ``C[0] = sum_k Psi[k][:, :, a] Psi[k][:, :, b]^T`` and, for ``tau >= 1``, the lag ``tau``
        and its mirror ``-tau`` combined, ``S_tau + S_tau^T`` with
        ``S_tau[a, b] = sum_k Psi[k][:, :, a] Psi[k + tau][:, :, b]^T``.

        Parameters
        ----------
        order : int
            Largest lag ``M``.

        Returns
        -------
        ndarray, shape (M + 1, m, m, n, n)
        """
        P = self.psi_u
        L = P.shape[0]
        out = np.zeros((order + 1, self.n_inputs, self.n_inputs, self.n_params, self.n_params))
        for tau in range(min(order, L - 1) + 1):
            S = np.einsum("kipa,kjpb->abij", P[: L - tau], P[tau:])
            out[tau] = S if tau == 0 else S + np.transpose(S, (0, 1, 3, 2))
        return out

    def information(self, autocovariance: Any) -> np.ndarray:
        """Per-sample information ``I_F`` for the input autocovariances ``R_0..R_M``.

        Parameters
        ----------
        autocovariance : array_like, shape (M + 1, m, m) or (M + 1,) for one input
            ``R_tau = E[u(t + tau) u(t)^T]``.

        Returns
        -------
        ndarray, shape (n, n)

        Raises
        ------
        ModelError
            The autocovariances do not fit the number of inputs.
        """
        R = np.asarray(autocovariance, dtype=float)
        if R.ndim == 1:
            R = R[:, None, None]
        if R.ndim != 3 or R.shape[1:] != (self.n_inputs, self.n_inputs):
            raise ModelError(f"autocovariance must have shape (M+1, {self.n_inputs}, {self.n_inputs}), got {R.shape}.")
        C = self.terms(R.shape[0] - 1)
        return self.noise_information() + np.einsum("tabij,tab->ij", C, R)

    def white_information(self) -> np.ndarray:
        """``I_F`` for unit white input on every channel.

        Its null space is the set of directions no bounded input spectrum can make informative.

        Returns
        -------
        ndarray, shape (n, n)
        """
        return self.information(np.eye(self.n_inputs)[None])

    def unidentifiable_directions(self, rtol: float = 1e-9) -> np.ndarray:
        """Orthonormal basis of the null space of the white-input information.

        Parameters
        ----------
        rtol : float
            Eigenvalues up to ``rtol`` times the largest count as zero.

        Returns
        -------
        ndarray, shape (n, k)
        """
        info = self.white_information()
        vals, vecs = np.linalg.eigh((info + info.T) / 2)
        return vecs[:, vals <= rtol * max(vals.max(), np.finfo(float).tiny)]


def _response(b: np.ndarray, delay: int, den: np.ndarray) -> np.ndarray:
    """Impulse response of ``q^-delay b(q^-1) / den(q^-1)``, truncated where the tail is negligible.

    The filter is realized as an OE model; its Markov parameters are the response.
    """
    realization = OE(b=[b], f=[den], nk=delay).to_statespace()
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    if rho >= 1.0:
        raise StabilityError(f"Gradient filter has a pole of modulus {rho:.4g} >= 1; the model must be stable.")
    length = delay + b.size + den.size
    if rho > 0:
        length += int(np.ceil(np.log(_TAIL) / np.log(rho))) + 20
    if length > _MAX_LENGTH:
        raise StabilityError(f"Poles too close to the unit circle (modulus {rho:.6g}) for the information matrix.")
    return markov_parameters(realization.A, realization.B, realization.C, realization.D, length)[:, 0, 0]


def _delay(k: int) -> np.ndarray:
    """Impulse response of the pure delay ``q^-k``."""
    return np.concatenate([np.zeros(k), np.ones(1)])


def _noise_variance(model: PolynomialModel) -> float:
    lam = float(model.noise_variance)
    if not np.isfinite(lam) or lam <= 0:
        raise ModelError(
            f"the model's noise_variance must be a finite positive variance for its information, got {lam!r}; "
            "rebuild it with noise_variance=..."
        )
    return lam


def _channels(model: PolynomialModel, input: str | int | None) -> list[int]:
    if input is None:
        return list(range(model.n_inputs))
    if isinstance(input, str):
        if input not in model.input_names:
            raise ModelError(f"the model has inputs {list(model.input_names)}; got input {input!r}.")
        return [model.input_names.index(input)]
    if isinstance(input, (int, np.integer)) and not isinstance(input, bool) and 0 <= input < model.n_inputs:
        return [int(input)]
    raise ModelError(f"input must be an input name or an index below {model.n_inputs}; got {input!r}.")


def _parameter_index(model: PolynomialModel) -> dict[str, list[int]]:
    """Positions of each polynomial's coefficients in ``model.parameters`` (``getpvec`` order)."""
    sizes = [("a", model.na)] + [(f"b{j}", nb) for j, nb in enumerate(model.nb)]
    sizes += [("c", model.nc), ("d", model.nd)] + [(f"f{j}", nf) for j, nf in enumerate(model.nf)]
    out, pos = {}, 0
    for key, size in sizes:
        out[key] = list(range(pos, pos + size))
        pos += size
    return out


def _assemble(
    model: PolynomialModel,
    keys: list[str],
    channels: list[int],
    gradients: list[dict[int, np.ndarray]],
    noise: list[np.ndarray],
) -> InformationModel:
    """``InformationModel`` of a single-output model from per-parameter gradient responses.

    ``gradients[i]`` maps each excited input (its position in ``channels``) to the response of
    the gradient w.r.t. parameter ``i``; ``noise[i]`` is its response to the innovation (empty
    list: output error). Only the input part is whitened by ``1/sqrt(lambda)``.
    """
    s = 1.0 / np.sqrt(_noise_variance(model))
    index = _parameter_index(model)
    rows = [i for key in keys for i in index[key]]
    L = max(r.size for g in gradients for r in g.values())
    psi_u = np.zeros((L, len(rows), 1, len(channels)))
    for i, g in enumerate(gradients):
        for c, r in g.items():
            psi_u[: r.size, i, 0, c] = r * s
    if noise:
        Le = max(r.size for r in noise)
        psi_e = np.zeros((Le, len(rows), 1, 1))
        for i, r in enumerate(noise):
            psi_e[: r.size, i, 0, 0] = r
    else:
        psi_e = np.zeros((0, len(rows), 1, 1))
    names = tuple(model.parameter_names[i] for i in rows)
    return InformationModel(psi_u, psi_e, names, model.parameters[rows])


def _arx_gradients(model: ARX, input: str | int | None) -> InformationModel:
    channels = _channels(model, input)
    A = model.a
    gradients: list[dict[int, np.ndarray]] = []
    noise: list[np.ndarray] = []
    for k in range(model.na):
        # d y_hat / d a_(k+1) = -q^-(k+1) (sum_j B_j u_j / A  +  e / A)
        gradients.append({c: -_response(model.b[j], model.nk[j] + k + 1, A) for c, j in enumerate(channels)})
        noise.append(-_response(np.ones(1), k + 1, A))
    for c, j in enumerate(channels):
        for k in range(model.nb[j]):
            gradients.append({c: _delay(model.nk[j] + k)})
            noise.append(np.zeros(1))
    keys = ["a"] + [f"b{j}" for j in channels]
    return _assemble(model, keys, channels, gradients, noise if model.na else [])


def fir_information(model: FIR, input: str | int | None = None) -> InformationModel:
    """Information of an FIR model ``y = sum_j B_j(q) u_j(t - nk_j) + e``: gradients ``q^-(nk_j+k)``.

    The FIR information does not depend on the coefficients, only on their number and delays.

    Parameters
    ----------
    model : FIR
        The model at ``theta_0`` (its ``noise_variance`` is ``lambda``).
    input : str or int, optional
        The one input the experiment excites (the others rest at zero, so their coefficients
        carry no information and are left out). ``None``: every input, one spectrum channel each.

    Returns
    -------
    InformationModel

    Raises
    ------
    ModelError
        Not an FIR model (use :func:`arx_information`), a non-positive noise variance or an
        unknown input.
    """
    if not isinstance(model, ARX) or model.na:
        raise ModelError(f"fir_information needs an FIR model (A = 1); got {model!r}. Use arx_information for ARX.")
    return _arx_gradients(model, input)


def arx_information(model: ARX, input: str | int | None = None) -> InformationModel:
    """Information of an ARX model ``A y = sum_j B_j u_j(t - nk_j) + e``, parameters ``(a, b_j)``.

    Gradients ``-q^-k B_j/A`` (input part), ``-q^-k / A`` (noise part: ARX information is
    positive definite even without input when ``na > 0``) and ``q^-(nk_j + k)`` (Ljung 1999,
    Sec. 9.4).

    Parameters
    ----------
    model : ARX
        The model at ``theta_0``, stable (its ``noise_variance`` is ``lambda``).
    input : str or int, optional
        The one input the experiment excites: the parameters are ``a`` and that input's ``b``
        (the others rest at zero, so their coefficients carry no information and are left
        out). ``None``: every input, one spectrum channel each.

    Returns
    -------
    InformationModel

    Raises
    ------
    ModelError
        Not an ARX model, a non-positive noise variance or an unknown input.
    StabilityError
        ``A`` has a root on or outside the unit circle.
    """
    if not isinstance(model, ARX):
        raise ModelError(f"arx_information needs an ARX model; got {type(model).__name__}.")
    return _arx_gradients(model, input)


def oe_information(model: OE, input: str | int | None = None) -> InformationModel:
    """Information of an output-error model ``y = sum_j B_j/F_j u_j(t - nk_j) + e``.

    Parameters ``(b_j, f_j)``; gradients ``q^-(nk_j + k) / F_j`` and ``-q^-k B_j / F_j^2``
    (Ljung 1999, Sec. 9.4).

    Parameters
    ----------
    model : OE
        The model at ``theta_0``, stable (its ``noise_variance`` is ``lambda``).
    input : str or int, optional
        The one input the experiment excites (the others' coefficients are left out).
        ``None``: every input, one spectrum channel each.

    Returns
    -------
    InformationModel

    Raises
    ------
    ModelError
        Not an OE model, a non-positive noise variance or an unknown input.
    StabilityError
        An ``F_j`` has a root on or outside the unit circle.
    """
    if not isinstance(model, OE):
        raise ModelError(f"oe_information needs an OE model; got {type(model).__name__}.")
    channels = _channels(model, input)
    gradients: list[dict[int, np.ndarray]] = []
    for c, j in enumerate(channels):
        gradients += [{c: _response(np.ones(1), model.nk[j] + k, model.f[j])} for k in range(model.nb[j])]
    for c, j in enumerate(channels):
        F2 = np.convolve(model.f[j], model.f[j])
        gradients += [{c: -_response(model.b[j], model.nk[j] + k + 1, F2)} for k in range(model.nf[j])]
    keys = [f"b{j}" for j in channels] + [f"f{j}" for j in channels]
    return _assemble(model, keys, channels, gradients, [])


def cascade_fir_information(g1: FIR, g2: FIR) -> InformationModel:
    """The cascade of seed 2.10: ``y1 = G1 u + e1``, ``y2 = G2 G1 u + e2``, both outputs measured.

    ``G_i = 1 + b_i1 q^-1 + ...`` are monic FIR models (leading coefficient 1 known, no delay),
    ``theta = (b1, b2)`` without the leading ones, and the PEM criterion weights the outputs by
    ``1/lambda_i`` with ``lambda_i`` the noise variance of ``g_i`` (seed 2.10). For first-order
    subsystems the information is (seed 2.10, with the two off-diagonal/diagonal labels of the
    printed matrix put in place)::

        I_11 = r0/l1 + ((1 + b2^2) r0 + 2 b2 r1)/l2
        I_22 = ((1 + b1^2) r0 + 2 b1 r1)/l2
        I_12 = ((1 + b1 b2) r0 + (b1 + b2) r1)/l2

    Parameters
    ----------
    g1 : FIR
        ``G1`` from ``u`` to ``y1``, e.g. ``FIR(b=[[1.0, b11]], nk=0, noise_variance=lambda1)``.
    g2 : FIR
        ``G2`` from ``G1 u`` to ``y2`` with ``noise_variance=lambda2``.

    Returns
    -------
    InformationModel
        Two outputs, one input; parameters ``b1_1.., b2_1..``.

    Raises
    ------
    ModelError
        A subsystem is not a single-input FIR model with ``nk = 0`` and leading coefficient 1, or
        has a non-positive noise variance.
    """
    for name, g in (("g1", g1), ("g2", g2)):
        if not isinstance(g, ARX) or g.na or g.n_inputs != 1 or g.nk[0] != 0 or g.b[0].size < 1 or g.b[0][0] != 1.0:
            raise ModelError(
                f"{name} must be a monic single-input FIR model G = 1 + b_1 q^-1 + ..., e.g. "
                f"FIR(b=[[1.0, 0.5]], nk=0, noise_variance=1.0); got {g!r}."
            )
    l1, l2 = _noise_variance(g1), _noise_variance(g2)
    G1, G2 = g1.b[0], g2.b[0]
    b1, b2 = G1[1:], G2[1:]
    out1 = [_delay(k + 1) / np.sqrt(l1) for k in range(b1.size)] + [np.zeros(1)] * b2.size
    out2 = [np.concatenate([np.zeros(k + 1), G2]) / np.sqrt(l2) for k in range(b1.size)]
    out2 += [np.concatenate([np.zeros(k + 1), G1]) / np.sqrt(l2) for k in range(b2.size)]
    responses = out1 + out2
    L = max(r.size for r in responses)
    stacked = np.stack([np.pad(r, (0, L - r.size)) for r in responses])
    psi = np.stack([stacked[: len(out1)], stacked[len(out1):]], axis=-1)
    psi_u = np.transpose(psi, (1, 0, 2))[:, :, :, None]
    names = tuple(f"b1_{k + 1}" for k in range(b1.size)) + tuple(f"b2_{k + 1}" for k in range(b2.size))
    return InformationModel(psi_u, np.zeros((0, len(names), 2, 2)), names, np.concatenate([b1, b2]))


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


def state_space_information(
    model: StateSpace,
    dA: Sequence[Any] | Callable[[np.ndarray], Any],
    theta0: Any,
    noise_covariance: Any,
    length: int | None = None,
) -> InformationModel:
    """State space with parameterized ``A`` (seed eqs. (15)-(16)), output-error predictor.

    ``x+ = A(theta) x + B u``, ``y = C x + D u + e``, ``cov e = Lambda``; only ``A`` depends on
    ``theta``. The gradient ``dx/dtheta_i`` obeys ``d+ = A d + (dA/dtheta_i) x``, so its
    impulse response at lag ``k`` is ``C sum_j A^j dA_i A^{k-2-j} B``.

    Parameters
    ----------
    model : StateSpace
        The discrete-time model at ``theta_0``: ``A(theta_0)``, ``B``, ``C`` (the identity
        for seed eq. (16), every state measured).
    dA : sequence of array_like, or callable theta -> A(theta)
        ``dA/dtheta_i`` at ``theta_0`` (exact for ``A`` affine in ``theta``, e.g. the railcar),
        or the map ``A(theta)``, then differentiated by central differences (step 1e-6).
    theta0 : array_like, shape (n,)
        The parameter values of ``model``.
    noise_covariance : array_like, shape (p, p), or float
        ``Lambda`` (a scalar means ``Lambda I``).
    length : int, optional
        Impulse-response length; by default until ``rho(A)^k < 1e-12``.

    Returns
    -------
    InformationModel
        Parameters named ``theta0``, ``theta1``, ...

    Raises
    ------
    ModelError
        A continuous-time model, ``dA`` of the wrong number or shape, a callable whose
        ``A(theta_0)`` is not ``model.A``, or a covariance that is not positive definite.
    StabilityError
        ``A(theta_0)`` has spectral radius >= 1.
    """
    if not isinstance(model, StateSpace) or not model.is_discrete:
        raise ModelError("model must be a discrete-time StateSpace at theta_0; discretize it first.")
    theta0 = np.atleast_1d(np.asarray(theta0, dtype=float))
    if theta0.ndim != 1 or not np.all(np.isfinite(theta0)):
        raise ModelError(f"theta0 must be a finite 1-D parameter vector, got {theta0!r}.")
    A0, B, C = _dense(model.A), _dense(model.B), _dense(model.C)
    if callable(dA):
        A_of = dA
        if not np.allclose(np.asarray(A_of(theta0), float), A0, rtol=1e-9, atol=1e-12):
            raise ModelError("A(theta0) from the callable dA differs from model.A; build the model at theta0.")
        h = 1e-6
        dA = [(np.asarray(A_of(theta0 + h * e), float) - np.asarray(A_of(theta0 - h * e), float)) / (2 * h)
              for e in np.eye(theta0.size)]
    dA = [np.asarray(d, float) for d in dA]
    if len(dA) != theta0.size or any(d.shape != A0.shape for d in dA):
        raise ModelError(f"dA must hold {theta0.size} matrices of shape {A0.shape}.")
    Lam = np.atleast_2d(np.asarray(noise_covariance, float))
    if Lam.shape == (1, 1):
        Lam = Lam[0, 0] * np.eye(C.shape[0])
    if Lam.shape != (C.shape[0], C.shape[0]):
        raise ModelError(f"noise_covariance must be ({C.shape[0]}, {C.shape[0]}) or a scalar.")
    try:
        W = np.linalg.inv(np.linalg.cholesky((Lam + Lam.T) / 2))
    except np.linalg.LinAlgError:
        raise ModelError("noise_covariance must be positive definite.") from None
    rho = float(np.max(np.abs(np.linalg.eigvals(A0))))
    if rho >= 1.0:
        raise StabilityError(f"A(theta0) has spectral radius {rho:.4g} >= 1; the model must be stable.")
    if length is None:
        length = 2 if rho == 0 else int(np.ceil(np.log(_TAIL) / np.log(rho))) + 2
        length = min(length, _MAX_LENGTH)
    WC = W @ C
    psi = np.zeros((length, theta0.size, C.shape[0], B.shape[1]))
    X = B.copy()  # A^(k-1) B at lag k
    D = [np.zeros_like(B) for _ in dA]
    for k in range(1, length):
        for i, d in enumerate(dA):
            psi[k, i] = WC @ D[i]
            D[i] = A0 @ D[i] + d @ X
        X = A0 @ X
    names = tuple(f"theta{i}" for i in range(theta0.size))
    return InformationModel(psi, np.zeros((0, theta0.size, C.shape[0], C.shape[0])), names, theta0)
