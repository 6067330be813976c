"""Historian data and dead time (issue 24): a month-like record screened, delays found, feedback tested.

**Historian.** One boiler house of the demo plant (:func:`plantwise.workflows.network_spec`)
runs under pressure control for ``--samples`` seconds (10^6; 10^5 with ``--quick``): set points
step every 100-400 s and the demand drifts, except in quiet stretches of 2000-5000 s where nobody
moves anything. :func:`plantwise.workflows.historian_demo.historian_record` writes the record as
a historian export (Parquet, a date-time column) after injecting into the measurements: gaps
(rows missing, 2-600 s), sensors off line (NaN, 5-300 s), frozen sensors (the last value
repeated, 100-2000 s), outliers (single samples 15-60 robust standard deviations of the
channel's first differences off), and a fuel valve saturated at the largest fuel of the record
(300-1500 s). :func:`plantwise.data.read_historian` splits the record at the gaps,
:func:`plantwise.data.screen` (default settings) lists the defects, and the plant model is
identified (the closed-loop demo's SSARX settings, merged over the segments) from the screened
data with the defects cut out (``Screening.exclude``, a margin of 20 samples), from the record
with its defects left in, and from the clean record; each is validated on the demo's noise-free
held-out step test (median fit over the plant outputs).

A defect counts as found when a reported defect of its kind (and channel) overlaps it; a
reported defect that overlaps no injected one of its kind is a false flag.

**Delays.** A first-order-plus-dead-time unit, y(t) = 0.8 y(t-1) + 0.4 u(t-1-d) + v(t) with
ARX noise v, 1000 samples, d in {0, 3, 7, 12, 20}, SNR 10, 20 and 30 dB, open loop and under a
proportional controller (u = r - 0.3 y); ``--runs`` runs per case (100; 20 with ``--quick``):
:func:`plantwise.identify.estimate_delay` (the least-squares search over 0..25). Then the demo
plant (two houses) with transport delays of 1-3 s in its pipes: the delay of every pipe found
from a closed-loop record, and the plant-wide model (delays absorbed as states) against a
sample-by-sample co-simulation of the units with their own delays.

**Feedback.** :func:`plantwise.identify.feedback_test` (level 0.01) on every unit of the
closed-loop demo (power: all its units are in loops), ``--runs`` records of 5000 samples; and
on the demo's boilers simulated alone from exogenous fuel and pressure steps (no feedback: the
false-alarm rate against its level 0.05 and the binomial 99 % bounds), 4 x ``--runs`` runs.

Writes ``historian.png`` and ``historian.json`` under ``examples/output/historian/``.

Last line printed: one JSON object with ``samples`` (per signal), ``defects_found_frac`` and
``false_flag_frac`` (over every kind, gaps included), ``fit_screened``, ``fit_clean`` and
``fit_raw`` (median validation fit in % of the plant identified from the screened, the clean and
the unscreened record), ``delay_exact_frac_20db`` (open and closed loop, every delay),
``feedback_power``, ``feedback_false_alarm``, ``feedback_false_alarm_bounds``, ``pipe_delays_exact``,
``cosim_max_err``, and ``screening`` (found and false flags per kind) and ``delay_table``.

Usage: ``python examples/historian.py [--quick] [--samples N] [--runs R] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from plantwise.data import IOData, read_historian, screen  # noqa: E402
from plantwise.errors import PlantwiseWarning  # noqa: E402
from plantwise.identify import estimate_delay, feedback_test  # noqa: E402
from plantwise.plant import read_plant  # noqa: E402
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure  # noqa: E402
from plantwise.workflows import write_demo  # noqa: E402
from plantwise.workflows.settings import read_settings  # noqa: E402
from plantwise.workflows.historian_demo import historian_record  # noqa: E402
from plantwise.workflows.steam_network import (  # noqa: E402
    _noise_std, _steps, closed_loop_record, network_spec, steam_network,
)
from plantwise.workflows.steam_network import _units as true_units  # noqa: E402
from plantwise.workflows.steps import assemble, boundary_datasets, identify_unit, read_experiment, validate  # noqa: E402

MARGIN = 20
KINDS = ("gap", "frozen", "saturation", "outlier", "quiet")


# ----------------------------------------------------------------------------- the historian record
def evaluate(log: list[dict], segmentation, screening) -> dict[str, dict[str, float]]:
    """Found and false flags per kind, on the record's sample grid."""
    seg_start = [int(round((s.tstart - segmentation.segments[0].tstart))) for s in segmentation.segments]
    t0 = segmentation.segments[0].tstart
    reported = [{"kind": "gap", "channel": None, "start": int(round(e.time - t0)),
                 "stop": int(round(e.time - t0)) + e.samples} for e in segmentation.events if e.kind == "gap"]
    for d in screening.defects:
        offset = seg_start[d.experiment]
        reported.append({"kind": d.kind, "channel": d.channel, "start": offset + d.start, "stop": offset + d.stop})

    def overlaps(a: dict, b: dict) -> bool:
        same = a["kind"] == "gap" or a["channel"] is None or b["channel"] is None or a["channel"] == b["channel"]
        return same and a["start"] < b["stop"] + 1 and b["start"] < a["stop"] + 1

    table = {}
    for kind in KINDS:
        injected = [x for x in log if x["kind"] == kind]
        flagged = [x for x in reported if x["kind"] == kind]
        found = sum(any(overlaps(x, f) for f in flagged) for x in injected)
        false = sum(not any(overlaps(f, x) for x in injected) for f in flagged)
        table[kind] = {"injected": len(injected), "found": found, "reported": len(flagged), "false": false}
    return table


