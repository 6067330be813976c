"""Time and memory of structured reduction (seed Sec. 2.7) on plants of 2,000 and 10,000 states.

The plant: N boiler houses on a ring-shaped steam header network. House i has three boilers
``h<i>_b1..3`` (``plantwise.workflows.boiler_unit``: 2 states each; T ~ U(3, 15) s,
V ~ U(200, 800), K ~ U(80, 160), K_s = 10, drawn once with seed 0), its header ``h<i>_hdr``
(``header_unit``, V_H ~ U(80, 120)) and a pressure-dependent consumer ``h<i>_load`` with a lag
(q' = (k_L p - q) / T_L, k_L ~ U(50, 150), T_L ~ U(2, 10) s): 8 states per house, so
N = 250 gives 2,000 states and N = 1,250 gives 10,000. Neighbouring headers exchange steam
through pipes, f_i = c_i (p_i - p_{i+1}) with c_i ~ U(5, 20), written as static connection
gains:

    h<i>_hdr.SD = h<i>_load.q + (c_i + c_{i-1}) h<i>_hdr.p - c_i h<i+1>_hdr.p - c_{i-1} h<i-1>_hdr.p + SD / N

Inputs FF (fuel to every boiler) and SD (a shared load split evenly over the headers); outputs
p_mean (mean header pressure) and SF_mean (total steam flow / N). The global model is sparse
(about 2.6 non-zeros per row) and strictly stable (every consumer draws more at higher pressure;
at 2,000 states the largest real part of the poles is computed densely and reported).

Every house's three boilers form one group (N groups, 6 states each), all reduced at once to
2 states each (``structured_reduction(plant, groups, 2, gramians=...)``, truncation), which
leaves 4 N states. Measured per size:

- ``gramians="lowrank"``: low-rank factors of the global Gramians
  (``plantwise.linalg.lyapunov.lyapunov_factor``, method "auto": LR-ADI for a sparse model of
  more than 1,500 states, else the dense factor; the method it took, the rank, the residual
  and the ADI steps are reported from a separate call with the same arguments);
- ``gramians="global"``: the dense Gramians (Bartels-Stewart, O(n^3) time, O(n^2) memory),
  at 2,000 states (``--quick``: 1,600); at 10,000 states it is skipped: the time is
  extrapolated as t(n_dense) (10,000 / n_dense)^3 from the measured run and the dense
  n x n matrices alone (A, P, Q, their Schur factors) would take several GB.

Time: wall clock of a ``structured_reduction`` call (it includes assembling the global model,
the Gramians, the N balancings and the re-assembly), in a fresh process per measurement
(spawn; the modules the call imports lazily are imported first), BLAS single-threaded; the
low-rank path is timed ``--repeats`` times (default 3) in that process and the best kept, the
dense path once. The machine's load average is recorded (other jobs inflate the times).
Peak memory, in that process: ``peak_mb`` = ru_maxrss after the first call minus the resident
set size just before it (resource.getrusage; the peak of the whole call over what was
resident); ``traced_peak_mb`` = tracemalloc's peak (numpy arrays and Python objects; not
SuperLU's or LAPACK's own C allocations) in a separate, traced call (skipped for the dense path
with ``--quick``).

Low-rank against dense at the size where both run: the max relative difference of the group
singular values (``max_rel_diff_hsv``: over every value >= 1e-6 times its group's largest;
also over the r + 1 = 3 leading values and normwise, relative to the group's largest), and the
frequency responses of the two reduced global models on 241 log-spaced frequencies in
[1e-4, 1e3] rad/s (``hinf_lowrank_vs_dense_grid``, the sup of the largest singular value of the
difference, and that divided by the sup of the dense one, ``rel_freq_diff``). The reduction
error itself, sup over the same grid of ||G - G_r|| for the full model, is reported for each
(``--quick`` and 10,000 states: 61 frequencies).

Writes ``<output>/reduce.json`` (``reduce_quick.json`` with ``--quick``) and a figure under
``<output>/reduce/``.

Last line printed: one JSON object with ``n_states``, ``time_lowrank_s``, ``time_dense_s``,
``peak_mb_lowrank``, ``peak_mb_dense``, ``traced_peak_mb_lowrank``, ``traced_peak_mb_dense``
(lists per size; null where not run), ``max_rel_diff_hsv``, ``max_rel_diff_hsv_leading``,
``rel_freq_diff`` (at the largest size with both paths), ``hinf_full_vs_lowrank_grid`` and
``lyapunov_method`` (per size), ``dense_extrapolated_s`` and ``total_s``.

Usage::

    python benchmarks/reduce.py --quick          # 1,600 and 2,000 states, dense at 1,600 (< 3 min)
    python benchmarks/reduce.py [--output benchmarks/results]   # 2,000 and 10,000, dense at 2,000
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import gc
import json
import multiprocessing as mp
import os
import platform
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse as sp

from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.reduce import structured_reduction
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure
from plantwise.workflows.boiler_house import header_unit
from plantwise.workflows.demo import boiler_unit

SEED = 0
STATES_PER_HOUSE = 8
ORDER = 2  # per group (of 6 states)
SIZES, QUICK_SIZES = (2000, 10000), (1600, 2000)
DENSE_MAX, QUICK_DENSE_MAX = 2000, 1600
HSV_FLOOR = 1e-6
GRID = np.logspace(-4, 3, 241)
COARSE_GRID = np.logspace(-4, 3, 61)


# ---------------------------------------------------------------- the plant
def load_unit(k_L: float, T_L: float) -> StateSpace:
    """Consumer with a lag: q' = (k_L p - q) / T_L (input p, output q)."""
    return StateSpace([[-1.0 / T_L]], [[k_L / T_L]], [[1.0]], [[0.0]], Ts=None, input_names=["p"],
                      output_names=["q"], state_names=["draw"])


