"""The bundled demo unit and the job ``make demo`` runs on it.

The unit is one boiler of the seed's boiler house (seed Sec. 2.7), with
inputs fuel flow FF and header pressure p and output steam flow SF:

    d/dt [g; p_d] = [[-1/T, 0], [1/V, -K/V]] [g; p_d] + [[Ks/T, 0], [0, K/V]] [FF; p]
    SF = K (p_d - p)

g is the steam generation and p_d the drum pressure. The seed prints
B_11 = Ks; a first-order lag of steady gain Ks needs Ks/T (DESIGN.md), and
T is not given in the seed: T = 5 s here, with the seed's Ks = 10, V = 300,
K = 100 for boiler 1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from plantwise.data import IOData, idinput
from plantwise.identify import arx
from plantwise.models import ARX, StateSpace

__all__ = ["boiler_unit", "boiler_arx", "UnitDemoResult", "run_unit_demo"]


def boiler_unit(T: float = 5.0, V: float = 300.0, K: float = 100.0, Ks: float = 10.0) -> StateSpace:
    """Continuous-time linearized boiler of seed Sec. 2.7 (inputs FF, p; output SF).

    Parameters
    ----------
    T : float
        Time constant of fuel flow -> steam generation, s.
    V : float
        Boiler (drum) volume.
    K : float
        Conductivity of the pipe from boiler to header.
    Ks : float
        Steam produced per unit fuel.

    Returns
    -------
    StateSpace
        Continuous time, states ``(steam_generation, drum_pressure)``, inputs
        ``(FF, p)``, output ``(SF,)``; steady gains Ks from FF and 0 from p.

    Notes
    -----
    Seed Sec. 2.7, "Linearized Boiler Model", with B_11 = Ks / T instead of the
    printed Ks (a unit-gain lag times Ks; DESIGN.md) and u ordered (FF, p).

    Examples
    --------
    >>> boiler_unit().dcgain()
    array([[10.,  0.]])
    """
    A = [[-1.0 / T, 0.0], [1.0 / V, -K / V]]
    B = [[Ks / T, 0.0], [0.0, K / V]]
    C = [[0.0, K]]
    D = [[0.0, -K]]
    return StateSpace(
        A, B, C, D, Ts=None, input_names=["FF", "p"], output_names=["SF"],
        state_names=["steam_generation", "drum_pressure"],
    )


def boiler_arx(Ts: float = 1.0, noise_variance: float = 1.0, **params: float) -> ARX:
    """The sampled boiler written exactly as an ARX model with a common denominator.

    ZOH sampling gives SF = B_FF/A FF + B_p/A p with a second-order A; FF acts
    with one sample delay, p directly (nk = 0).

    Parameters
    ----------
    Ts : float
        Sample time, s.
    noise_variance : float
        Variance of the white equation noise e in ``A SF = B_FF FF + B_p p + e``.
    **params : float
        ``T``, ``V``, ``K``, ``Ks`` of :func:`boiler_unit`.

    Returns
    -------
    ARX
        ``na = 2``, ``nb = (2, 3)``, ``nk = (1, 0)``, inputs ``(FF, p)``, output
        ``SF``; simulating it equals simulating the ZOH-sampled boiler (to
        rounding).

    Notes
    -----
    Seed Sec. 2.7 boiler, sampled exactly (zero-order hold) and written by
    :func:`scipy.signal.ss2tf` per input over the common denominator.

    Examples
    --------
    >>> boiler_arx(Ts=1.0).parameter_names
    ('a1', 'a2', 'b[FF]1', 'b[FF]2', 'b[p]0', 'b[p]1', 'b[p]2')
    """
    sys = boiler_unit(**params).discretize(Ts)
    nums, den = [], None
    for j in range(sys.n_inputs):
        num, den = signal.ss2tf(sys.A, sys.B, sys.C, sys.D, input=j)
        nums.append(num[0])
    return ARX(
        a=den, b=[nums[0][1:], nums[1]], nk=[1, 0], Ts=Ts, noise_variance=noise_variance,
        input_names=sys.input_names, output_names=["SF"],
    )


@dataclass(frozen=True)
class UnitDemoResult:
    """Figures of the unit demo.

    Attributes
    ----------
    model : ARX
        Estimated on the first 60 % of the record, with parameter covariance.
    true_model : ARX
        The ARX form of the sampled boiler that generated the data (:func:`boiler_arx`).
    validation_fit_simulation : float
        Simulation fit on the last 40 %, in % (NRMSE fit).
    validation_fit_one_step : float
        One-step-ahead prediction fit on the last 40 %, in %.
    max_realization_difference : float
        Largest difference between the sampled StateSpace boiler and its ARX
        form on the same input (rounding only).
    """

    model: ARX
    true_model: ARX
    validation_fit_simulation: float
    validation_fit_one_step: float
    max_realization_difference: float

    def table(self) -> str:
        """Parameter table: true value, estimate, standard deviation.

        Returns
        -------
        str
            One line per parameter, with ``|estimate - true| / std``.
        """
        lines = [f"{'parameter':<10} {'true':>12} {'estimate':>12} {'std':>10} {'|err|/std':>10}"]
        for name, t, e, s in zip(self.model.parameter_names, self.true_model.parameters,
                                 self.model.parameters, self.model.std):
            lines.append(f"{name:<10} {t:12.6f} {e:12.6f} {s:10.6f} {abs(e - t) / s:10.2f}")
        return "\n".join(lines)

    def summary(self) -> dict[str, Any]:
        """Headline figures, JSON-safe.

        Returns
        -------
        dict
            Validation fits (rounded to 0.001 %), FPE, AIC, the estimated noise
            variance and the realization difference.
        """
        return {
            "fit_simulation_percent": round(self.validation_fit_simulation, 3),
            "fit_one_step_percent": round(self.validation_fit_one_step, 3),
            "fpe": self.model.fpe,
            "aic": self.model.aic,
            "noise_variance": self.model.noise_variance,
            "max_realization_difference": self.max_realization_difference,
        }


def run_unit_demo(
    output_dir: str | Path | None = None, n_samples: int = 4000, seed: int = 0, Ts: float = 1.0
) -> UnitDemoResult:
    """Simulate the demo boiler, identify an ARX model and validate it.

    The data are generated by the exact ARX form of the sampled boiler with
    white equation noise (so the true parameters are known), driven by two
    independent random binary signals; 60 % estimation, 40 % validation.

    Parameters
    ----------
    output_dir : str or Path, optional
        Folder (created if missing) for ``unit_demo.json`` (summary, model
        document, true parameters) and ``unit_demo.txt`` (parameter table);
        None writes nothing.
    n_samples : int
        Length of the record.
    seed : int
        Seed of the inputs and the noise; the result is reproducible.
    Ts : float
        Sample time, s.

    Returns
    -------
    UnitDemoResult
        The estimate, the true model and the validation figures.

    Notes
    -----
    Seed Sec. 2.7 boiler (:func:`boiler_unit`), identified by least-squares
    ARX (Ljung 1999, Sec. 7.3) with ``na = 2, nb = (2, 3), nk = (1, 0)``, the
    true structure; noise variance 0.25; inputs band-limited RBS (FF with
    amplitude 1, p with 0.1).

    Examples
    --------
    >>> result = run_unit_demo(n_samples=1000)
    >>> round(result.validation_fit_one_step, 1)
    94.0
    """
    rng = np.random.default_rng(seed)
    true = boiler_arx(Ts=Ts, noise_variance=0.25)
    u = idinput(n_samples, "rbs", band=(0.0, 0.2), n_channels=2, rng=rng) * np.array([1.0, 0.1])
    e = np.sqrt(true.noise_variance) * rng.standard_normal(n_samples)
    y = true.simulate(u, e=e)
    sys = boiler_unit().discretize(Ts)
    realization_gap = float(np.max(np.abs(sys.simulate(u)[:, 0] - true.simulate(u))))
    data = IOData(y, u, Ts=Ts, output_names=["SF"], input_names=["FF", "p"], name="boiler demo")
    estimation, validation = data.split(0.6)
    model = arx(estimation, (2, [2, 3], [1, 0])).model
    result = UnitDemoResult(
        model=model,
        true_model=true,
        validation_fit_simulation=model.compare(validation, horizon=None),
        validation_fit_one_step=model.compare(validation, horizon=1),
        max_realization_difference=realization_gap,
    )
    if output_dir is not None:
        out = Path(output_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "unit_demo.json").write_text(json.dumps({
            "summary": result.summary(),
            "model": model.to_dict(),
            "true_parameters": true.parameters.tolist(),
        }, indent=2))
        (out / "unit_demo.txt").write_text(result.table() + "\n")
    return result
