"""Seed Sec. 2.7 example: reducing the three parallel boilers of the boiler house inside the plant.

The plant (``plantwise.workflows.boiler_house``): boilers 1..3 with K_s = 10, V = (300, 500, 700),
K = (100, 130, 150), steam generation a unit-gain lag (B_11 = K_s / T_i) with T = (5, 8, 12) s,
feeding one header (V_H = 100); inputs FF (fuel to every boiler) and SD (steam demand), outputs
p (header pressure) and SF (total steam flow); 7 states (boiler_i.steam_generation,
boiler_i.drum_pressure, header.pressure). The consumer draws SD + k_L p with k_L = 100, which
makes the plant strictly stable (k_L = 0 is the seed's plant as printed, which integrates).

The 6 boiler states (the group of the boilers that are on) are reduced to r = 1, 2, 3, 4 by

- ``naive``: each group balanced on its own Gramians (``naive_reduction``, truncation);
- ``structured``: blocks of the plant-wide Gramians, truncation (``gramians="global"``, the seed's
  algorithm);
- ``structured_spa``: the same blocks, singular perturbation (keeps the group's DC gains);
- ``stability_preserving``: block-diagonal generalized Gramians from the LMIs (``gramians="lmi"``),
  truncation, with an a-priori bound;
- ``global``: balanced truncation of the whole global model to the same total order r + 1 (the
  header's state), blind to the structure;

in all 7 on/off configurations of the boilers (r capped by the 2 states per boiler on; at the
cap nothing is reduced and every method is exact up to rounding). The error of each is the
H-infinity norm of ``full - reduced`` (``hinf_norm``, a refined frequency grid); it is infinite
when the reduced model is unstable (``hinf_norm`` then returns the sup over the imaginary axis,
the L-infinity norm, which the tables print marked UNST).

Acceptance (k_L = 100): both structured methods below the naive error at every r >= 2 in all 7
configurations (at the cap: equal to rounding, tolerance 1e-9 ||G||_inf), and the stability-
preserving variant stable for every r and configuration. r = 1 is reported as it comes out,
with the group's pressure-to-steam DC gain G_p(0) (0 for the full boilers) and the slowest
pole, which explain where structured truncation loses. The same is repeated for other T
(a spread of time constants: six sets, ``--quick``: three) and the failures of each method
listed (unstable result; a stable structured result not below naive at r >= 2; an LMI bound
violated). A random scan (150 draws, ``--quick``: 20, of T log-uniform in [0.3, 300] s and
k_L in {1, 10, 100, 1000}; the 2- and 3-boiler configurations, every r below the group's
states) counts how often plain structured truncation and SPA come out unstable, and checks the
LMI variant on those cases; one of its finds, T = (1.72, 63.91, 1.36), is in the spread.

The integrating plant (k_L = 0): plain balanced reduction raises StabilityError (caught and
shown). ``structured_reduction(p0, boilers, r, method="spa", stable_only=True)`` is tried as
asked; the library now accepts ``stable_only`` only with truncation (it keeps the marginal mode
by projection), so the ModelError is reported and ``method="truncate", stable_only=True`` is
checked instead: a pole with |s| < 1e-8 for every r, and the step response ramps with the full
plant's slope. For comparison the script also does SPA on the stable-part Gramians by hand
(public functions only), which keeps the pole at s = 0 but not the ramp rate. The error of an
integrating reduction: with G = G_s + D + R/s (R the residue at s = 0), G - G_r is finite only
when R_r = R; then ||G - G_r||_inf = ||G_s - G_r,s + D - D_r||_inf (the 1/s terms cancel), which
is what is reported, with |R - R_r| and, as a cross-check, the sup of the error over a grid
omega in [1e-3, 1e3] rad/s that excludes omega -> 0.

Writes ``step_responses.png``, ``errors.png``, ``integrating.png`` and ``parallel_boilers.json``
(``_quick`` suffix with ``--quick``) under ``examples/output/parallel_boilers/``.

Usage::

    python examples/parallel_boilers.py --quick
    python examples/parallel_boilers.py [--output DIR]

Last line printed: one JSON object with ``hinf_full_vs_structured_r2``,
``hinf_full_vs_structured_spa_r2``, ``hinf_full_vs_stability_preserving_r2``,
``hinf_full_vs_naive_r2``, ``hinf_full_vs_global_r2`` (all boilers on, r = 2),
``structured_below_naive_r_ge_2``, ``structured_truncation_below_naive_r_ge_2``,
``structured_spa_below_naive_r_ge_2``, ``stability_preserving_below_naive_r_ge_2``,
``structured_below_naive_r1``, ``stability_preserving_all_stable``,
``stability_preserving_all_stable_T_spread``, ``lmi_bound_holds``, ``configurations``,
``T_spreads``, ``failures_T_spread`` (spread -> method -> count), the scan of random spreads
(``scan_unstable_structured_truncation``, ``scan_unstable_structured_spa``,
``scan_reductions_per_method``, ``scan_lmi_stable``), ``integrating_case_handled``,
``integrating_spa_stable_only_accepted``, ``self_check_by_hand_vs_library`` and ``runtime_s``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
from pathlib import Path

import numpy as np
from scipy import linalg

from plantwise.errors import ModelError, StabilityError
from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.reduce import (
    balanced_truncation,
    global_reduction,
    gramians,
    hinf_norm,
    naive_reduction,
    stable_gramians,
    stable_part,
    structured_reduction,
)
from plantwise.reduce.balanced import balance_factors, project, psd_factor, residualize
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure
from plantwise.workflows.boiler_house import BOILERS, boiler_house, header_unit
from plantwise.workflows.demo import boiler_unit

K_L = 100.0
SEED_T = (5.0, 8.0, 12.0)
ORDERS = (1, 2, 3, 4)
# (1.72, 63.91, 1.36): found by the random scan below, plain structured truncation unstable at r = 2
T_SPREAD = ((0.5, 1.0, 1.5), (1.0, 2.0, 3.0), (20.0, 40.0, 60.0), (50.0, 80.0, 120.0), (100.0, 200.0, 300.0),
            (1.72, 63.91, 1.36))
T_SPREAD_QUICK = ((20.0, 40.0, 60.0), (50.0, 80.0, 120.0), (1.72, 63.91, 1.36))
SCAN_DRAWS, SCAN_DRAWS_QUICK, SCAN_SEED = 150, 20, 1
SCAN_KL = (1.0, 10.0, 100.0, 1000.0)
METHODS = ("naive", "structured", "structured_spa", "stability_preserving", "global")
LABELS = {"naive": "naive", "structured": "structured trunc.", "structured_spa": "structured SPA",
          "stability_preserving": "stab.-preserving (LMI)", "global": "global BT"}
STRUCTURED = ("structured", "structured_spa")
EXACT_RTOL = 1e-9          # at the cap (nothing reduced) errors are rounding: compare with this x ||G||_inf
POLE_AT_ZERO = 1e-8
GRID = np.logspace(-3, 3, 3000)  # integrating case: error grid excluding omega -> 0
BOILER_NAMES = tuple(BOILERS)


# ---------------------------------------------------------------- plants
def house(T: tuple[float, float, float] = SEED_T, consumer_gain: float = K_L) -> Plant:
    """The boiler house with the boilers' time constants T (the seed's V, K, K_s)."""
    plant = boiler_house(consumer_gain=consumer_gain)
    for name, t in zip(BOILER_NAMES, T):
        spec = BOILERS[name]
        plant.replace_submodel(name, boiler_unit(T=t, V=spec["V"], K=spec["K"], Ks=10.0))
    return plant


def variant(plant: Plant, on: tuple[str, ...]) -> Plant:
    out = plant.copy()
    off = [u for u in BOILER_NAMES if u not in on]
    if off:
        out.switch_off(*off)
    return out


def reduce(plant: Plant, on: tuple[str, ...], r: int, method: str):
    """The reduced plant-wide model of one method (global: same total order r + header)."""
    group = list(on)
    if method == "naive":
        return naive_reduction(plant, group, r)
    if method == "structured":
        return structured_reduction(plant, group, r)
    if method == "structured_spa":
        return structured_reduction(plant, group, r, method="spa")
    if method == "stability_preserving":
        return structured_reduction(plant, group, r, gramians="lmi")
    n_other = plant.global_model(sparse=False).n_states - 2 * len(on)
    return global_reduction(plant, r + n_other)


def group_dc(result, on: tuple[str, ...]) -> tuple[float, float]:
    """Reduced group's DC gains, summed as the header sees them: d SF_total / d p and d SF_total / d FF."""
    if not result.groups:
        return float("nan"), float("nan")
    model = next(iter(result.groups.values()))
    dc = model.dcgain()
    p_in = [k for k, n in enumerate(model.input_names) if n.endswith(".p")]
    ff_in = [k for k, n in enumerate(model.input_names) if n.endswith(".FF")]
    return float(dc[:, p_in].sum()), float(dc[:, ff_in].sum())


