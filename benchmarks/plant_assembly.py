"""Time and memory of Plant.global_model() for 10 to 10,000 submodels, against control.interconnect.

The plant (a "chain and header", seed Sec. 2.1's unified representation at scale):

* N units ``unit0 .. unit{N-1}``, discrete (Ts = 1 s), each with 3 states, inputs
  ``u1``, ``u2`` and output ``y``. A is lower bidiagonal with poles drawn from
  U(0.2, 0.8) and sub-diagonal 0.1; B and C are positive and scaled so that the
  steady gains are 0.5 from u1 and 0.3 from u2. Every third unit (k % 3 == 0)
  has direct feedthrough D = [0.2, 0.1] (B is scaled for the rest of the gain).
* Chain: ``unit{k}.u1 = unit{k-1}.y`` and ``unit0.u1 = w`` (the one external input).
* Header: one state, ``x+ = 0.5 x + (0.5/N) s``, output ``h = x``, with
  ``header.s = sum(unit*.y)``; every unit reads ``unit{k}.u2 = header.h``.
* External outputs ``h = header.h`` and ``y_last = unit{N-1}.y``.

With A, B, C >= 0 (A lower bidiagonal) every unit has a non-negative impulse
response, so its H-infinity gain is its steady gain; the loop through the
header then has gain <= 0.3 / (1 - 0.5) = 0.6 < 1 and the plant is stable
for every N. The header has no feedthrough, so there is no algebraic loop,
but the N/3 feedthrough units make the LFT solve (I - L_uy D_M) non-trivial.

python-control builds the same plant from ``control.ss`` units whose input
names are the names of the signals they read (``y{k-1}``, ``h``), a
``control.summing_junction`` for the header's sum, and ``control.interconnect``
connecting everything by name. Where both ran, the two global models are
compared by their frequency responses at omega = 0, 0.1, 1, 3 rad/s.

Each measurement runs in a fresh subprocess, so sizes do not share caches or
memory. plantwise: the build of the Plant is timed separately from
``global_model()``; assembly time is the best of a few calls. Memory: the peak
RSS is reset after the imports (``/proc/self/clear_refs``, so import-time
transients do not count) and again before the first assembly; ``rss_mb`` is the
peak RSS of building the plant and assembling it above the RSS after imports,
``assembly_rss_mb`` the peak of the assembly above the RSS just before it, and
``tracemalloc_peak_mb`` the traced peak of one assembly (NumPy buffers;
SuperLU's own mallocs are not traced); ``ru_maxrss`` is reported too.
interconnect is timed once per size with a wall-clock budget (300 s, 30 s with
``--quick``): the first size that does not finish within it ends the series,
and a size predicted (power law through the last two sizes) to need more than
twice the budget is not started.

Writes ``benchmarks/results/plant_assembly.json`` (``plant_assembly_quick.json``
with ``--quick``) and a log-log figure under ``benchmarks/results/plant_assembly/``.

Last line printed: one JSON object with ``assemble_10000_s``, ``rss_10000_mb``,
``speedup_vs_interconnect_200``, ``build_10000_s``, ``assembly_rss_10000_mb``,
``tracemalloc_10000_mb``, ``plantwise_200_s``, ``interconnect_200_s``,
``largest_interconnect_size``, ``max_freqresp_rel_diff`` and ``targets_met`` (target -> bool).

Usage::

    python benchmarks/plant_assembly.py --quick      # < 3 minutes
    python benchmarks/plant_assembly.py              # interconnect up to its 300 s budget
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

PLANTWISE_SIZES = (10, 100, 200, 1000, 10000)
CONTROL_SIZES = (10, 100, 200, 500, 1000, 2000, 5000, 10000)
FULL_BUDGET_S = 300.0
QUICK_BUDGET_S = 30.0
# A size predicted to take this many budgets is not started (its timeout would be wasted).
_HOPELESS = 2.0
OMEGA = np.array([0.0, 0.1, 1.0, 3.0])
SEED = 0
G1, G2 = 0.5, 0.3
FEEDTHROUGH = np.array([[0.2, 0.1]])
TARGETS = {"assemble_10000_s": 10.0, "rss_10000_mb": 1024.0, "speedup_vs_interconnect_200": 100.0}


# ---------------------------------------------------------------------- the plant
def unit_matrices(n_units: int, seed: int = SEED) -> list[tuple[np.ndarray, ...]]:
    """(A, B, C, D) of every unit, reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    units = []
    for k in range(n_units):
        A = np.diag(rng.uniform(0.2, 0.8, 3)) + np.diag([0.1, 0.1], -1)
        B = rng.uniform(0.5, 1.5, (3, 2))
        C = rng.uniform(0.5, 1.5, (1, 3))
        D = FEEDTHROUGH.copy() if k % 3 == 0 else np.zeros((1, 2))
        static = C @ np.linalg.solve(np.eye(3) - A, B)
        B = B * ((np.array([G1, G2]) - D[0]) / static[0])
        units.append((A, B, C, D))
    return units


