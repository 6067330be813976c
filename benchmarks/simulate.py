"""Time discrete-time simulation: plantwise vs scipy.signal.dlsim vs control.forced_response.

One random stable system (20 states, 5 inputs, 3 outputs, seed 0) and one
random input of N samples (N = 10^6, or 10^5 with ``--quick``) go through all
three simulators. Each timing is the best of a few repeats. plantwise is
warmed up on a short input first, so its one-off numba compilation (or loading
of the cached machine code) is excluded from the timing and reported
separately. The outputs are compared (max absolute difference).

Writes ``<output>/simulate.json`` (``simulate_quick.json`` with ``--quick``) and a bar chart
under ``<output>/simulate/``.

Last line printed: one JSON object with ``n``, ``plantwise_s``, ``scipy_dlsim_s``, ``control_s``,
``speedup_vs_dlsim``, ``speedup_vs_control`` and ``max_abs_diff``.

Usage::

    python benchmarks/simulate.py --quick
    python benchmarks/simulate.py --output benchmarks/results
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy
import scipy.signal as signal

from plantwise.models import StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

N_STATES, N_INPUTS, N_OUTPUTS = 20, 5, 3
SPECTRAL_RADIUS = 0.95


def random_stable_system(rng: np.random.Generator) -> StateSpace:
    """Gaussian A scaled to spectral radius 0.95; Gaussian B, C, D."""
    A = rng.standard_normal((N_STATES, N_STATES))
    A *= SPECTRAL_RADIUS / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((N_STATES, N_INPUTS))
    C = rng.standard_normal((N_OUTPUTS, N_STATES))
    D = rng.standard_normal((N_OUTPUTS, N_INPUTS))
    return StateSpace(A, B, C, D, Ts=1.0, name="bench")


def best_time(run: Callable[[], np.ndarray], repeats: int) -> tuple[float, np.ndarray]:
    """Best wall time of ``repeats`` calls, and the output of the last one."""
    best = float("inf")
    out = None
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - start)
    return best, out


def time_figure(result: dict, folder: Path) -> Path:
    """Bar chart of the three timings (log scale) in ``folder``."""
    plt = pyplot()

    labels = ["plantwise", "scipy dlsim", "control"]
    times = [result["plantwise_s"], result["scipy_dlsim_s"], result["control_s"]]
    pairs = [(lab, t) for lab, t in zip(labels, times) if t is not None]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.bar([p[0] for p in pairs], [p[1] for p in pairs], color=["tab:green", "tab:blue", "tab:orange"][: len(pairs)])
    ax.set_yscale("log")
    ax.set_ylabel("wall time (s), best of repeats")
    ax.set_title(f"simulate {N_STATES} states, {N_INPUTS} inputs, N = {result['n']:,}")
    fig.tight_layout()
    return save_figure(fig, folder / f"simulate_n{result['n']}.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="N = 10^5 instead of 10^6")
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats (best is kept)")
    args = parser.parse_args(argv)

    n = 10**5 if args.quick else 10**6
    rng = np.random.default_rng(0)
    model = random_stable_system(rng)
    u = rng.standard_normal((n, N_INPUTS))

    start = time.perf_counter()
    model.simulate(u[:100])
    warmup_s = time.perf_counter() - start

    plantwise_s, y_pw = best_time(lambda: model.simulate(u), args.repeats)
    scipy_sys = model.to_scipy()
    dlsim_s, y_dlsim = best_time(lambda: signal.dlsim(scipy_sys, u)[1], args.repeats)

    try:
        import control
    except ImportError:
        control = None
    if control is not None:
        control_sys = model.to_control()
        t = np.arange(n) * model.Ts
        control_s, y_control = best_time(
            lambda: np.asarray(control.forced_response(control_sys, t, u.T).outputs).T,
            args.repeats,
        )
        diff_control = float(np.max(np.abs(y_pw - y_control)))
    else:
        control_s, diff_control = None, None

    diff_dlsim = float(np.max(np.abs(y_pw - y_dlsim)))
    result = {
        "n": n,
        "plantwise_s": plantwise_s,
        "scipy_dlsim_s": dlsim_s,
        "control_s": control_s,
        "speedup_vs_dlsim": dlsim_s / plantwise_s,
        "speedup_vs_control": None if control_s is None else control_s / plantwise_s,
        "max_abs_diff": max(diff_dlsim, diff_control or 0.0),
    }
    record = {
        **result,
        "max_abs_diff_vs_dlsim": diff_dlsim,
        "max_abs_diff_vs_control": diff_control,
        "max_abs_output": float(np.max(np.abs(y_dlsim))),
        "system": {
            "n_states": N_STATES,
            "n_inputs": N_INPUTS,
            "n_outputs": N_OUTPUTS,
            "spectral_radius": SPECTRAL_RADIUS,
            "seed": 0,
        },
        "repeats": args.repeats,
        "timing": "best of repeats, wall clock (time.perf_counter)",
        "plantwise_warmup_s": warmup_s,
        "note": "plantwise numba compile/cache load excluded by a warm-up call on 100 samples",
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "control": None if control is None else control.__version__,
        },
        "machine": platform.platform(),
    }

    path = args.output / ("simulate_quick.json" if args.quick else "simulate.json")
    path.write_text(json.dumps(record, indent=2) + "\n")
    figure = time_figure(result, args.output / "simulate")

    def fmt(seconds: float | None) -> str:
        return "   n/a" if seconds is None else f"{seconds:8.4f} s"

    print(f"simulate: {N_STATES} states, {N_INPUTS} inputs, {N_OUTPUTS} outputs, N = {n}")
    print(f"  plantwise (numba)        {fmt(plantwise_s)}   "
          f"(warm-up incl. compile {warmup_s:.2f} s, excluded)")
    print(f"  scipy.signal.dlsim       {fmt(dlsim_s)}   x{dlsim_s / plantwise_s:.1f}")
    if control_s is not None:
        print(f"  control.forced_response  {fmt(control_s)}   x{control_s / plantwise_s:.1f}")
    print(f"  max |y_plantwise - y_ref| = {result['max_abs_diff']:.3g} "
          f"(max |y| = {record['max_abs_output']:.3g})")
    print(f"  wrote {path} and {figure}")
    print_headline(result)
    return result


if __name__ == "__main__":
    main()