def slowest_pole(model: StateSpace) -> float:
    poles = model.poles()
    return float(poles.real.max())


# ---------------------------------------------------------------- the table
def sweep(T: tuple[float, float, float], orders=ORDERS) -> list[dict]:
    """Every configuration, every (capped) order, every method: H-inf error, stability, bound."""
    base = house(T)
    rows = []
    for on, full in base.configurations(list(BOILER_NAMES)):
        plant = variant(base, on)
        norm = hinf_norm(full)
        n_group = 2 * len(on)
        for r in sorted({min(r, n_group) for r in orders}):
            row = {"T": list(T), "on": list(on), "r": r, "n_group": n_group, "exact": r == n_group,
                   "hinf_full": norm, "full_slowest_pole": slowest_pole(full)}
            for method in METHODS:
                res = reduce(plant, on, r, method)
                m = res.model
                gp0, gff0 = group_dc(res, on)
                stable = bool(m.is_stable())
                linf = hinf_norm(full - m)  # sup over the imaginary axis; the H-inf norm only if m is stable
                row[method] = {"hinf": linf if stable else float("inf"), "linf_grid": linf, "stable": stable,
                               "n_states": m.n_states,
                               "bound": float(res.error_bound), "Gp0": gp0, "Gff0": gff0,
                               "slowest_pole": slowest_pole(m)}
            rows.append(row)
    return rows


