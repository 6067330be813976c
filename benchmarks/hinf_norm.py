"""H-infinity norm by level sets (plantwise.linalg.norms.hinf_norm) against SLICOT and a grid.

Two measurements (issue 20, item 1):

1. Accuracy and time against SLICOT's ``AB13DD`` (through slycot 0.7.1, ``equil="N"``, its
   default tol 1e-10): 200 random strictly stable systems, half continuous, half discrete time
   (``--quick``: 40), n ~ U{1..200} states and m, p ~ U{1..50} inputs and outputs (``--quick``:
   up to 60 states, 15 channels). Half are "dense": a Gaussian A shifted (continuous) or scaled
   (discrete) to a stability margin U(0.02, 1) / U(1.02, 1.5); half are "modal": poles
   ``-zeta w +- j w sqrt(1 - zeta^2)`` with w log-uniform in [1e-2, 1e1] rad/s and
   zeta log-uniform in [1e-2, 1] (a third of the modes real), in random orthogonal coordinates,
   sampled with Ts = 0.1 s for discrete time. D is Gaussian for half of the systems, else zero.
   Reported: the largest relative difference of the norms (``hinf_max_rel_diff_vs_slycot``), the
   median of time(plantwise) / time(slycot) per system (``time_ratio_vs_slycot_median``) and the
   total times.

2. Speed and accuracy against the 2,000-point frequency grid that
   ``plantwise.reduce.hinf_norm`` used before (the coarse log grid of 2,000 points from a
   hundredth of the slowest to a hundred times the fastest pole magnitude, and 200 points
   between the neighbours of its peak, evaluated by ``StateSpace.freqresp``; reproduced in
   :func:`legacy_grid`), on error systems ``G - G_r`` of the size of the 10-house demo: a modal
   continuous-time plant of 128 states minus a modal "reduced" model of 30 states, 158 states,
   31 inputs, 51 outputs; 6 systems (``--quick``: 2). Reported: time(grid) / time(level set)
   (``hinf_speedup_vs_grid``, the median) and how far the grid stays below the exact norm
   (``grid_max_rel_underestimate``).

Times are wall clock, BLAS single-threaded, best of ``--repeats`` (default 1) runs per system
and method; the machine's load average is recorded (other jobs inflate the times).

Writes ``<output>/hinf_norm.json`` (``hinf_norm_quick.json`` with ``--quick``) with every
system's figures.

Last line printed: one JSON object with ``hinf_max_rel_diff_vs_slycot``,
``time_ratio_vs_slycot_median``, ``levelset_total_s``, ``slycot_total_s``, ``systems``,
``hinf_speedup_vs_grid``, ``grid_max_rel_underestimate`` and ``total_s``.

Usage::

    python benchmarks/hinf_norm.py --quick      # 40 systems up to 60 states, 2 grid systems (< 1 min)
    python benchmarks/hinf_norm.py              # 200 systems up to 200 states, 6 grid systems
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import os
import platform
import time

import numpy as np
import scipy.linalg as la
import slycot

from plantwise.linalg.norms import hinf_norm
from plantwise.models import StateSpace
from plantwise.reduce import hinf_norm as model_hinf_norm
from plantwise.scripting import ScriptParser, print_headline

SEED = 20
TS = 0.1


def modal_matrix(rng: np.random.Generator, n: int) -> np.ndarray:
    """A real block-diagonal A with spread, moderately damped poles, in random orthogonal coordinates."""
    blocks, k = [], 0
    while k < n:
        w = 10 ** rng.uniform(-2, 1)
        if n - k >= 2 and rng.random() < 2 / 3:
            zeta = 10 ** rng.uniform(-2, 0)
            re, im = -zeta * w, w * np.sqrt(1 - zeta**2)
            blocks.append(np.array([[re, im], [-im, re]]))
            k += 2
        else:
            blocks.append(np.array([[-w]]))
            k += 1
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return U @ la.block_diag(*blocks) @ U.T


def random_system(rng: np.random.Generator, n: int, m: int, p: int, discrete: bool, kind: str):
    """(A, B, C, D) of a random strictly stable system (see the module docstring)."""
    if kind == "modal":
        A = modal_matrix(rng, n)
        if discrete:
            A = la.expm(A * TS)
    else:
        A = rng.standard_normal((n, n))
        if discrete:
            A /= np.max(np.abs(la.eigvals(A))) * rng.uniform(1.02, 1.5)
        else:
            A -= (np.max(la.eigvals(A).real) + rng.uniform(0.02, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if rng.random() < 0.5 else np.zeros((p, m))
    return A, B, C, D


def best_time(run, repeats: int):
    best, value = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = run()
        best = min(best, time.perf_counter() - start)
    return best, value


def against_slycot(rng: np.random.Generator, count: int, max_states: int, max_channels: int, repeats: int
                   ) -> list[dict]:
    rows = []
    for i in range(count):
        discrete, kind = bool(i % 2), ("dense", "modal")[(i // 2) % 2]
        n = int(rng.integers(1, max_states + 1))
        m, p = (int(rng.integers(1, max_channels + 1)) for _ in range(2))
        A, B, C, D = random_system(rng, n, m, p, discrete, kind)
        t_ours, (ours, peak) = best_time(lambda: hinf_norm(A, B, C, D, discrete=discrete), repeats)
        t_ref, (ref, ref_peak) = best_time(
            lambda: slycot.ab13dd("D" if discrete else "C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D), repeats)
        rows.append({"discrete": discrete, "kind": kind, "n": n, "m": m, "p": p, "hinf": ours, "peak": peak,
                     "slycot": ref, "slycot_peak": ref_peak, "rel_diff": abs(ours - ref) / ref,
                     "time_s": t_ours, "slycot_time_s": t_ref})
    return rows


def error_system(rng: np.random.Generator, n_full: int = 128, n_reduced: int = 30, m: int = 31, p: int = 51
                 ) -> StateSpace:
    """G - G_r for a modal plant G and a modal model G_r with the same channels (continuous time)."""
    full = StateSpace(modal_matrix(rng, n_full), rng.standard_normal((n_full, m)),
                      rng.standard_normal((p, n_full)), rng.standard_normal((p, m)), Ts=None)
    reduced = StateSpace(modal_matrix(rng, n_reduced), rng.standard_normal((n_reduced, m)),
                         rng.standard_normal((p, n_reduced)), rng.standard_normal((p, m)), Ts=None)
    return full - reduced


def legacy_grid(model: StateSpace, n_points: int = 2000) -> float:
    """The grid estimate of ``plantwise.reduce.hinf_norm`` before issue 20 (continuous time)."""
    scale = np.abs(model.poles())
    w = np.r_[0.0, np.logspace(np.log10(max(scale.min(), 1e-6)) - 2, np.log10(scale.max()) + 2, n_points)]
    gains = np.linalg.svd(model.freqresp(w).response, compute_uv=False)[:, 0]
    k = int(np.argmax(gains))
    fine = np.linspace(w[max(k - 1, 0)], w[min(k + 1, w.size - 1)], 200)
    return float(max(gains.max(), np.linalg.svd(model.freqresp(fine).response, compute_uv=False)[:, 0].max()))


def against_grid(rng: np.random.Generator, count: int, repeats: int) -> list[dict]:
    rows = []
    for _ in range(count):
        model = error_system(rng)
        t_exact, exact = best_time(lambda: model_hinf_norm(model), repeats)
        t_grid, grid = best_time(lambda: legacy_grid(model), repeats)
        rows.append({"n": model.n_states, "m": model.n_inputs, "p": model.n_outputs, "hinf": exact, "grid": grid,
                     "grid_rel_underestimate": (exact - grid) / exact, "time_s": t_exact, "grid_time_s": t_grid,
                     "speedup": t_grid / t_exact})
    return rows


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="40 systems up to 60 states and 15 channels, 2 grid systems")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per system and method (best kept)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rng = np.random.default_rng(SEED)
    count, max_states, max_channels, n_grid = (40, 60, 15, 2) if args.quick else (200, 200, 50, 6)
    slycot_rows = against_slycot(rng, count, max_states, max_channels, args.repeats)
    grid_rows = against_grid(rng, n_grid, args.repeats)

    rel = np.array([r["rel_diff"] for r in slycot_rows])
    ratio = np.array([r["time_s"] / r["slycot_time_s"] for r in slycot_rows])
    summary = {
        "hinf_max_rel_diff_vs_slycot": float(rel.max()),
        "time_ratio_vs_slycot_median": float(np.median(ratio)),
        "levelset_total_s": float(sum(r["time_s"] for r in slycot_rows)),
        "slycot_total_s": float(sum(r["slycot_time_s"] for r in slycot_rows)),
        "systems": len(slycot_rows),
        "hinf_speedup_vs_grid": float(np.median([r["speedup"] for r in grid_rows])),
        "grid_max_rel_underestimate": float(max(r["grid_rel_underestimate"] for r in grid_rows)),
        "total_s": time.perf_counter() - start,
    }
    record = {"summary": summary, "quick": args.quick, "seed": SEED, "repeats": args.repeats,
              "machine": {"platform": platform.platform(), "load_average": os.getloadavg()},
              "versions": {"numpy": np.__version__, "slycot": slycot.__version__},
              "slycot": slycot_rows, "grid": grid_rows}
    path = args.output / f"hinf_norm{'_quick' if args.quick else ''}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")

    print(f"{len(slycot_rows)} random stable systems (n <= {max_states}, m, p <= {max_channels}), "
          "level set vs slycot ab13dd:")
    for discrete in (False, True):
        sel = [r for r in slycot_rows if r["discrete"] == discrete]
        print(f"  {'discrete  ' if discrete else 'continuous'}: max rel diff {max(r['rel_diff'] for r in sel):.2e}, "
              f"time {sum(r['time_s'] for r in sel):7.2f} s vs {sum(r['slycot_time_s'] for r in sel):7.2f} s")
    print(f"  median time ratio (plantwise / slycot) {summary['time_ratio_vs_slycot_median']:.2f}")
    print(f"{len(grid_rows)} error systems of {grid_rows[0]['n']} states, {grid_rows[0]['m']} inputs, "
          f"{grid_rows[0]['p']} outputs, level set vs the 2,000-point grid:")
    for r in grid_rows:
        print(f"  norm {r['hinf']:.8g} (grid {r['grid']:.8g}, {r['grid_rel_underestimate']:.1e} below); "
              f"{r['time_s']:.3f} s vs {r['grid_time_s']:.3f} s, speedup {r['speedup']:.1f}")
    print(f"wrote {path}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