def identified_fit(plant, settings, experiments: list[IOData], validation: IOData) -> float:
    names = list(settings.identification)
    boundary = [boundary_datasets(plant, d, names) for d in experiments]
    units = {n: identify_unit(n, settings.identification[n], [b[n] for b in boundary]) for n in names}
    return validate(assemble(plant, units), validation).median_fit


def historian_case(n: int, folder: Path, seed: int = 0) -> dict:
    spec = network_spec(houses=1, seed=seed)
    paths = write_demo(folder / "demo", houses=1, seed=seed, n_samples=1000, closed_loop=True)
    plant = read_plant(paths["plant"])
    settings = read_settings(paths["plant"], plant)
    validation = read_experiment(paths["validation"], plant)
    damaged, log, clean = historian_record(spec, n, seed=seed)
    path = folder / "historian.parquet"
    damaged.to_parquet(path)
    seg = read_historian(path, list(clean.input_names), list(clean.output_names), Ts=1.0, min_samples=200)
    found = screen(seg.data)
    table = evaluate(log, seg, found)
    screened = found.exclude(seg.data, margin=MARGIN, min_samples=200)
    raw = seg.data
    fits = {"screened": identified_fit(plant, settings, list(screened.experiments), validation),
            "clean": identified_fit(plant, settings, [clean], validation),
            "raw": identified_fit(plant, settings, list(raw.experiments), validation)}
    return {"table": table, "fits": fits, "segments": len(seg.segments), "experiments_screened":
            screened.n_experiments, "kept_frac": screened.n_samples / n, "events": seg.table(),
            "screening": found.table(), "trace": (clean, damaged, found, seg)}