def header_matrices(n_units: int) -> tuple[np.ndarray, ...]:
    return np.array([[0.5]]), np.array([[0.5 / n_units]]), np.array([[1.0]]), np.zeros((1, 1))


def plantwise_plant(n_units: int, seed: int = SEED) -> Any:
    from plantwise.models import StateSpace
    from plantwise.plant import Plant

    plant = Plant(f"chain and header, {n_units} units", Ts=1.0)
    plant.add_input("w")
    for k, (A, B, C, D) in enumerate(unit_matrices(n_units, seed)):
        plant.add_submodel(f"unit{k}", StateSpace(A, B, C, D, Ts=1.0, input_names=["u1", "u2"],
                                                  output_names=["y"], state_names=["x0", "x1", "x2"]))
    plant.add_submodel("header", StateSpace(*header_matrices(n_units), Ts=1.0, input_names=["s"],
                                            output_names=["h"], state_names=["x"]))
    for k in range(n_units):
        plant.connect(f"unit{k}.u1", "w" if k == 0 else f"unit{k - 1}.y")
        plant.connect(f"unit{k}.u2", "header.h")
    plant.connect("header.s", "sum(unit*.y)")
    plant.add_output("h", "header.h")
    plant.add_output("y_last", f"unit{n_units - 1}.y")
    return plant


def control_blocks(n_units: int, seed: int = SEED) -> list[Any]:
    import control

    blocks = [
        control.ss(A, B, C, D, dt=1.0, inputs=["w" if k == 0 else f"y{k - 1}", "h"], outputs=[f"y{k}"],
                   name=f"unit{k}")
        for k, (A, B, C, D) in enumerate(unit_matrices(n_units, seed))
    ]
    blocks.append(control.summing_junction(inputs=[f"y{k}" for k in range(n_units)], output="s", dt=1.0,
                                           name="sum"))
    blocks.append(control.ss(*header_matrices(n_units), dt=1.0, inputs=["s"], outputs=["h"], name="header"))
    return blocks


# ---------------------------------------------------------------------- workers (one subprocess each)
def _status_mb(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"/proc/self/status has no {field}")


