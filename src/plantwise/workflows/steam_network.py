"""The bundled demo plant: boiler houses feeding a main steam header (seed Sec. 2.7, extended).

Each house ``h<k>`` is the seed's boiler house: three parallel boilers
(:func:`plantwise.workflows.boiler_arx`, inputs FF, p; output SF) feeding a
house header. A pipe carries the house's steam to the main header; the main
header feeds the consumers, who draw more at higher pressure (SD_total =
SD + k_L p), which makes the plant strictly stable (DESIGN.md). With the
default five houses the plant has 26 submodels and 41 states.

Every unit is written in discrete time (Ts = 1 s) as an ARX model with white
equation noise, so the true values of what is identified are known:

* boiler: ZOH-sampled seed boiler, A(q) SF = B_FF(q) FF + B_p(q) p + e;
* house header: p(t+1) = p(t) + Ts/V_H (SF(t) - F(t)) + e(t), SF the sum of its boilers;
* pipe: F(t+1) = a F(t) + (1 - a) K_P (p_in(t) - p_out(t)) + e(t) (a first-order
  flow lag: the gain from p_out is minus the gain from p_in, the prior the
  plant description gives P4SID);
* main header: p(t+1) = p(t) + Ts/V_M (F(t) - SD_total(t)) + e(t).

The plant is defined by these sampled units and their connections (the
units are sampled, then connected; seed Sec. 2.1): the data it generates are
what the identified units, connected the same way, should reproduce.
:func:`simulate_network` draws the data; :func:`write_demo` writes the plant
description (topology with identification, reduction and detection
settings) and four data files: a step test, routine operation, a held-out
noise-free validation step test, and a later monitoring segment in which one
boiler's fuel line starts to leak.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Sequence
from typing import Any

import numpy as np

from plantwise.data import IOData
from plantwise.errors import DataError
from plantwise.models import ARX
from plantwise.plant import Plant
from plantwise.validation import check_rng
from plantwise.workflows.demo import boiler_arx

__all__ = ["NetworkSpec", "network_spec", "steam_network", "simulate_network", "demo_experiments", "write_demo",
           "FAULT_UNIT", "fault_unit", "closed_loop_network", "closed_loop_record"]

TS = 1.0
BOILERS_PER_HOUSE = 3
FAULT_UNIT = "h2_boiler3"
FAULT_SIZE = -1.0  # fuel lost by FAULT_UNIT (a leak after the flow meter), in step-test units
_NOISE_STD = {"boiler": 0.2, "header": 0.004, "pipe": 0.2, "main": 0.002}


@dataclass(frozen=True)
class NetworkSpec:
    """Physical parameters of the demo plant (deterministic from a seed).

    Attributes
    ----------
    houses : int
        Number of boiler houses ``h1``, ``h2``, ...
    boilers : dict of str to dict
        Boiler name ``h<k>_boiler<i>`` to its ``T`` (s), ``V`` and ``K``
        (:func:`boiler_unit`).
    header_volume : dict of str to float
        House name to its header volume V_H.
    pipe_gain, pipe_lag : dict of str to float
        House name to the steady flow per pressure difference K_P of its pipe
        to the main header, and the pipe's flow time constant (s).
    main_volume : float
        Volume V_M of the main header.
    consumer_gain : float
        k_L of the pressure-dependent consumer at the main header.
    noise_std : dict of str to float
        Equation-noise standard deviation per unit kind (``boiler``,
        ``header``, ``pipe``, ``main``).
    pipe_delay : dict of str to int
        House name to the transport delay of its pipe in samples (the flow answers the pressure
        difference that many samples late: ``nk = 1 + delay``); none by default.
    """

    houses: int
    boilers: dict[str, dict[str, float]]
    header_volume: dict[str, float]
    pipe_gain: dict[str, float]
    pipe_lag: dict[str, float]
    main_volume: float
    consumer_gain: float
    noise_std: dict[str, float]
    pipe_delay: dict[str, int] = field(default_factory=dict)


def network_spec(houses: int = 5, seed: int = 0, pipe_delay: int | tuple[int, int] = 0) -> NetworkSpec:
    """Draw the boilers' T, V, K around the seed's values and the houses' header and pipe sizes.

    Parameters
    ----------
    houses : int
        Number of boiler houses, three boilers each.
    seed : int or numpy.random.Generator
        Source of the draws; the same seed gives the same plant.
    pipe_delay : int or (int, int), default 0
        Transport delay of every pipe in samples, or a range ``(low, high)`` to draw each
        house's delay from (integers, ``high`` included), after the other draws.

    Returns
    -------
    NetworkSpec
        T uniform in [4, 14] s, V in [250, 750], K in [90, 160] per boiler (the
        seed's boilers have V = 300-700, K = 100-150); header volumes in
        [900, 1300], pipe gains in [250, 400], pipe lags in [2, 5] s per house;
        V_M = 3000, k_L = 300 up to ten houses, both growing in proportion to the houses beyond
        (the plant stays stable, largest pole modulus 0.991). Values are rounded as written to
        the description.

    Raises
    ------
    DataError
        ``houses`` is not a positive integer.

    Notes
    -----
    Seed Sec. 2.7 boilers, repeated over several houses (an extension of the
    seed's single boiler house).

    Examples
    --------
    >>> spec = network_spec(houses=2, seed=0)
    >>> len(spec.boilers), list(spec.header_volume)
    (6, ['h1', 'h2'])
    """
    if not isinstance(houses, (int, np.integer)) or houses < 1:
        raise DataError(f"houses must be a positive integer; got {houses!r}.")
    gen = check_rng(seed)
    boilers, volume, gain, lag = {}, {}, {}, {}
    for h in range(1, houses + 1):
        for b in range(1, BOILERS_PER_HOUSE + 1):
            boilers[f"h{h}_boiler{b}"] = {
                "T": float(np.round(gen.uniform(4.0, 14.0), 2)),
                "V": float(np.round(gen.uniform(250.0, 750.0), 0)),
                "K": float(np.round(gen.uniform(90.0, 160.0), 0)),
            }
        volume[f"h{h}"] = float(np.round(gen.uniform(900.0, 1300.0), 0))
        gain[f"h{h}"] = float(np.round(gen.uniform(250.0, 400.0), 0))
        lag[f"h{h}"] = float(np.round(gen.uniform(2.0, 5.0), 2))
    # Above ten houses the main header and its consumers grow with the plant: with V_M and k_L
    # fixed, the pipes' total conductance outgrows the header and the sampled plant turns
    # unstable (|z| = 1.04 at 14 houses, 1.12 at 20).
    size = max(1.0, houses / 10)
    if isinstance(pipe_delay, tuple):
        delays = {f"h{h}": int(gen.integers(pipe_delay[0], pipe_delay[1] + 1)) for h in range(1, houses + 1)}
    else:
        delays = {f"h{h}": int(pipe_delay) for h in range(1, houses + 1)} if pipe_delay else {}
    if any(d < 0 for d in delays.values()):
        raise DataError(f"pipe_delay must be samples >= 0; got {pipe_delay!r}.")
    return NetworkSpec(houses, boilers, volume, gain, lag, main_volume=float(np.round(3000.0 * size)),
                       consumer_gain=float(np.round(300.0 * size)), noise_std=dict(_NOISE_STD), pipe_delay=delays)


def fault_unit(spec: NetworkSpec) -> str:
    """The boiler that leaks in the monitoring data: :data:`FAULT_UNIT`, or the last boiler of a one-house plant.

    Parameters
    ----------
    spec : NetworkSpec
        The plant.

    Returns
    -------
    str
        A boiler name of ``spec``.
    """
    return FAULT_UNIT if FAULT_UNIT in spec.boilers else list(spec.boilers)[-1]


def _units(spec: NetworkSpec) -> dict[str, ARX]:
    """The true discrete units as ARX models with their equation-noise variance."""
    s2 = {kind: std**2 for kind, std in spec.noise_std.items()}
    units: dict[str, ARX] = {}
    for h in range(1, spec.houses + 1):
        house = f"h{h}"
        for b in range(1, BOILERS_PER_HOUSE + 1):
            name = f"{house}_boiler{b}"
            units[name] = boiler_arx(Ts=TS, noise_variance=s2["boiler"], **spec.boilers[name])
        k = TS / spec.header_volume[house]
        units[f"{house}_header"] = ARX(a=[1.0, -1.0], b=[[k], [-k]], nk=[1, 1], Ts=TS, noise_variance=s2["header"],
                                       input_names=["SF", "F"], output_names=["p"])
        a = float(np.exp(-TS / spec.pipe_lag[house]))
        g = (1.0 - a) * spec.pipe_gain[house]
        nk = 1 + int(spec.pipe_delay.get(house, 0))
        units[f"{house}_pipe"] = ARX(a=[1.0, -a], b=[[g], [-g]], nk=[nk, nk], Ts=TS, noise_variance=s2["pipe"],
                                     input_names=["p_in", "p_out"], output_names=["F"])
    k = TS / spec.main_volume
    units["main"] = ARX(a=[1.0, -1.0], b=[[k], [-k]], nk=[1, 1], Ts=TS, noise_variance=s2["main"],
                        input_names=["F", "SD"], output_names=["p"])
    return units


def _noise_std(spec: NetworkSpec, unit: str) -> float:
    """The equation-noise standard deviation of ``unit`` (by its kind: boiler, header, pipe, main)."""
    return spec.noise_std["boiler" if "boiler" in unit else unit.split("_")[-1]]


def _boiler_inputs(spec: NetworkSpec) -> list[str]:
    return [f"FF_{name.replace('_boiler', 'b')}" for name in spec.boilers]


def steam_network(spec: NetworkSpec | None = None, models: dict[str, Any] | None = None,
                  noise_inputs: bool = False) -> Plant:
    """The demo plant: inputs FF_h<k>b<i> (fuel of each boiler) and SD; an output per unit output.

    Parameters
    ----------
    spec : NetworkSpec, optional
        Default :func:`network_spec` ``()``.
    models : mapping, optional
        Submodel name -> model; default the true ARX units. Names absent from the
        mapping are declared without a model (to be identified).
    noise_inputs : bool
        Realize every unit with its equation noise as an extra input ``e``,
        connected to an external input ``e_<unit>`` (for simulation).

    Returns
    -------
    Plant
        Discrete time (Ts = 1 s). Units ``h<k>_boiler<i>``, ``h<k>_header``,
        ``h<k>_pipe`` per house and ``main``; external inputs the fuel of each
        boiler ``FF_h<k>b<i>`` and the demand ``SD``; one external output
        ``<unit>_<output>`` per unit.

    Notes
    -----
    Seed Sec. 2.7 (parallel boilers on a header, extended to several houses
    and a main header), connected by signal names as in seed Sec. 2.1. The
    consumer ``SD + k_L p`` makes the plant strictly stable.

    Examples
    --------
    >>> plant = steam_network(network_spec(houses=1))
    >>> len(plant.submodels), plant.global_model().n_states
    (6, 9)
    >>> plant.inputs
    ('FF_h1b1', 'FF_h1b2', 'FF_h1b3', 'SD')
    """
    spec = network_spec() if spec is None else spec
    true = _units(spec)
    models = true if models is None else models
    plant = Plant("steam network", Ts=TS)
    fuels = _boiler_inputs(spec)
    plant.add_input(*fuels, "SD")
    for name, unit in true.items():
        model = models.get(name)
        if noise_inputs:
            plant.add_submodel(name, unit.to_statespace(noise=True))
            plant.add_input(f"e_{name}")
            plant.connect(f"{name}.e", f"e_{name}")
        elif model is None:
            plant.declare_submodel(name, list(unit.input_names), list(unit.output_names))
        else:
            plant.add_submodel(name, model)
    for fuel, boiler in zip(fuels, spec.boilers):
        house = boiler.split("_")[0]
        plant.connect(f"{boiler}.FF", fuel)
        plant.connect(f"{boiler}.p", f"{house}_header.p")
    for h in range(1, spec.houses + 1):
        house = f"h{h}"
        plant.connect(f"{house}_header.SF", f"sum({house}_boiler*.SF)")
        plant.connect(f"{house}_header.F", f"{house}_pipe.F")
        plant.connect(f"{house}_pipe.p_in", f"{house}_header.p")
        plant.connect(f"{house}_pipe.p_out", "main.p")
    plant.connect("main.F", "sum(h*_pipe.F)")
    plant.connect("main.SD", {"SD": 1.0, "main.p": spec.consumer_gain})
    for name, unit in true.items():
        plant.add_output(f"{name}_{unit.output_names[0]}", f"{name}.{unit.output_names[0]}")
    return plant


def _steps(n: int, level: float, hold: tuple[int, int], gen: np.random.Generator) -> np.ndarray:
    """Steps between random levels in [-level, level], each held a random number of samples."""
    out = np.empty(n)
    t = 0
    while t < n:
        k = int(gen.integers(*hold))
        out[t:t + k] = gen.uniform(-level, level)
        t += k
    return out


def _routine(n: int, level: float, gen: np.random.Generator) -> np.ndarray:
    """Slow operating variation: white noise through a first-order filter of time constant 60 s."""
    a = np.exp(-TS / 60.0)
    e = gen.standard_normal(n) * level * np.sqrt(1 - a**2)
    out = np.empty(n)
    acc = 0.0
    for t in range(n):
        acc = a * acc + e[t]
        out[t] = acc
    return out


def simulate_network(spec: NetworkSpec, inputs: np.ndarray, noise: bool = True, seed: int = 0,
                     fault_start: int | None = None, name: str | None = None) -> IOData:
    """Simulate the plant; returns every external input and unit output as IOData.

    Parameters
    ----------
    spec : NetworkSpec
        The plant (:func:`network_spec`).
    inputs : ndarray, shape (N, n_boilers + 1)
        Commanded fuel of each boiler, then the demand SD.
    noise : bool
        Equation noise in every unit (False: the noise-free response).
    seed : int or numpy.random.Generator
        Source of the equation noise.
    fault_start : int, optional
        From this sample the fuel reaching :func:`fault_unit` (:data:`FAULT_UNIT`) is the commanded
        (recorded) fuel plus :data:`FAULT_SIZE` (a leak after the flow meter).
    name : str, optional
        Name of the returned experiment.

    Returns
    -------
    IOData
        Inputs: the commanded (recorded) fuels and SD; outputs: every unit
        output as ``unit.signal``; Ts = 1 s. Starts from rest.

    Raises
    ------
    DataError
        ``inputs`` has the wrong number of columns, or a channel is constant.

    Notes
    -----
    Seed Sec. 2.1: the sampled units are connected (with their noise as extra
    inputs) and the plant-wide model is simulated.

    Examples
    --------
    >>> import numpy as np
    >>> spec = network_spec(houses=1)
    >>> data = simulate_network(spec, np.random.default_rng(0).standard_normal((50, 4)))
    >>> data.n_samples, data.output_names[-2:]
    (50, ('h1_pipe.F', 'main.p'))
    """
    plant = steam_network(spec, noise_inputs=True)
    model = plant.global_model(sparse=False)
    n = inputs.shape[0]
    fuels = _boiler_inputs(spec)
    if inputs.shape[1] != len(fuels) + 1:
        raise DataError(f"inputs must have {len(fuels) + 1} columns (fuel of each boiler, then SD); "
                        f"got {inputs.shape[1]}.")
    gen = check_rng(seed)
    w = np.zeros((n, len(plant.inputs)))
    index = {s: k for k, s in enumerate(plant.inputs)}
    actual = inputs.copy()
    if fault_start is not None:
        col = list(spec.boilers).index(fault_unit(spec))
        actual[fault_start:, col] += FAULT_SIZE
    for k, s in enumerate([*fuels, "SD"]):
        w[:, index[s]] = actual[:, k]
    if noise:
        for unit in plant.submodels:
            w[:, index[f"e_{unit}"]] = _noise_std(spec, unit) * gen.standard_normal(n)
    y = model.simulate(w)
    outputs = [plant.outputs[o][0].source for o in plant.outputs]
    return IOData(y, inputs, Ts=TS, output_names=outputs, input_names=[*fuels, "SD"], name=name)


# PI control of each house header's pressure by its boilers' fuel, read one sample late: with
# these gains the closed loop's largest pole modulus is 0.992 at five houses (the plant's own 0.991).
PRESSURE_GAIN = 2.0
PRESSURE_INTEGRAL = 0.1


def closed_loop_network(spec: NetworkSpec, gain: float = PRESSURE_GAIN,
                        integral: float = PRESSURE_INTEGRAL) -> tuple[Any, list[str], list[str]]:
    """The plant with a PI controller on each house header's pressure, as one LTI system.

    Every boiler of house h gets the fuel ``g (r_h - p_h(t-1)) + k_i I_h`` with
    ``I_h(t+1) = I_h(t) + r_h(t) - p_h(t-1)``: the pressure is read one sample late, so
    the loop has no algebraic part.

    Parameters
    ----------
    spec : NetworkSpec
        The plant.
    gain, integral : float
        Proportional gain g and integral gain k_i (per sample).

    Returns
    -------
    system : StateSpace
        States ``[x, p(t-1) per house, I per house]``; inputs ``[r per house, SD, e per unit]``;
        outputs every unit output, then every boiler's fuel.
    outputs : list of str
        The unit outputs ``unit.signal`` in the system's order.
    noise : list of str
        The units whose equation noise are the last inputs, in order.
    """
    from plantwise.models import StateSpace

    plant = steam_network(spec, noise_inputs=True)
    G = plant.global_model(sparse=False)
    A, B, C, D = (np.asarray(M) for M in (G.A, G.B, G.C, G.D))
    n, width = B.shape
    inputs = list(plant.inputs)
    outputs = [plant.outputs[o][0].source for o in plant.outputs]
    fuels = _boiler_inputs(spec)
    houses = [f"h{h}" for h in range(1, spec.houses + 1)]
    H, nf = len(houses), len(fuels)
    S = np.zeros((nf, H))
    for j, boiler in enumerate(spec.boilers):
        S[j, houses.index(boiler.split("_")[0])] = 1.0
    pressure = [outputs.index(f"{h}_header.p") for h in houses]
    noise = [s[2:] for s in inputs if s.startswith("e_")]
    exogenous = 1 + len(noise)
    fuel_z = np.hstack([np.zeros((nf, n)), -gain * S, integral * S])
    fuel_v = np.hstack([gain * S, np.zeros((nf, exogenous))])
    to_fuel = np.zeros((width, nf))
    to_fuel[[inputs.index(f) for f in fuels], range(nf)] = 1.0
    to_rest = np.zeros((width, exogenous))
    to_rest[inputs.index("SD"), 0] = 1.0
    for k, unit in enumerate(noise):
        to_rest[inputs.index(f"e_{unit}"), 1 + k] = 1.0
    Wz = to_fuel @ fuel_z
    Wv = to_fuel @ fuel_v + np.hstack([np.zeros((width, H)), to_rest])
    X = np.hstack([np.eye(n), np.zeros((n, 2 * H))])
    Cy, Dy = C @ X + D @ Wz, D @ Wv
    integrator = np.hstack([np.zeros((H, n)), -np.eye(H), np.eye(H)])
    F = np.vstack([A @ X + B @ Wz, Cy[pressure], integrator])
    Gm = np.vstack([B @ Wv, Dy[pressure], np.hstack([np.eye(H), np.zeros((H, exogenous))])])
    return StateSpace(F, Gm, np.vstack([Cy, fuel_z]), np.vstack([Dy, fuel_v]), Ts=TS), outputs, noise


def closed_loop_record(spec: NetworkSpec, n_samples: int, seed: int = 0, name: str = "closed_loop",
                       noise: bool = True, quiet: Sequence[tuple[int, int]] = ()) -> IOData:
    """Routine operation under pressure control: set-point changes and demand variation only.

    The house pressures follow set points that step between random levels in [-0.5, 0.5]
    held 100-400 s (:func:`closed_loop_network`); the demand SD varies slowly (the routine
    variation of :func:`demo_experiments`); every unit has its equation noise.

    Parameters
    ----------
    spec : NetworkSpec
        The plant.
    n_samples : int
        Length of the record.
    seed : int or numpy.random.Generator
        Source of the set points, the demand and the noise.
    name : str
        Name of the experiment.
    noise : bool
        Equation noise in every unit (False: the noise-free closed loop).
    quiet : sequence of (start, stop)
        Sample ranges in which nobody moves anything: the set points hold their value and the
        demand stays within a thousandth of its variation (the controllers still answer the noise).

    Returns
    -------
    IOData
        As :func:`simulate_network`: inputs the recorded fuels (the controllers' output) and SD;
        outputs every unit output. Starts from rest.
    """
    system, outputs, units = closed_loop_network(spec)
    gen = check_rng(seed)
    r = np.column_stack([_steps(n_samples, 0.5, (100, 400), gen) for _ in range(spec.houses)])
    sd = _routine(n_samples, 10.0, gen)
    for start, stop in quiet:
        r[start:stop] = r[start]
        sd[start:stop] = sd[start] + 1e-3 * (sd[start:stop] - sd[start])
    e = np.column_stack([_noise_std(spec, unit) * gen.standard_normal(n_samples) for unit in units]) * float(noise)
    z = system.simulate(np.column_stack([r, sd, e]))
    y, fuel = z[:, :len(outputs)], z[:, len(outputs):]
    return IOData(y, np.column_stack([fuel, sd]), Ts=TS, output_names=outputs,
                  input_names=[*_boiler_inputs(spec), "SD"], name=name)


def demo_experiments(spec: NetworkSpec, seed: int = 0, n_samples: int = 3000) -> dict[str, IOData]:
    """Step test, routine operation, noise-free validation step test and a monitoring segment with a fault.

    The step test moves every boiler's fuel and the demand in steps held 20-120 s;
    routine operation varies them slowly and little; the monitoring segment is
    routine operation in which :data:`FAULT_UNIT` loses fuel (:data:`FAULT_SIZE`) halfway.

    Parameters
    ----------
    spec : NetworkSpec
        The plant.
    seed : int or numpy.random.Generator
        Source of the inputs and the noise.
    n_samples : int
        Length of the step test, routine and monitoring records (the
        validation record has half).

    Returns
    -------
    dict of str to IOData
        ``step_test``, ``routine``, ``validation`` (noise-free) and ``monitoring``.
    """
    gen = check_rng(seed)
    m = len(spec.boilers)

    def step_inputs(n: int) -> np.ndarray:
        return np.column_stack([_steps(n, 1.0, (20, 120), gen) for _ in range(m)] + [_steps(n, 20.0, (40, 200), gen)])

    def routine_inputs(n: int) -> np.ndarray:
        return np.column_stack([0.5 + _routine(n, 0.3, gen) for _ in range(m)] + [_routine(n, 10.0, gen)])

    seeds = gen.integers(0, 2**32, size=4)
    half = n_samples // 2
    return {
        "step_test": simulate_network(spec, step_inputs(n_samples), seed=int(seeds[0]), name="step_test"),
        "routine": simulate_network(spec, routine_inputs(n_samples), seed=int(seeds[1]), name="routine"),
        "validation": simulate_network(spec, step_inputs(half), noise=False, name="validation"),
        "monitoring": simulate_network(spec, routine_inputs(n_samples), seed=int(seeds[3]), fault_start=half,
                                       name="monitoring"),
    }


_OPEN_LOOP_IDENTIFICATION = '''
[identification."h*_boiler*"]
method = "arx"
na = 2
nb = [2, 3]
nk = [1, 0]

[identification."h*_header"]
method = "arx"
na = 1
nb = [1, 1]
nk = [1, 1]

[identification."h*_pipe"]
method = "p4sid"
order = 1
future = 10
priors = [
    {kind = "GainRatio", output = "F", numerator = "p_out", denominator = "p_in", ratio = -1.0},
    {kind = "NoFeedthrough"},
]

[identification."h1_boiler*"]     # later entries override earlier patterns
method = "subspace"
order = 2
horizon = 10

[identification.main]
method = "arx"
na = 1
nb = [1, 1]
nk = [1, 1]
'''

_CLOSED_LOOP_IDENTIFICATION = '''
# closed-loop data: every unit by SSARX, consistent under feedback (plantwise.identify.ssarx)
[identification."h*_boiler*"]
method = "ssarx"
structure = 2
horizon = 10
feedthrough = true               # the boilers' p input acts within the sample (nk = 0)

[identification."h*_header"]
method = "ssarx"
structure = 1
horizon = 10
feedthrough = false

[identification."h*_pipe"]
method = "ssarx"
structure = 1
horizon = 10
feedthrough = false

[identification.main]
method = "ssarx"
structure = 1
horizon = 10
feedthrough = false
'''


_HISTORIAN_IDENTIFICATION = _CLOSED_LOOP_IDENTIFICATION.replace(
    "# closed-loop data: every unit by SSARX, consistent under feedback (plantwise.identify.ssarx)",
    "# historian data: the feedback test of each unit's data chooses SSARX (feedback) or MOESP",
).replace('method = "ssarx"\nstructure', 'method = "auto"\norder').replace(
    '[identification."h*_pipe"]\nmethod = "auto"\norder = 1\nhorizon = 10\nfeedthrough = false\n',
    '[identification."h*_pipe"]\nmethod = "auto"\norder = 1\nhorizon = 10\nfeedthrough = false\n'
    'delay = "estimate"               # the pipes\' transport delay, found from the data (nk - 1)\nmax_delay = 5\n')

HISTORIAN_PIPE_DELAY = 1
"""Transport delay (samples) of the pipes in the historian demo of up to 5 houses (the PI pressure
loops of larger plants do not tolerate it: the closed loop's pole radius is 1.09 at 10 houses)."""

_HISTORIAN_DATA = '''
[data]                           # the estimation file is a historian export (plantwise.data.read_historian)
fill_gaps = 0                    # every gap splits the record
min_samples = 200
exclude = ["frozen", "saturation", "outlier", "quiet"]
margin = 20
'''


def _settings_text(spec: NetworkSpec, closed_loop: bool = False, historian: bool = False) -> str:
    groups = "\n".join(f'h{h} = "h{h}_boiler*"' for h in range(1, spec.houses + 1))
    identification = (_HISTORIAN_IDENTIFICATION + _HISTORIAN_DATA if historian else
                      _CLOSED_LOOP_IDENTIFICATION if closed_loop else _OPEN_LOOP_IDENTIFICATION)
    calibration = "closed_loop" if closed_loop and not historian else "routine" if not historian else None
    calibration = "" if calibration is None else f'calibration = "{calibration}"'
    return f'''
# ---- workflow settings (plantwise.workflows.settings) ----{identification}
[reduction]
outputs = ["h*_header_p", "h*_pipe_F", "main_p"]
order = 2
method = "truncate"
configurations = "all"

[reduction.groups]
{groups}

[detection]
false_alarm_rate = 1e-4
sensor_std = 0.01
{calibration}

[uncertainty]
draws = 200
'''


def write_demo(folder: str | Path, houses: int = 5, seed: int = 0, n_samples: int = 3000,
               fmt: str = "csv", closed_loop: bool = False, historian: bool = False) -> dict[str, Path]:
    """Write the demo plant's description and data files into ``folder``.

    Returns the paths by role: ``plant`` (the TOML description, submodels declared
    for identification), ``step_test`` and ``routine`` (estimation experiments),
    ``validation`` (noise-free, held out) and ``monitoring`` (fault in
    :data:`FAULT_UNIT` from the middle on). Deterministic in ``seed``.

    Parameters
    ----------
    folder : str or Path
        Destination, created if missing; files there of the same names are replaced.
    houses : int
        Number of boiler houses (:func:`network_spec`).
    seed : int
        Seed of the plant parameters, inputs and noise.
    n_samples : int
        Samples per experiment (:func:`demo_experiments`).
    fmt : {"csv", "parquet"}
        Format of the data files.
    closed_loop : bool
        Estimate from one record of routine operation under pressure control instead
        (:func:`closed_loop_record`, ``10 n_samples`` samples: routine data are long), with every
        unit identified by SSARX; the step test and routine files are not written.
    historian : bool
        Estimate from a historian export instead: ``historian.parquet``, ``10 n_samples`` seconds
        of routine closed-loop operation with gaps, off-line sensors, a frozen sensor, outliers, a
        saturated valve and quiet stretches (:func:`plantwise.workflows.historian_demo.historian_record`,
        at least 20,000), read through a ``[data]`` table, every unit ``method = "auto"``. The pipes
        then have a transport delay of :data:`HISTORIAN_PIPE_DELAY` samples (up to 5 houses), which
        their identification estimates (``delay = "estimate"``).

    Returns
    -------
    dict of str to Path
        ``plant`` (``plant.toml``, with ``plant.npz`` beside it), then
        ``step_test`` and ``routine`` (or ``closed_loop``), ``validation`` and ``monitoring``.

    Raises
    ------
    DataError
        ``fmt`` is not one of the above, or ``houses`` is not a positive integer.

    Notes
    -----
    Seed Sec. 2.7 plant extended to several houses; the description carries
    the workflow settings (:mod:`plantwise.workflows.settings`) that
    :func:`run_workflow` reads.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = write_demo(tmp, houses=1, n_samples=200)
    ...     print([p.name for p in paths.values()])
    ['plant.toml', 'step_test.csv', 'routine.csv', 'validation.csv', 'monitoring.csv']
    """
    from plantwise.plant import write_plant

    if fmt not in ("csv", "parquet"):
        raise DataError(f"fmt must be 'csv' or 'parquet'; got {fmt!r}.")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    spec = network_spec(houses, seed, pipe_delay=HISTORIAN_PIPE_DELAY if historian and houses <= 5 else 0)
    plant = steam_network(spec, models={})
    topology, _ = write_plant(plant, out / "plant.toml")
    topology.write_text(topology.read_text(encoding="utf-8") + _settings_text(spec, closed_loop, historian),
                        encoding="utf-8")
    paths = {"plant": topology}
    experiments = demo_experiments(spec, seed, n_samples)
    if historian:
        from plantwise.workflows.historian_demo import historian_record

        del experiments["step_test"], experiments["routine"]
        export, _, _ = historian_record(spec, max(10 * n_samples, 20_000), seed=seed + 1)
        paths["historian"] = out / "historian.parquet"
        export.to_parquet(paths["historian"])
    elif closed_loop:
        del experiments["step_test"], experiments["routine"]
        experiments = {"closed_loop": closed_loop_record(spec, 10 * n_samples, seed=seed + 1), **experiments}
    for role, data in experiments.items():
        path = out / f"{role}.{fmt}"
        (data.to_csv if fmt == "csv" else data.to_parquet)(path)
        paths[role] = path
    return paths