# ----------------------------------------------------------------------------- delays
def fopdt(delay: int, snr_db: float, closed: bool, gen: np.random.Generator, n: int = 1000) -> IOData:
    r = np.repeat(gen.choice([-1.0, 1.0], n // 4 + 1), 4)[:n]
    x = np.zeros(n)
    u0 = r.copy()
    for t in range(1, n):
        x[t] = 0.8 * x[t - 1] + (0.4 * u0[t - 1 - delay] if t - 1 - delay >= 0 else 0.0)
    e = gen.standard_normal(n) * np.std(x) / 10 ** (snr_db / 20)
    v = np.zeros(n)
    for t in range(n):
        v[t] = (0.8 * v[t - 1] if t else 0.0) + e[t]
    x, y, u = np.zeros(n), np.zeros(n), np.zeros(n)
    for t in range(n):
        if t:
            x[t] = 0.8 * x[t - 1] + (0.4 * u[t - 1 - delay] if t - 1 - delay >= 0 else 0.0)
        y[t] = x[t] + v[t]
        u[t] = r[t] - (0.3 * y[t] if closed else 0.0)
    return IOData(y, u)


def delay_case(runs: int, seed: int = 1) -> dict:
    gen = np.random.default_rng(seed)
    table = {}
    for closed in (False, True):
        for snr in (10, 20, 30):
            for delay in (0, 3, 7, 12, 20):
                hits = [estimate_delay(fopdt(delay, snr, closed, gen), max_delay=25).delay == delay
                        for _ in range(runs)]
                table[f"{'closed' if closed else 'open'} {snr} dB d={delay}"] = float(np.mean(hits))
    at20 = [v for k, v in table.items() if " 20 dB " in k]
    return {"table": table, "exact_20db": float(np.mean(at20))}


def cosimulate(plant, spec, w: np.ndarray) -> np.ndarray:
    """Each unit stepped on its own as its ARX difference equation, its dead time a look-up in the history
    of its inputs (nothing absorbed); units with feedthrough (nk = 0) wait for their current inputs."""
    units = {n: plant[n] for n in plant.active_submodels}
    models = true_units(spec)
    outputs = {o: plant.outputs[o][0].source for o in plant.outputs}
    sources = set(plant.inputs) | {f"{n}.{o}" for n, u in units.items() for o in u.outputs}
    history = {f"{n}.{s}": [] for n, u in units.items() for s in u.inputs}
    past_y = {f"{n}.{o}": [] for n, u in units.items() for o in u.outputs}
    inputs = list(plant.inputs)

    def input_now(unit: str, signal: str, value: dict) -> float | None:
        total = 0.0
        for term in plant.connections[f"{unit}.{signal}"]:
            matched = [k for k in sources if _match(term.source, k)]
            if any(k not in value for k in matched):
                return None
            total += term.gain * sum(value[k] for k in matched)
        return total

    out = np.zeros((w.shape[0], len(outputs)))
    for t in range(w.shape[0]):
        value = {name: w[t, k] for k, name in enumerate(inputs)}
        pending = list(units)
        while pending:
            done = []
            for n in pending:
                u, m = units[n], models[n]
                now = {s: input_now(n, s, value) for s, nk in zip(u.inputs, m.nk) if nk == 0}
                if any(v is None for v in now.values()):
                    continue
                y_past = past_y[f"{n}.{u.outputs[0]}"]
                acc = -sum(m.a[i] * y_past[-i] for i in range(1, len(m.a)) if i <= len(y_past))
                for s, b, nk in zip(u.inputs, m.b, m.nk):
                    h = history[f"{n}.{s}"]
                    for i in range(len(b)):
                        lag = nk + i
                        if lag == 0:
                            acc += b[i] * now[s]
                        elif lag <= len(h):
                            acc += b[i] * h[-lag]
                value[f"{n}.{u.outputs[0]}"] = acc
                done.append(n)
            if not done:
                raise RuntimeError("an algebraic loop in the co-simulation")
            pending = [n for n in pending if n not in done]
        for n, u in units.items():
            for s in u.inputs:
                history[f"{n}.{s}"].append(input_now(n, s, value))
            past_y[f"{n}.{u.outputs[0]}"].append(value[f"{n}.{u.outputs[0]}"])
        out[t] = [value[src] for src in outputs.values()]
    return out


def _match(pattern: str, name: str) -> bool:
    import fnmatch

    return fnmatch.fnmatchcase(name, pattern)


def pipe_case(n: int, seed: int = 2) -> dict:
    # Longer delays destabilize the pressure loops of this demo (the closed loop's pole radius 1.02 at 2-8 s).
    spec = network_spec(houses=2, seed=seed, pipe_delay=(1, 3))
    record = closed_loop_record(spec, n, seed=seed)
    plant = steam_network(spec)
    found = {}
    for h, true in spec.pipe_delay.items():
        local = boundary_datasets(plant, record, [f"{h}_pipe"])[f"{h}_pipe"]
        found[h] = (true, estimate_delay(local, input=["p_in", "p_out"], max_delay=15, na=1, nb=1).delay)
    w = np.random.default_rng(seed).standard_normal((400, len(plant.inputs)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        z = plant.global_model(sparse=False).simulate(w)
    reference = cosimulate(plant, spec, w)
    return {"pipes": found, "exact": all(t == f for t, f in found.values()),
            "cosim_max_err": float(np.max(np.abs(z - reference)) / np.max(np.abs(reference)))}


# ----------------------------------------------------------------------------- feedback
def feedback_case(runs: int, seed: int = 3) -> dict:
    spec = network_spec(houses=1, seed=seed)
    plant = steam_network(spec)
    names = list(plant.active_submodels)
    detected = []
    for k in range(runs):
        record = closed_loop_record(spec, 5000, seed=seed + 100 + k)
        local = boundary_datasets(plant, record, names)
        detected += [feedback_test(local[n]).feedback for n in names]
    gen = np.random.default_rng(seed)
    boilers = [n for n in names if "boiler" in n]
    alarms, level, trials = 0, 0.05, 4 * runs
    for k in range(trials):
        unit = plant[boilers[k % len(boilers)]].model
        ff = _steps(2000, 1.0, (20, 120), gen)
        p = _steps(2000, 0.01, (20, 120), gen)
        y = unit.simulate(np.column_stack([ff, p])) [:, 0] + _noise_std(spec, "boiler") * gen.standard_normal(2000)
        alarms += feedback_test(IOData(y, np.column_stack([ff, p])), alpha=level).feedback
    low, high = stats.binom.ppf([0.005, 0.995], trials, level) / trials
    return {"power": float(np.mean(detected)), "false_alarm": alarms / trials, "bounds": [float(low), float(high)],
            "trials": trials, "records": runs}


def figure(trace, output: Path) -> Path:
    plt = pyplot()
    clean, damaged, found, seg = trace
    fig, axes = plt.subplots(2, 1, figsize=(10, 6))
    span = slice(0, min(200_000, clean.n_samples))
    t = np.arange(clean.n_samples)[span] / 3600
    axes[0].plot(t, clean.u[span, 0], lw=0.5, label="fuel h1b1 (clean)")
    axes[0].plot(t, clean.u[span, -1] / 20, lw=0.5, label="demand / 20")
    axes[0].set_ylabel("input")
    axes[0].legend(loc="upper right")
    start = seg.segments[0].tstart
    for d in found.defects:
        a = (seg.segments[d.experiment].tstart - start + d.start) / 3600
        if a < t[-1]:
            axes[1].axvspan(a, a + max(d.samples, 60) / 3600, color={"frozen": "C0", "saturation": "C1", "outlier": "C3",
                                                                    "quiet": "C2"}[d.kind], alpha=0.4)
    for e in seg.events:
        a = (e.time - start) / 3600
        if e.kind == "gap" and a < t[-1]:
            axes[1].axvspan(a, a + max(e.samples, 60) / 3600, color="k", alpha=0.4)
    axes[1].set_xlim(t[0], t[-1])
    axes[1].set_xlabel("hours")
    axes[1].set_title("flagged: gaps (black), frozen (blue), saturation (orange), outliers (red), quiet (green)")
    return save_figure(fig, output / "historian.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="10^5 samples and 20 runs instead of 10^6 and 100")
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args(argv)
    n = args.samples or (100_000 if args.quick else 1_000_000)
    runs = args.runs or (20 if args.quick else 100)
    args.output.mkdir(parents=True, exist_ok=True)

    hist = historian_case(n, args.output)
    print(hist["events"])
    print(hist["screening"])
    print(f"{'kind':<11} {'injected':>8} {'found':>6} {'reported':>8} {'false':>6}")
    for kind, row in hist["table"].items():
        print(f"{kind:<11} {row['injected']:>8} {row['found']:>6} {row['reported']:>8} {row['false']:>6}")
    print(f"validation fit: screened {hist['fits']['screened']:.2f} %, clean {hist['fits']['clean']:.2f} %, "
          f"unscreened {hist['fits']['raw']:.2f} % ({hist['experiments_screened']} experiments after screening, "
          f"{100 * hist['kept_frac']:.1f} % of the samples kept)")
    delays = delay_case(runs)
    for case, frac in delays["table"].items():
        print(f"delay {case:<24} exact {frac:.3f}")
    pipes = pipe_case(20_000 if args.quick else 100_000)
    print(f"pipes (true, found): {pipes['pipes']}; plant model vs co-simulation: {pipes['cosim_max_err']:.2e}")
    fb = feedback_case(max(5, runs // 4))
    print(f"feedback: power {fb['power']:.3f} over {fb['records']} closed-loop records; false alarms "
          f"{fb['false_alarm']:.3f} at level 0.05 (99 % bounds {fb['bounds']}) over {fb['trials']} open-loop runs")
    total_injected = sum(r["injected"] for r in hist["table"].values())
    total_reported = sum(r["reported"] for r in hist["table"].values())
    summary = {
        "samples": n,
        "defects_found_frac": sum(r["found"] for r in hist["table"].values()) / max(total_injected, 1),
        "false_flag_frac": sum(r["false"] for r in hist["table"].values()) / max(total_reported, 1),
        "fit_screened": hist["fits"]["screened"],
        "fit_clean": hist["fits"]["clean"],
        "fit_raw": hist["fits"]["raw"],
        "delay_exact_frac_20db": delays["exact_20db"],
        "feedback_power": fb["power"],
        "feedback_false_alarm": fb["false_alarm"],
        "feedback_false_alarm_bounds": fb["bounds"],
        "pipe_delays_exact": pipes["exact"],
        "cosim_max_err": pipes["cosim_max_err"],
        "screening": hist["table"],
        "delay_table": delays["table"],
    }
    path = figure(hist["trace"], args.output)
    (args.output / "historian.json").write_text(json.dumps(summary, indent=2, default=str))
    print(f"figure: {path}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