def _reset_peak() -> bool:
    """Reset the peak RSS (VmHWM) to the current RSS (Linux >= 4.0); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return True


def _maxrss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _profile(call: Any, top: int = 10) -> list[dict[str, Any]]:
    import cProfile
    import pstats

    profiler = cProfile.Profile()
    profiler.enable()
    call()
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    rows = sorted(stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    return [
        {"function": f"{Path(f).name}:{line}({name})", "calls": cc, "self_s": round(tt, 4), "cumulative_s": round(ct, 4)}
        for (f, line, name), (cc, _nc, tt, ct, _callers) in rows
    ]


def worker_plantwise(n_units: int, repeats: int, profile: bool) -> dict[str, Any]:
    import tracemalloc

    import plantwise.plant  # noqa: F401  (imports count towards the baseline)
    import scipy.sparse  # noqa: F401

    baseline_maxrss = _maxrss_mb()
    resettable = _reset_peak()
    baseline = _status_mb("VmRSS")
    start = time.perf_counter()
    plant = plantwise_plant(n_units)
    build_s = time.perf_counter() - start
    build_peak = _status_mb("VmHWM")
    before = _status_mb("VmRSS")
    _reset_peak()
    start = time.perf_counter()
    model = plant.global_model()
    first_s = time.perf_counter() - start
    assembly_peak = _status_mb("VmHWM")
    maxrss = _maxrss_mb()
    times = [first_s]
    for _ in range(repeats - 1):
        start = time.perf_counter()
        plant.global_model()
        times.append(time.perf_counter() - start)
    tracemalloc.start()
    plant.global_model()
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out = {
        "n_units": n_units,
        "n_states": model.n_states,
        "nnz_A": int(model.A.nnz) if model.is_sparse else int(np.count_nonzero(model.A)),
        "sparse": model.is_sparse,
        "build_s": build_s,
        "assemble_s": min(times),
        "assemble_first_s": first_s,
        "repeats": repeats,
        "rss_after_imports_mb": baseline,
        "peak_rss_method": "VmHWM reset after imports" if resettable else "ru_maxrss",
        "rss_mb": (max(build_peak, assembly_peak) - baseline) if resettable else maxrss - baseline,
        "assembly_rss_mb": (assembly_peak - before) if resettable else max(0.0, maxrss - before),
        "ru_maxrss_minus_maxrss_after_imports_mb": maxrss - baseline_maxrss,
        "tracemalloc_peak_mb": traced_peak / 2**20,
    }
    if profile:
        out["profile_top"] = _profile(plant.global_model)
    return out


def worker_control(n_units: int) -> dict[str, Any]:
    import control

    start = time.perf_counter()
    blocks = control_blocks(n_units)
    build_s = time.perf_counter() - start
    start = time.perf_counter()
    system = control.interconnect(blocks, inplist=["w"], outlist=["h", f"y{n_units - 1}"])
    interconnect_s = time.perf_counter() - start
    reference = plantwise_plant(n_units).global_model()
    g_pw = reference.freqresp(OMEGA).response
    g_ct = np.moveaxis(np.asarray(system(np.exp(1j * OMEGA * 1.0))), -1, 0)
    scale = float(np.max(np.abs(g_ct)))
    return {
        "n_units": n_units,
        "n_states": int(system.nstates),
        "build_s": build_s,
        "interconnect_s": interconnect_s,
        "freqresp_max_rel_diff": float(np.max(np.abs(g_pw - g_ct)) / scale),
        "dcgain_plantwise": g_pw[0].real.tolist(),
        "stable": bool(np.max(np.abs(np.linalg.eigvals(np.asarray(system.A))), initial=0.0) < 1.0)
        if n_units <= 1000 else None,
    }


def _run_worker(args: list[str], timeout: float | None) -> dict[str, Any] | None:
    """Run this script as a worker; its last stdout line is its JSON result (None on timeout)."""
    command = [sys.executable, str(Path(__file__).resolve()), *args]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return None
    if done.returncode != 0:
        raise RuntimeError(f"worker {args} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------- driver
def run_plantwise(sizes: tuple[int, ...], quick: bool) -> dict[int, dict[str, Any]]:
    results = {}
    for n in sizes:
        repeats = (2 if quick else 3) if n >= 10000 else (5 if n >= 1000 else 20)
        flags = ["--worker", "plantwise", "--size", str(n), "--repeats", str(repeats)]
        results[n] = _run_worker(flags + (["--profile"] if n == max(sizes) else []), None)
        r = results[n]
        print(f"  plantwise   N={n:>6}: build {r['build_s']:8.3f} s   global_model {r['assemble_s']:8.4f} s   "
              f"peak RSS +{r['rss_mb']:7.1f} MiB   ({r['n_states']} states)", flush=True)
    return results


def run_control(sizes: tuple[int, ...], budget: float) -> tuple[dict[int, dict[str, Any]], dict[int, str]]:
    results: dict[int, dict[str, Any]] = {}
    skipped: dict[int, str] = {}
    ran: list[tuple[int, float]] = []
    for n in sizes:
        if skipped:
            skipped[n] = "skipped: a smaller size exceeded the budget"
            continue
        if len(ran) >= 2:
            (n1, t1), (n2, t2) = ran[-2:]
            exponent = max(1.0, math.log(t2 / t1) / math.log(n2 / n1)) if t1 > 0 and t2 > t1 else 2.0
            predicted = t2 * (n / n2) ** exponent
            if predicted > _HOPELESS * budget:
                skipped[n] = (f"skipped: predicted {predicted:.0f} s (time ~ N^{exponent:.2f}) > "
                              f"{_HOPELESS:g} x budget {budget:.0f} s")
                print(f"  interconnect N={n:>6}: {skipped[n]}", flush=True)
                continue
        result = _run_worker(["--worker", "control", "--size", str(n)], timeout=1.2 * budget + 10.0)
        if result is None or result["interconnect_s"] > budget:
            skipped[n] = f"did not finish within the budget of {budget:.0f} s"
            print(f"  interconnect N={n:>6}: {skipped[n]}", flush=True)
            continue
        results[n] = result
        ran.append((n, result["interconnect_s"]))
        print(f"  interconnect N={n:>6}: build {result['build_s']:8.3f} s   interconnect {result['interconnect_s']:8.3f} s"
              f"   max rel. freq. response diff {result['freqresp_max_rel_diff']:.1e}", flush=True)
    return results, skipped


def assembly_figure(pw: dict[int, dict[str, Any]], ct: dict[int, dict[str, Any]], folder: Path, quick: bool) -> Path:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6, 4))
    sizes = sorted(pw)
    ax.loglog(sizes, [pw[n]["assemble_s"] for n in sizes], "o-", color="tab:green", label="plantwise global_model()")
    ax.loglog(sizes, [pw[n]["build_s"] for n in sizes], "o:", color="tab:green", alpha=0.6, label="plantwise Plant build")
    if ct:
        sizes_c = sorted(ct)
        ax.loglog(sizes_c, [ct[n]["interconnect_s"] for n in sizes_c], "s-", color="tab:orange",
                  label="control.interconnect")
    ax.axhline(TARGETS["assemble_10000_s"], color="grey", lw=0.8, ls="--")
    ax.text(sizes[0], TARGETS["assemble_10000_s"] * 1.15, "10 s target at 10,000 units", fontsize=8, color="grey")
    ax.set_xlabel("number of submodels (3 states each)")
    ax.set_ylabel("wall time (s)")
    ax.set_title("plant-wide model assembly: chain-and-header plant")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, folder / ("plant_assembly_quick.png" if quick else "plant_assembly.png"))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = ScriptParser(__doc__, __file__, quick=f"interconnect budget {QUICK_BUDGET_S:.0f} s instead of "
                                                   f"{FULL_BUDGET_S:.0f} s, fewer repeats")
    parser.add_argument("--worker", choices=["plantwise", "control"], help=argparse.SUPPRESS)
    parser.add_argument("--size", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--repeats", type=int, default=3, help=argparse.SUPPRESS)
    parser.add_argument("--profile", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker == "plantwise":
        result = worker_plantwise(args.size, args.repeats, args.profile)
        print(json.dumps(result))
        return result
    if args.worker == "control":
        result = worker_control(args.size)
        print(json.dumps(result))
        return result

    import control
    import scipy

    import plantwise

    budget = QUICK_BUDGET_S if args.quick else FULL_BUDGET_S
    started = time.perf_counter()
    print(f"plant assembly benchmark ({'quick' if args.quick else 'full'}; interconnect budget {budget:.0f} s)")
    pw = run_plantwise(PLANTWISE_SIZES, args.quick)
    ct, skipped = run_control(CONTROL_SIZES, budget)
    speedups = {n: ct[n]["interconnect_s"] / pw[n]["assemble_s"] for n in ct if n in pw}
    summary = {
        "assemble_10000_s": pw[10000]["assemble_s"],
        "rss_10000_mb": pw[10000]["rss_mb"],
        "speedup_vs_interconnect_200": speedups.get(200),
        "build_10000_s": pw[10000]["build_s"],
        "assembly_rss_10000_mb": pw[10000]["assembly_rss_mb"],
        "tracemalloc_10000_mb": pw[10000]["tracemalloc_peak_mb"],
        "plantwise_200_s": pw[200]["assemble_s"],
        "interconnect_200_s": ct[200]["interconnect_s"] if 200 in ct else None,
        "largest_interconnect_size": max(ct) if ct else None,
        "max_freqresp_rel_diff": max((r["freqresp_max_rel_diff"] for r in ct.values()), default=None),
    }
    summary["targets_met"] = {
        "assemble_10000_under_10s": summary["assemble_10000_s"] < TARGETS["assemble_10000_s"],
        "rss_10000_under_1GiB": summary["rss_10000_mb"] < TARGETS["rss_10000_mb"],
        "speedup_200_at_least_100x": (summary["speedup_vs_interconnect_200"] or 0.0)
        >= TARGETS["speedup_vs_interconnect_200"],
    }
    record = {
        "summary": summary,
        "plantwise": {str(n): r for n, r in pw.items()},
        "interconnect": {str(n): r for n, r in ct.items()},
        "interconnect_skipped": {str(n): why for n, why in skipped.items()},
        "speedup_vs_interconnect": {str(n): s for n, s in speedups.items()},
        "targets": TARGETS,
        "plant": "chain and header (see the module docstring); 3-state units, every third with feedthrough",
        "mode": "quick" if args.quick else "full",
        "interconnect_budget_s": budget,
        "total_runtime_s": time.perf_counter() - started,
        "timing": "wall clock (time.perf_counter); plantwise best of repeats, interconnect one call; "
                  "each size in a fresh subprocess",
        "versions": {
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "control": control.__version__, "plantwise": plantwise.__version__,
        },
        "machine": platform.platform(),
    }
    path = args.output / ("plant_assembly_quick.json" if args.quick else "plant_assembly.json")
    path.write_text(json.dumps(record, indent=2) + "\n")
    figure = assembly_figure(pw, ct, args.output / "plant_assembly", args.quick)
    for n, s in speedups.items():
        print(f"  speedup of global_model() over interconnect at N={n}: x{s:,.0f}")
    print(f"  wrote {path} and {figure} in {record['total_runtime_s']:.0f} s")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