def below_naive(row: dict, method: str) -> bool:
    err, naive = row[method]["hinf"], row["naive"]["hinf"]
    if row["exact"]:
        return err <= max(naive, EXACT_RTOL * row["hinf_full"])
    return err < naive


def failures(rows: list[dict]) -> dict[str, list[str]]:
    """Where each method fails: unstable; (structured, LMI) not below naive at r >= 2; LMI bound violated."""
    out: dict[str, list[str]] = {m: [] for m in METHODS}
    for row in rows:
        tag = f"{'+'.join(u[-1] for u in row['on'])} r={row['r']}"
        for m in METHODS:
            e = row[m]
            if not e["stable"]:
                out[m].append(f"{tag}: unstable (pole Re s = {e['slowest_pole']:.3g}; "
                              f"L-inf error {e['linf_grid']:.3g})")
            structured = m in STRUCTURED + ("stability_preserving",)
            if e["stable"] and structured and row["r"] >= 2 and not below_naive(row, m):
                out[m].append(f"{tag}: {e['hinf']:.3g} not below naive {row['naive']['hinf']:.3g}")
            if m == "stability_preserving" and e["hinf"] > e["bound"] * (1 + 1e-6) + EXACT_RTOL * row["hinf_full"]:
                out[m].append(f"{tag}: error {e['hinf']:.3g} above the LMI bound {e['bound']:.3g}")
    return out


def r1_losses(rows: list[dict]) -> list[dict]:
    """r = 1 rows where a structured method is not below naive, with the diagnostics."""
    out = []
    for row in rows:
        if row["r"] != 1:
            continue
        for m in STRUCTURED + ("stability_preserving",):
            if not below_naive(row, m):
                out.append({"T": row["T"], "on": row["on"], "method": m, "hinf": row[m]["hinf"],
                            "naive_hinf": row["naive"]["hinf"], "Gp0": row[m]["Gp0"],
                            "naive_Gp0": row["naive"]["Gp0"], "slowest_pole": row[m]["slowest_pole"],
                            "naive_slowest_pole": row["naive"]["slowest_pole"],
                            "full_slowest_pole": row["full_slowest_pole"]})
    return out


def print_table(rows: list[dict]) -> None:
    print(f"{'boilers on':<11}{'r':>2}  " + "".join(f"{LABELS[m]:>24}" for m in METHODS) + f"{'LMI bound':>11}")
    for row in rows:
        on = "+".join(u[-1] for u in row["on"])
        cells = []
        for m in METHODS:
            e = row[m]
            mark = "" if e["stable"] else " UNST"
            cells.append(f"{e['linf_grid']:>19.3e}{mark:<5}")
        note = "  (cap: nothing reduced)" if row["exact"] else ""
        print(f"{on:<11}{row['r']:>2}  " + "".join(cells) + f"{row['stability_preserving']['bound']:>11.3e}{note}")


