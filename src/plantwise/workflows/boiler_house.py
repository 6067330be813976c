"""The seed's boiler house: three parallel boilers feeding one header (seed Sec. 2.7).

Boiler i (inputs FF, p; output SF) is :func:`plantwise.workflows.boiler_unit`
with the seed's V = (300, 500, 700), K = (100, 130, 150), Ks = 10 and, since the
seed gives none, T = (5, 8, 12) s. The header integrates the steam balance,
dp/dt = (SF - SD_total) / V_H with V_H = 100.

As printed the plant integrates (the total steam inventory changes by generation
minus demand, a pole at s = 0). A consumer that draws more at higher pressure,
SD_total = SD + k_L p, makes it strictly stable; ``consumer_gain`` is k_L
(100 by default, 0 for the seed's integrating plant). See DESIGN.md.
"""

from __future__ import annotations

from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.workflows.demo import boiler_unit

__all__ = ["BOILERS", "header_unit", "boiler_house"]

BOILERS = {
    "boiler1": {"T": 5.0, "V": 300.0, "K": 100.0},
    "boiler2": {"T": 8.0, "V": 500.0, "K": 130.0},
    "boiler3": {"T": 12.0, "V": 700.0, "K": 150.0},
}


def header_unit(V_H: float = 100.0) -> StateSpace:
    """Continuous header of seed Sec. 2.7: inputs SF (inflow), SD (demand); output p.

    ``dp/dt = (SF - SD) / V_H``: the header integrates its steam balance.

    Parameters
    ----------
    V_H : float
        Header volume (steam inventory per unit pressure), the seed's 100 by default.

    Returns
    -------
    StateSpace
        Continuous time (``Ts=None``), one state ``pressure``, inputs
        ``("SF", "SD")``, output ``("p",)``, pole at s = 0.

    Notes
    -----
    Seed Sec. 2.7, "Example - Parallel Boilers" (header model).

    Examples
    --------
    >>> header_unit().B
    array([[ 0.01, -0.01]])
    """
    return StateSpace(
        [[0.0]], [[1.0 / V_H, -1.0 / V_H]], [[1.0]], [[0.0, 0.0]], Ts=None,
        input_names=["SF", "SD"], output_names=["p"], state_names=["pressure"],
    )


def boiler_house(Ts: float | None = None, consumer_gain: float = 100.0, Ks: float = 10.0) -> Plant:
    """The boiler house as a :class:`Plant` with inputs FF, SD and outputs p, SF.

    Parameters
    ----------
    Ts : float, optional
        Sample time; None keeps the continuous-time models, a number samples
        each submodel exactly (ZOH) before connecting them. Sampling the units
        separately is not sampling the plant: above Ts = 0.25 s the sampled
        loop through the boilers' pressure feedthrough is unstable (pole modulus
        1.50 at 0.5 s, 3.98 at 1 s; 0.988 at 0.25 s). For dynamics, use Ts <= 0.25 s
        or sample the continuous global model (``boiler_house().global_model().discretize(Ts)``).
    consumer_gain : float
        k_L of the pressure-dependent consumer; 0 gives the integrating plant.
    Ks : float
        Steam per unit fuel.

    Returns
    -------
    Plant
        Units ``boiler1``-``boiler3`` (:data:`BOILERS`, :func:`boiler_unit`)
        and ``header`` (:func:`header_unit`); every boiler reads the common
        fuel FF and the header pressure, the header reads the sum of the
        boilers' SF and ``SD + k_L p``. Seven states.

    Notes
    -----
    Seed Sec. 2.7 (parallel boilers feeding a header) assembled as in seed
    Sec. 2.1. T = (5, 8, 12) s is a choice, the seed gives none (DESIGN.md).

    Examples
    --------
    >>> plant = boiler_house()
    >>> plant.global_model().n_states, plant.global_model().is_stable()
    (7, True)
    >>> boiler_house(consumer_gain=0).global_model().is_stable()  # the seed's integrating plant
    False
    """
    plant = Plant("boiler house", Ts=Ts)
    plant.add_input("FF", "SD")
    units = {name: boiler_unit(Ks=Ks, **p) for name, p in BOILERS.items()}
    units["header"] = header_unit()
    for name, model in units.items():
        plant.add_submodel(name, model if Ts is None else model.discretize(Ts))
    for name in BOILERS:
        plant.connect(f"{name}.FF", "FF")
        plant.connect(f"{name}.p", "header.p")
    plant.connect("header.SF", "sum(boiler*.SF)")
    plant.connect("header.SD", "SD" if consumer_gain == 0 else {"SD": 1.0, "header.p": float(consumer_gain)})
    plant.add_output("p", "header.p")
    plant.add_output("SF", "sum(boiler*.SF)")
    return plant