def build_plant(n_houses: int, seed: int = SEED) -> Plant:
    """N boiler houses (3 boilers, header, consumer) on a ring of header pipes; 8 N states."""
    if n_houses < 3:
        raise ValueError("the ring needs at least 3 houses.")
    rng = np.random.default_rng(seed)
    plant = Plant(f"{n_houses} boiler houses on a header ring", Ts=None)
    plant.add_input("FF", "SD")
    c = rng.uniform(5.0, 20.0, size=n_houses)
    for i in range(n_houses):
        for j in (1, 2, 3):
            plant.add_submodel(f"h{i}_b{j}", boiler_unit(T=rng.uniform(3.0, 15.0), V=rng.uniform(200.0, 800.0),
                                                         K=rng.uniform(80.0, 160.0), Ks=10.0))
        plant.add_submodel(f"h{i}_hdr", header_unit(rng.uniform(80.0, 120.0)))
        plant.add_submodel(f"h{i}_load", load_unit(rng.uniform(50.0, 150.0), rng.uniform(2.0, 10.0)))
    for i in range(n_houses):
        nxt, prv = (i + 1) % n_houses, (i - 1) % n_houses
        for j in (1, 2, 3):
            plant.connect(f"h{i}_b{j}.FF", "FF")
            plant.connect(f"h{i}_b{j}.p", f"h{i}_hdr.p")
        plant.connect(f"h{i}_hdr.SF", {f"h{i}_b{j}.SF": 1.0 for j in (1, 2, 3)})
        plant.connect(f"h{i}_hdr.SD", {f"h{i}_load.q": 1.0, f"h{i}_hdr.p": c[i] + c[prv], f"h{nxt}_hdr.p": -c[i],
                                       f"h{prv}_hdr.p": -c[prv], "SD": 1.0 / n_houses})
        plant.connect(f"h{i}_load.p", f"h{i}_hdr.p")
    plant.add_output("p_mean", {f"h{i}_hdr.p": 1.0 / n_houses for i in range(n_houses)})
    plant.add_output("SF_mean", {f"h{i}_b{j}.SF": 1.0 / n_houses for i in range(n_houses) for j in (1, 2, 3)})
    return plant


def groups_of(n_houses: int) -> dict[str, list[str]]:
    return {f"h{i}": [f"h{i}_b{j}" for j in (1, 2, 3)] for i in range(n_houses)}