def print_r1(rows: list[dict]) -> None:
    print("r = 1 diagnostics: d SF_total/d p at DC of the reduced group (0 for the full boilers), slowest pole")
    print(f"{'boilers on':<11}{'full pole':>10}  " + "".join(f"{LABELS[m]:>30}" for m in METHODS[:-1]))
    for row in rows:
        if row["r"] != 1:
            continue
        on = "+".join(u[-1] for u in row["on"])
        cells = "".join(f"{row[m]['Gp0']:>14.3g} {row[m]['slowest_pole']:>10.4f}     " for m in METHODS[:-1])
        print(f"{on:<11}{row['full_slowest_pole']:>10.4f}  {cells}")


# ---------------------------------------------------------------- integrating plant
def group_model(plant: Plant, on: tuple[str, ...]) -> StateSpace:
    """The boilers as one block (inputs FF1, p1, FF2, p2, ...; outputs SF1, SF2, ...)."""
    models = [plant[u].model for u in on]
    A = linalg.block_diag(*[np.asarray(m.A) for m in models])
    B = linalg.block_diag(*[np.asarray(m.B) for m in models])
    C = linalg.block_diag(*[np.asarray(m.C) for m in models])
    D = linalg.block_diag(*[np.asarray(m.D) for m in models])
    k = [u[-1] for u in on]
    return StateSpace(A, B, C, D, Ts=None, input_names=[f"{s}{i}" for i in k for s in ("FF", "p")],
                      output_names=[f"SF{i}" for i in k])


def house_with_group(group: StateSpace, on: tuple[str, ...], consumer_gain: float) -> StateSpace:
    """The boiler house with the boilers replaced by one (reduced) block, as a Plant (public API only)."""
    plant = Plant("reduced boiler house", Ts=None)
    plant.add_input("FF", "SD")
    plant.add_submodel("boilers", group)
    plant.add_submodel("header", header_unit())
    for i in (u[-1] for u in on):
        plant.connect(f"boilers.FF{i}", "FF")
        plant.connect(f"boilers.p{i}", "header.p")
    plant.connect("header.SF", "sum(boilers.SF*)")
    plant.connect("header.SD", "SD" if consumer_gain == 0 else {"SD": 1.0, "header.p": float(consumer_gain)})
    plant.add_output("p", "header.p")
    plant.add_output("SF", "sum(boilers.SF*)")
    return plant.global_model(sparse=False)


def manual_structured(plant: Plant, on: tuple[str, ...], r: int, method: str, stable: bool) -> StateSpace:
    """Seed algorithm by hand: Gramian blocks (of the stable part if ``stable``), balance, reduce, re-insert."""
    full = plant.global_model(sparse=False)
    P, Q = stable_gramians(full) if stable else gramians(full)
    idx = [k for k, n in enumerate(full.state_names) if n.split(".")[0] in on]
    G = group_model(plant, on)
    _, T, W = balance_factors(psd_factor(P[np.ix_(idx, idx)]), psd_factor(Q[np.ix_(idx, idx)]))
    red = project(G, T[:, :r], W[:, :r]) if method == "truncate" else residualize(project(G, T, W), r)
    return house_with_group(red, on, 0.0 if stable else K_L)


def integrator_split(model: StateSpace) -> tuple[StateSpace, np.ndarray, np.ndarray, float]:
    """G = G_s + D + R/s: (G_s without D, D, R, ||A_u||) where A_u holds the poles that are not strictly stable."""
    s, u = stable_part(model)
    Dz = np.zeros((model.n_outputs, model.n_inputs))
    if u is None:
        return StateSpace(np.asarray(s.A), np.asarray(s.B), np.asarray(s.C), Dz, Ts=None), np.asarray(model.D), Dz, 0.0
    Au = np.asarray(u.A.toarray() if hasattr(u.A, "toarray") else u.A)
    R = np.asarray(u.C) @ np.asarray(u.B)
    return s, np.asarray(u.D), R, float(np.abs(Au).max())


def integrating_error(full: StateSpace, reduced: StateSpace) -> dict:
    fs, fD, fR, fA = integrator_split(full)
    rs, rD, rR, rA = integrator_split(reduced)
    As = linalg.block_diag(np.asarray(fs.A), np.asarray(rs.A))
    Bs = np.vstack([np.asarray(fs.B), np.asarray(rs.B)])
    Cs = np.hstack([np.asarray(fs.C), -np.asarray(rs.C)])
    stable_err = hinf_norm(StateSpace(As, Bs, Cs, fD - rD, Ts=None))
    dR = float(np.linalg.norm(fR - rR, 2))
    matched = dR <= 1e-8 * max(1.0, float(np.linalg.norm(fR, 2))) and rA < 1e-8
    grid = float(np.max(np.linalg.svd(full.freqresp(GRID).response - reduced.freqresp(GRID).response, compute_uv=False)[:, 0]))
    return {"hinf_stable_part_error": stable_err, "residue_mismatch": dR, "residue_full": fR.tolist(),
            "residue_reduced": rR.tolist(), "hinf": stable_err if matched else float("inf"),
            "grid_sup_1e-3_to_1e3": grid}