# ---------------------------------------------------------------- one measurement (own process)
def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def measure(n_states: int, gramians: str, trace: bool, repeats: int = 1) -> dict:
    """Build the plant, time structured_reduction (best of ``repeats``), measure the peak memory of the first."""
    n_houses = n_states // STATES_PER_HOUSE
    start = time.perf_counter()
    plant = build_plant(n_houses)
    build_s = time.perf_counter() - start
    groups = groups_of(n_houses)
    import plantwise.linalg.lyapunov  # noqa: F401  (imported lazily by the lowrank path: keep imports out of the call)

    gc.collect()
    rss_before = _rss_kb()
    start = time.perf_counter()
    result = structured_reduction(plant, groups, ORDER, gramians=gramians)
    elapsed = time.perf_counter() - start
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = [elapsed]
    for _ in range(repeats - 1):
        start = time.perf_counter()
        structured_reduction(plant, groups, ORDER, gramians=gramians)
        times.append(time.perf_counter() - start)
    out = {"n_states": n_states, "n_houses": n_houses, "n_groups": len(groups), "gramians": gramians,
           "time_s": min(times), "times_s": times, "build_s": build_s, "rss_before_mb": rss_before / 1024,
           "maxrss_mb": maxrss / 1024, "peak_mb": (maxrss - rss_before) / 1024,
           "reduced_states": result.model.n_states, "error_bound": float(result.error_bound)}
    m = result.model
    out["model"] = {"A": sp.csr_array(m.A) if m.is_sparse else np.asarray(m.A), "B": np.asarray(m.B.toarray() if
                    hasattr(m.B, "toarray") else m.B), "C": np.asarray(m.C.toarray() if hasattr(m.C, "toarray")
                    else m.C), "D": np.asarray(m.D)}
    out["hsv"] = {g: np.asarray(s) for g, s in result.hsv.items()}
    del result, m
    if gramians == "lowrank":
        from plantwise.linalg.lyapunov import lyapunov_factor

        full = plant.global_model(sparse=None)
        start = time.perf_counter()
        fp = lyapunov_factor(full.A, full.B, discrete=full.is_discrete)
        fq = lyapunov_factor(full.A.T, full.C.T, discrete=full.is_discrete)
        out["lyapunov"] = {"seconds_both": time.perf_counter() - start,
                           **{f"{k}_{name}": v for name, f in (("P", fp), ("Q", fq)) for k, v in
                              (("method", f.method), ("rank", f.rank), ("residual", float(f.residual)),
                               ("iterations", f.iterations))}}
    if trace:
        gc.collect()
        tracemalloc.start()
        structured_reduction(plant, groups, ORDER, gramians=gramians)
        out["traced_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    else:
        out["traced_peak_mb"] = None
    return out


def in_fresh_process(*args) -> dict:
    ctx = mp.get_context("spawn")
    with ctx.Pool(1, maxtasksperchild=1) as pool:
        return pool.apply(measure, args)


# ---------------------------------------------------------------- comparisons (parent)
def as_model(d: dict) -> StateSpace:
    return StateSpace(d["A"], d["B"], d["C"], d["D"], Ts=None)


def sup_sigma(model: StateSpace, grid: np.ndarray) -> tuple[float, np.ndarray]:
    H = model.freqresp(grid).response
    return float(np.linalg.svd(H, compute_uv=False)[:, 0].max()), H


def grid_diff(H1: np.ndarray, H2: np.ndarray) -> float:
    return float(np.linalg.svd(H1 - H2, compute_uv=False)[:, 0].max())


def hsv_difference(dense: dict, lowrank: dict) -> dict:
    rel_all, rel_lead, normwise = 0.0, 0.0, 0.0
    for g, sd in dense.items():
        sl = lowrank.get(g, np.zeros(0))
        k = sd.size
        sl = np.r_[sl, np.zeros(max(0, k - sl.size))][:k]
        big = sd >= HSV_FLOOR * sd[0]
        rel = np.abs(sl - sd) / sd
        rel_all = max(rel_all, float(rel[big].max()))
        rel_lead = max(rel_lead, float(rel[: ORDER + 1].max()))
        normwise = max(normwise, float(np.abs(sl - sd).max() / sd[0]))
    return {"max_rel_diff_hsv": rel_all, "max_rel_diff_hsv_leading": rel_lead,
            "max_diff_hsv_normwise": normwise}


def reduction_figure(record: dict, folder: Path, suffix: str) -> Path:
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for key, label, marker in (("lowrank", "gramians='lowrank'", "o"), ("dense", "gramians='global' (dense)", "s")):
        pts = [(m["n_states"], m) for m in record["runs"] if m["gramians"] == ("lowrank" if key == "lowrank"
                                                                                else "global")]
        if not pts:
            continue
        n = [p[0] for p in pts]
        axes[0].loglog(n, [p[1]["time_s"] for p in pts], marker=marker, label=label)
        axes[1].loglog(n, [max(p[1]["peak_mb"], 1e-1) for p in pts], marker=marker, label=label)
    if record.get("dense_extrapolated_s"):
        axes[0].loglog([record["dense_extrapolated_at"]], [record["dense_extrapolated_s"]], "s", mfc="none",
                       color="tab:orange", label="dense, extrapolated ~n^3")
    axes[0].set_ylabel("wall time (s)")
    axes[1].set_ylabel("peak RSS over the pre-call RSS (MB)")
    for ax in axes:
        ax.set_xlabel("states of the global model")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("structured reduction of N boiler houses (N groups of 6 states -> 2)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, folder / f"reduce{suffix}.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="1,600 and 2,000 states, dense at 1,600")
    parser.add_argument("--repeats", type=int, default=3, help="timed low-rank calls per size (best is kept; "
                                                                     "the dense path is timed once)")
    args = parser.parse_args(argv)
    load_start = os.getloadavg()
    sizes = QUICK_SIZES if args.quick else SIZES
    print(f"load average at start (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in load_start)} on {os.cpu_count()} CPUs")
    dense_max = QUICK_DENSE_MAX if args.quick else DENSE_MAX
    suffix = "_quick" if args.quick else ""
    start_all = time.perf_counter()

    runs, per_size = [], []
    for n in sizes:
        lr = in_fresh_process(n, "lowrank", True, args.repeats)
        lyap = lr["lyapunov"]
        tries = ", ".join(f"{t:.2f}" for t in lr["times_s"])
        print(f"n = {n:>6}: lowrank {lr['time_s']:8.2f} s (best of {tries}), peak {lr['peak_mb']:8.1f} MB (traced "
              f"{lr['traced_peak_mb']:.1f} MB); Lyapunov factors: {lyap['method_P']} rank {lyap['rank_P']}/"
              f"{lyap['rank_Q']}, residual {lyap['residual_P']:.1e}/{lyap['residual_Q']:.1e}, "
              f"{lyap['iterations_P']}/{lyap['iterations_Q']} steps, {lyap['seconds_both']:.2f} s")
        runs.append(lr)
        de = None
        if n <= dense_max:
            de = in_fresh_process(n, "global", not args.quick)
            traced = "not traced" if de["traced_peak_mb"] is None else f"traced {de['traced_peak_mb']:.1f} MB"
            print(f"n = {n:>6}: dense   {de['time_s']:8.2f} s, peak {de['peak_mb']:8.1f} MB ({traced})")
            runs.append(de)
        entry = {"n_states": n, "n_groups": lr["n_groups"], "reduced_states": lr["reduced_states"],
                 "time_lowrank_s": lr["time_s"], "peak_mb_lowrank": lr["peak_mb"],
                 "traced_peak_mb_lowrank": lr["traced_peak_mb"], "lyapunov": lyap,
                 "time_dense_s": None if de is None else de["time_s"],
                 "peak_mb_dense": None if de is None else de["peak_mb"],
                 "traced_peak_mb_dense": None if de is None else de["traced_peak_mb"]}
        # reduction error against the full model; low-rank vs dense
        grid = COARSE_GRID if (args.quick or n > DENSE_MAX) else GRID
        t0 = time.perf_counter()
        full = build_plant(n // STATES_PER_HOUSE).global_model(sparse=True)
        if n <= DENSE_MAX:
            entry["max_pole_real"] = float(np.linalg.eigvals(full.A.toarray()).real.max())
        sup_full, H_full = sup_sigma(full, grid)
        _, H_lr = sup_sigma(as_model(lr["model"]), grid)
        entry["hinf_full_grid"] = sup_full
        entry["hinf_full_vs_lowrank_grid"] = grid_diff(H_full, H_lr)
        entry["error_bound_lowrank"] = lr["error_bound"]
        if de is not None:
            sup_d, H_d = sup_sigma(as_model(de["model"]), grid)
            entry["hinf_full_vs_dense_grid"] = grid_diff(H_full, H_d)
            entry["hinf_lowrank_vs_dense_grid"] = grid_diff(H_lr, H_d)
            entry["rel_freq_diff"] = entry["hinf_lowrank_vs_dense_grid"] / sup_d
            entry.update(hsv_difference(de["hsv"], lr["hsv"]))
            entry["error_bound_dense"] = de["error_bound"]
        else:
            entry["dense_skipped"] = (f"dense Gramians at {n} states not run: O(n^3) Bartels-Stewart; "
                                      f"extrapolated below from the measured {dense_max}-state run")
        entry["grid_points"] = int(grid.size)
        entry["compare_s"] = time.perf_counter() - t0
        per_size.append(entry)
        extra = ""
        if de is not None:
            extra = (f"; lowrank vs dense: max rel diff hsv {entry['max_rel_diff_hsv']:.2e} (leading "
                     f"{entry['max_rel_diff_hsv_leading']:.2e}), "
                     f"||G_lr - G_d|| {entry['hinf_lowrank_vs_dense_grid']:.2e}"
                     f" (rel {entry['rel_freq_diff']:.2e}); ||G - G_d|| {entry['hinf_full_vs_dense_grid']:.3e}")
        print(f"            ||G|| {sup_full:.4g}, ||G - G_lr|| {entry['hinf_full_vs_lowrank_grid']:.3e}{extra}")

    dense_runs = [r for r in runs if r["gramians"] == "global"]
    record_extra = {}
    if dense_runs and max(sizes) > dense_max:
        ref = max(dense_runs, key=lambda r: r["n_states"])
        factor = (max(sizes) / ref["n_states"]) ** 3
        record_extra = {"dense_extrapolated_at": max(sizes), "dense_extrapolated_s": ref["time_s"] * factor,
                        "dense_matrix_mb_at_max": max(sizes) ** 2 * 8 / 2**20}
        print(f"dense at {max(sizes)} states skipped: extrapolated {ref['time_s'] * factor:.0f} s "
              f"(= {ref['time_s']:.1f} s x ({max(sizes)}/{ref['n_states']})^3); one dense {max(sizes)}^2 matrix is "
              f"{record_extra['dense_matrix_mb_at_max']:.0f} MB and the dense path holds several "
              "(A, P, Q, Schur factors)")

    summary = {
        "n_states": [e["n_states"] for e in per_size],
        "time_lowrank_s": [e["time_lowrank_s"] for e in per_size],
        "time_dense_s": [e["time_dense_s"] for e in per_size],
        "peak_mb_lowrank": [e["peak_mb_lowrank"] for e in per_size],
        "peak_mb_dense": [e["peak_mb_dense"] for e in per_size],
        "traced_peak_mb_lowrank": [e["traced_peak_mb_lowrank"] for e in per_size],
        "traced_peak_mb_dense": [e["traced_peak_mb_dense"] for e in per_size],
        "max_rel_diff_hsv": next((e["max_rel_diff_hsv"] for e in per_size if "max_rel_diff_hsv" in e), None),
        "max_rel_diff_hsv_leading": next((e["max_rel_diff_hsv_leading"] for e in per_size
                                          if "max_rel_diff_hsv_leading" in e), None),
        "rel_freq_diff": next((e["rel_freq_diff"] for e in per_size if "rel_freq_diff" in e), None),
        "hinf_full_vs_lowrank_grid": [e["hinf_full_vs_lowrank_grid"] for e in per_size],
        "lyapunov_method": [e["lyapunov"]["method_P"] for e in per_size],
        "dense_extrapolated_s": record_extra.get("dense_extrapolated_s"),
        "total_s": time.perf_counter() - start_all,
    }
    record = {
        **summary,
        "sizes": per_size,
        "runs": [{k: v for k, v in r.items() if k not in ("model", "hsv")} for r in runs],
        **record_extra,
        "plant": {"houses": "3 boilers + header + consumer lag, 8 states", "network": "ring of header pipes",
                  "seed": SEED, "order_per_group": ORDER, "groups": "each house's 3 boilers"},
        "definitions": {
            "time": "wall clock of one structured_reduction call (global model assembly, Gramians, N balancings, "
                    "re-assembly) in a fresh spawned process",
            "peak_mb": "ru_maxrss after the call minus VmRSS just before it",
            "traced_peak_mb": "tracemalloc peak of a second, traced call (numpy + Python; not SuperLU/LAPACK C "
                              "allocations)",
            "max_rel_diff_hsv": f"max over groups and singular values >= {HSV_FLOOR:g} x the group's largest of "
                                "|s_lowrank - s_dense| / s_dense",
            "rel_freq_diff": "sup over the grid of sigma_max(G_lowrank - G_dense) / sup of sigma_max(G_dense), "
                             "reduced global models",
        },
        "load_average_1_5_15": {"start": list(load_start), "end": list(os.getloadavg())},
        "cpu_count": os.cpu_count(),
        "repeats_lowrank": args.repeats,
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__},
        "machine": platform.platform(),
    }
    path = args.output / f"reduce{suffix}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    figure = reduction_figure(record, args.output / "reduce", suffix)
    print(f"  wrote {path} and {figure}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