def ramp_slopes(full: StateSpace, reduced: StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 400.0, 2001)
    yf, yr = full.step(t=t).y, reduced.step(t=t).y
    sf = (yf[-1] - yf[-500]) / (t[-1] - t[-500])
    sr = (yr[-1] - yr[-500]) / (t[-1] - t[-500])
    return t, sf, sr


def integrating_case(orders=ORDERS) -> dict:
    p0 = house(SEED_T, consumer_gain=0.0)
    full = p0.global_model(sparse=False)
    group = list(BOILER_NAMES)
    on = tuple(BOILER_NAMES)
    out: dict = {"full_poles": sorted(full.poles().real.tolist())}
    print(f"\nintegrating plant (k_L = 0): poles {', '.join(f'{x:.4g}' for x in out['full_poles'])}")
    refusals = {}
    for name, call in (("balanced_truncation(global model)", lambda: balanced_truncation(full, 4)),
                       ("global_reduction", lambda: global_reduction(p0, 4)),
                       ("structured_reduction(gramians='global')", lambda: structured_reduction(p0, group, 2)),
                       ("structured_reduction(gramians='lmi')",
                        lambda: structured_reduction(p0, group, 2, gramians="lmi"))):
        try:
            call()
            refusals[name] = "no error"
        except StabilityError as exc:
            refusals[name] = f"StabilityError: {exc}"
        print(f"  {name}: {refusals[name]}")
    out["refusals"] = refusals
    plain_refused = all(v.startswith("StabilityError") for v in refusals.values())

    try:
        structured_reduction(p0, group, 2, method="spa", stable_only=True)
        spa_call = "ok"
    except ModelError as exc:
        spa_call = f"{type(exc).__name__}: {exc}"
    out["spa_stable_only_call"] = spa_call
    print(f"  structured_reduction(p0, boilers, 2, method='spa', stable_only=True): {spa_call}")
    lib_method = "spa" if spa_call == "ok" else "truncate"
    out["library_stable_only_method"] = lib_method

    variants = {
        f"structured stable_only ({lib_method}, library)":
            lambda r: structured_reduction(p0, group, r, method=lib_method, stable_only=True).model,
        "structured SPA on stable-part Gramians (by hand)":
            lambda r: manual_structured(p0, on, r, "spa", stable=True),
        "naive truncation": lambda r: naive_reduction(p0, group, r).model,
        "naive SPA": lambda r: naive_reduction(p0, group, r, method="spa").model,
        "global BT, stable_only": lambda r: balanced_truncation(full, r + 1, stable_only=True).model,
    }
    rows = []
    print(f"  {'method':<50}{'r':>2}{'min|pole|':>11}{'max Re':>11}{'ramp FF->p':>12}{'(full)':>10}"
          f"{'|R-R_r|':>10}{'H-inf err':>11}{'stable-part':>12}{'grid>=1e-3':>11}")
    for name, make in variants.items():
        for r in orders:
            m = make(r)
            pole = float(np.min(np.abs(m.poles())))
            max_re = float(np.max(m.poles().real))
            _, sf, sr = ramp_slopes(full, m)
            err = integrating_error(full, m)
            ramp_ok = bool(np.allclose(sr, sf, rtol=1e-6, atol=1e-9))
            rows.append({"method": name, "r": r, "n_states": m.n_states, "min_abs_pole": pole, "max_re_pole": max_re,
                         "pole_at_zero": pole < POLE_AT_ZERO, "ramp_full": sf.tolist(), "ramp_reduced": sr.tolist(),
                         "ramp_matches": ramp_ok, **err})
            print(f"  {name:<50}{r:>2}{pole:>11.2e}{max_re:>11.2e}{sr[0, 0]:>12.6f}{sf[0, 0]:>10.6f}"
                  f"{err['residue_mismatch']:>10.2e}{err['hinf']:>11.3e}{err['hinf_stable_part_error']:>12.3e}"
                  f"{err['grid_sup_1e-3_to_1e3']:>11.3e}")
    out["rows"] = rows
    lib_rows = [x for x in rows if x["method"].endswith("library)")]
    out["library_pole_at_zero_every_r"] = all(x["pole_at_zero"] for x in lib_rows)
    out["library_ramp_matches_every_r"] = all(x["ramp_matches"] for x in lib_rows)
    out["handled"] = bool(plain_refused and out["library_pole_at_zero_every_r"] and out["library_ramp_matches_every_r"])
    return out


# ---------------------------------------------------------------- random stability scan
def stability_scan(n_draws: int, seed: int = SCAN_SEED) -> dict:
    """Plain structured truncation and SPA over random T (log-uniform in [0.3, 300] s) and k_L.

    Every configuration with two or three boilers, every r below the group's states; the LMI
    variant is run on the cases where one of the two is unstable.
    """
    rng = np.random.default_rng(seed)
    unstable: dict[str, list[dict]] = {"structured": [], "structured_spa": []}
    lmi_stable, total = [], 0
    for _ in range(n_draws):
        T = tuple(float(x) for x in np.round(10 ** rng.uniform(-0.5, 2.5, 3), 2))
        k_L = float(rng.choice(SCAN_KL))
        base = house(T, consumer_gain=k_L)
        for on, _full in base.configurations(list(BOILER_NAMES)):
            if len(on) < 2:
                continue
            plant = variant(base, on)
            for r in range(1, 2 * len(on)):
                bad = False
                for key, method in (("structured", "truncate"), ("structured_spa", "spa")):
                    total += 1
                    m = structured_reduction(plant, list(on), r, method=method).model
                    if not m.is_stable():
                        bad = True
                        unstable[key].append({"T": list(T), "k_L": k_L, "on": list(on), "r": r,
                                              "max_re_pole": float(m.poles().real.max())})
                if bad:
                    lmi_stable.append(bool(structured_reduction(plant, list(on), r, gramians="lmi").model.is_stable()))
    return {"draws": n_draws, "reductions_per_method": total // 2, "unstable_counts":
            {k: len(v) for k, v in unstable.items()}, "unstable": unstable,
            "lmi_checked": len(lmi_stable), "lmi_stable_on_those": int(sum(lmi_stable))}


# ---------------------------------------------------------------- figures
def figures(seed_rows: list[dict], spread: dict, folder: Path, suffix: str) -> list[Path]:
    plt = pyplot()

    paths = []
    plant = house(SEED_T)
    full = plant.global_model(sparse=False)
    on = tuple(BOILER_NAMES)
    t = np.linspace(0.0, 150.0, 1501)
    models = {"full (7 states)": full,
              "naive, r = 2": reduce(plant, on, 2, "naive").model,
              "structured, r = 2": reduce(plant, on, 2, "structured").model,
              "global BT, 3 states": reduce(plant, on, 2, "global").model}
    styles = {"full (7 states)": dict(color="k", lw=2.2), "naive, r = 2": dict(color="tab:red", ls="--"),
              "structured, r = 2": dict(color="tab:blue", ls="-."),
              "global BT, 3 states": dict(color="tab:green", ls=":")}
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for name, m in models.items():
        y = m.step(t=t).y
        for i, out in enumerate(full.output_names):
            for j, inp in enumerate(full.input_names):
                axes[i, j].plot(t, y[:, i, j], label=name, **styles[name])
    for i, out in enumerate(full.output_names):
        for j, inp in enumerate(full.input_names):
            axes[i, j].set_title(f"step {inp} -> {out}", fontsize=9)
            axes[i, j].grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"boiler house (k_L = {K_L:g}, T = {SEED_T}): 6 boiler states reduced to 2 (seed Fig. 19)")
    fig.tight_layout()
    paths.append(save_figure(fig, folder / f"step_responses{suffix}.png"))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    allon = [r for r in seed_rows if len(r["on"]) == 3]
    rs = [r["r"] for r in allon]
    marks = dict(zip(METHODS, "osD^v"))
    for m in METHODS:
        axes[0].semilogy(rs, [r[m]["linf_grid"] for r in allon], marker=marks[m], label=LABELS[m])
    axes[0].semilogy(rs, [r["stability_preserving"]["bound"] for r in allon], "k:", label="LMI a-priori bound")
    axes[0].set_xlabel("boiler states kept r")
    axes[0].set_ylabel("||G - G_r||_inf")
    axes[0].set_title(f"all boilers on, T = {SEED_T}", fontsize=9)
    axes[0].set_xticks(rs)
    axes[0].legend(fontsize=7)
    names = list(spread)
    x = np.arange(len(names))
    for k, m in enumerate(METHODS):
        cells = [next(r for r in spread[n] if len(r["on"]) == 3 and r["r"] == 2)[m] for n in names]
        bars = axes[1].bar(x + (k - 2) * 0.16, [c["linf_grid"] for c in cells], width=0.16, label=LABELS[m])
        for bar, c in zip(bars, cells):
            if not c["stable"]:
                bar.set_hatch("xx")
                bar.set_edgecolor("k")
    axes[1].set_yscale("log")
    axes[1].set_xticks(x)
    axes[1].set_xticklabels([n.replace(".0", "") for n in names], fontsize=7, rotation=20)
    axes[1].set_xlabel("boiler time constants T (s)")
    axes[1].set_title("all boilers on, r = 2 (hatched: reduced model unstable, sup over j omega shown)", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    paths.append(save_figure(fig, folder / f"errors{suffix}.png"))

    p0 = house(SEED_T, consumer_gain=0.0)
    full0 = p0.global_model(sparse=False)
    t = np.linspace(0.0, 400.0, 2001)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    curves = {"full (7 states)": (full0, dict(color="k", lw=2.2))}
    for r, ls in ((1, "--"), (2, "-.")):
        curves[f"structured stable_only (library), r = {r}"] = (
            structured_reduction(p0, list(BOILER_NAMES), r, stable_only=True).model, dict(color="tab:blue", ls=ls))
    curves["structured SPA on stable-part Gramians, r = 3"] = (
        manual_structured(p0, on, 3, "spa", stable=True), dict(color="tab:orange", ls="--"))
    curves["naive truncation, r = 2"] = (naive_reduction(p0, list(BOILER_NAMES), 2).model,
                                         dict(color="tab:red", ls=":"))
    for name, (m, st) in curves.items():
        y = m.step(t=t).y
        axes[0].plot(t, y[:, 0, 0], label=name, **st)
        axes[1].plot(t, y[:, 0, 0] - full0.step(t=t).y[:, 0, 0], label=name, **st)
    axes[0].set_title("integrating plant (k_L = 0): step FF -> p", fontsize=9)
    axes[1].set_title("difference from the full response", fontsize=9)
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(save_figure(fig, folder / f"integrating{suffix}.png"))
    return paths


# ---------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="two T spreads instead of five")
    args = parser.parse_args(argv)
    suffix = "_quick" if args.quick else ""
    start = time.perf_counter()

    seed_rows = sweep(SEED_T)
    print(f"boiler house, k_L = {K_L:g}, T = {SEED_T}: H-inf error ||G - G_r|| (grid) of the plant-wide model; "
          f"UNST = reduced model not stable (H-inf error infinite; the number is the sup over the imaginary axis); "
          f"LMI bound = a-priori bound of the stability-preserving variant")
    print_table(seed_rows)
    print_r1(seed_rows)

    spread = {str(tuple(SEED_T)): seed_rows}
    for T in (T_SPREAD_QUICK if args.quick else T_SPREAD):
        rows = sweep(T)
        spread[str(T)] = rows
        print(f"\nT = {T}")
        print_table(rows)
    fails = {name: failures(rows) for name, rows in spread.items()}
    losses = {name: r1_losses(rows) for name, rows in spread.items()}
    print("\nwhere each method fails (unstable; structured/LMI not below naive at r >= 2; LMI bound violated):")
    for name, per in fails.items():
        print(f"  T = {name}:")
        for m in METHODS:
            print(f"    {LABELS[m]:<24} {'; '.join(per[m]) if per[m] else 'none'}")
    print("r = 1 rows where a structured method is not below naive (G_p(0) of the reduced group, slowest pole):")
    any_loss = False
    for name, items in losses.items():
        for x in items:
            any_loss = True
            print(f"  T = {name} on {'+'.join(u[-1] for u in x['on'])}: {LABELS[x['method']]} {x['hinf']:.3g} vs naive "
                  f"{x['naive_hinf']:.3g}; G_p(0) {x['Gp0']:.3g} (naive {x['naive_Gp0']:.3g}); slowest pole "
                  f"{x['slowest_pole']:.4f} (naive {x['naive_slowest_pole']:.4f}, full {x['full_slowest_pole']:.4f})")
    if not any_loss:
        print("  none")

    # self-check: the seed algorithm by hand (public functions, re-inserted as a Plant) = the library's
    plant = house(SEED_T)
    lib = structured_reduction(plant, list(BOILER_NAMES), 2).model
    by_hand = manual_structured(plant, tuple(BOILER_NAMES), 2, "truncate", stable=False)
    self_check = hinf_norm(lib - by_hand)
    print(f"\nself-check: structured truncation r = 2 by hand vs library, ||difference||_inf = {self_check:.2e}")

    scan = stability_scan(SCAN_DRAWS_QUICK if args.quick else SCAN_DRAWS)
    print(f"\nrandom scan ({scan['draws']} draws of T log-uniform in [0.3, 300] s, k_L in {SCAN_KL}; 2- and 3-boiler "
          f"configurations, r below the group's states): {scan['reductions_per_method']} reductions per method; "
          f"unstable: structured truncation {scan['unstable_counts']['structured']}, structured SPA "
          f"{scan['unstable_counts']['structured_spa']}; LMI variant stable on {scan['lmi_stable_on_those']} of the "
          f"{scan['lmi_checked']} cases where one of them is unstable")
    for key in ("structured", "structured_spa"):
        for x in scan["unstable"][key][:3]:
            on = "+".join(u[-1] for u in x["on"])
            print(f"  e.g. {LABELS[key]}: T = {tuple(x['T'])}, k_L = {x['k_L']:g}, on {on}, "
                  f"r = {x['r']}: max Re pole {x['max_re_pole']:.3g}")

    integ = integrating_case()
    paths = figures(seed_rows, spread, args.output, suffix)

    def ok(rows: list[dict], method: str) -> bool:
        return all(below_naive(r, method) for r in rows if r["r"] >= 2)

    seed_all = next(r for r in seed_rows if len(r["on"]) == 3 and r["r"] == 2)
    trunc_ok, spa_ok = ok(seed_rows, "structured"), ok(seed_rows, "structured_spa")
    summary = {
        "hinf_full_vs_structured_r2": seed_all["structured"]["hinf"],
        "hinf_full_vs_structured_spa_r2": seed_all["structured_spa"]["hinf"],
        "hinf_full_vs_stability_preserving_r2": seed_all["stability_preserving"]["hinf"],
        "hinf_full_vs_naive_r2": seed_all["naive"]["hinf"],
        "hinf_full_vs_global_r2": seed_all["global"]["hinf"],
        "structured_below_naive_r_ge_2": bool(trunc_ok and spa_ok),
        "structured_truncation_below_naive_r_ge_2": trunc_ok,
        "structured_spa_below_naive_r_ge_2": spa_ok,
        "stability_preserving_below_naive_r_ge_2": ok(seed_rows, "stability_preserving"),
        "structured_below_naive_r1": all(below_naive(r, "structured") for r in seed_rows if r["r"] == 1),
        "stability_preserving_all_stable": all(r["stability_preserving"]["stable"] for r in seed_rows),
        "stability_preserving_all_stable_T_spread": all(r["stability_preserving"]["stable"]
                                                        for rows in spread.values() for r in rows),
        "lmi_bound_holds": all(not any("bound" in f for f in per["stability_preserving"]) for per in fails.values()),
        "configurations": len({tuple(r["on"]) for r in seed_rows}),
        "T_spreads": len(spread),
        "failures_T_spread": {name: {m: len(per[m]) for m in METHODS} for name, per in fails.items()},
        "scan_unstable_structured_truncation": scan["unstable_counts"]["structured"],
        "scan_unstable_structured_spa": scan["unstable_counts"]["structured_spa"],
        "scan_reductions_per_method": scan["reductions_per_method"],
        "scan_lmi_stable": f"{scan['lmi_stable_on_those']}/{scan['lmi_checked']}",
        "integrating_case_handled": integ["handled"],
        "integrating_spa_stable_only_accepted": integ["spa_stable_only_call"] == "ok",
        "self_check_by_hand_vs_library": self_check,
        "runtime_s": time.perf_counter() - start,
    }
    record = {"summary": summary, "seed": seed_rows, "spread": spread, "failures": fails, "r1_losses": losses,
              "integrating": integ, "scan": scan, "k_L": K_L, "orders": list(ORDERS),
              "definitions": {
                  "hinf": "plantwise.reduce.hinf_norm(full - reduced), refined log grid; inf when the reduced model "
                          "is unstable (linf_grid keeps the grid value, the sup over the imaginary axis)",
                  "exact": "r equals the 2 states per boiler on: nothing reduced; a structured method counts as below "
                           f"naive when its error <= max(naive, {EXACT_RTOL:g} ||G||_inf)",
                  "global": "balanced truncation of the whole global model to r + 1 states (the header's)",
                  "integrating_hinf": "G = G_s + D + R/s; finite iff R_r = R, then ||G_s - G_r,s + D - D_r||_inf"}}
    path = args.output / f"parallel_boilers{suffix}.json"
    path.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"wrote {path}, " + ", ".join(str(p) for p in paths))
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
