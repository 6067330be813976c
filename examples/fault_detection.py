"""Issue 13: fault detection and isolation on the boiler house, over Monte Carlo runs.

The plant is :func:`plantwise.workflows.boiler_house` (three boilers and a header, seed
Sec. 2.7) made strictly stable by the pressure-dependent consumer k_L = 100, sampled
with ZOH at Ts = 1 s. It is driven by random steps: fuel flow FF (level +-1, a switch
with probability 0.05 per sample) and steam demand SD (+-10, probability 0.03).

Measured signals and sensor noise (standard deviations), written down because the
per-unit residuals need each boiler's steam flow:

    FF 0.01, SD 0.3 (inputs, as measured), header.p 0.001, boiler1..3.SF 0.1 each.

Faults, each from sample 500 of a 1000-sample run (Ts = 1 s):

* ``pressure_bias``: header pressure sensor bias +0.01 (10 sensor standard deviations);
* ``fuel_gain``: boiler 2 fuel actuator gain loss of 20% (its FF input scaled by 0.8);
* ``pipe_drop``: boiler 3 pipe conductivity drop of 30% (K = 150 -> 105).

Detector: per-unit residuals (a Kalman predictor per unit driven by the measured
signals at its boundary, errors-in-variables noise model) with a two-sided CUSUM
(shift 1 sigma) per unit, and the plant-wide Kalman innovations with a chi-square test
on windows of 10 samples; total requested false-alarm rate 1e-3 per sample, whitening
calibrated on a separate fault-free record of 5000 samples. Isolation: structured
residual signatures scored over the diagnosis window (20 samples before, 40 after the
first alarm). Correct isolation: ``sensor:header.p``, ``unit:boiler2``, ``unit:boiler3``.

Figures: detection rate (alarm at or after the fault time), median detection delay in
samples, false alarms per 10^4 fault-free samples (the 100 fault-free runs and the
pre-fault parts of the faulty runs, after a 50-sample start-up), the ratio of the
observed to the requested rate, and the correct isolation rate.

Writes ``residuals.png`` and ``fault_detection.json`` under
``examples/output/fault_detection/``.

Last line printed: one JSON object with ``runs``, ``detection_rate_min``,
``median_delay_samples`` (fault -> delay), ``false_alarm_ratio`` and ``isolation_rate_min``.

Usage: ``python examples/fault_detection.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
from pathlib import Path

import numpy as np

from plantwise.detect import ChiSquareTest, CusumTest, Detector, plant_innovations, unit_residuals
from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure
from plantwise.workflows.boiler_house import BOILERS, boiler_house
from plantwise.workflows.demo import boiler_unit

TS, N, FAULT_AT, WARMUP = 0.2, 1000, 500, 50
RATE = 1e-3
SENSORS = {"FF": 0.01, "SD": 0.3, "header.p": 0.001, "boiler1.SF": 0.1, "boiler2.SF": 0.1, "boiler3.SF": 0.1}
MEASURED_OUT = ["header.p", "boiler1.SF", "boiler2.SF", "boiler3.SF"]
BIAS = 0.01
FAULTS = {"pressure_bias": "sensor:header.p", "fuel_gain": "unit:boiler2", "pipe_drop": "unit:boiler3"}


def measured_model(plant: Plant) -> StateSpace:
    """Global model from (FF, SD) to the measured outputs, states in the plant's order."""
    view = plant.copy()
    for name in list(view.outputs):
        view.remove_output(name)
    for k, name in enumerate(MEASURED_OUT):
        view.add_output(f"m{k}", name)
    return view.global_model(sparse=False)


def faulty_plant(fault: str) -> Plant:
    plant = boiler_house(Ts=TS)
    if fault == "fuel_gain":
        unit = boiler_unit(**BOILERS["boiler2"])
        unit = StateSpace(unit.A, np.asarray(unit.B) * [0.8, 1.0], unit.C, np.asarray(unit.D) * [0.8, 1.0],
                          Ts=None, input_names=unit.input_names, output_names=unit.output_names,
                          state_names=unit.state_names)
        plant.replace_submodel("boiler2", unit.discretize(TS))
    elif fault == "pipe_drop":
        params = dict(BOILERS["boiler3"], K=BOILERS["boiler3"]["K"] * 0.7)
        plant.replace_submodel("boiler3", boiler_unit(**params).discretize(TS))
    return plant


def steps(n: int, level: float, p_switch: float, rng: np.random.Generator) -> np.ndarray:
    flips = rng.random(n) < p_switch
    sign = np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0) * rng.choice([-1.0, 1.0])
    return level * sign


def simulate(models: dict[str, StateSpace], fault: str | None, rng: np.random.Generator, n: int = N) -> np.ndarray:
    """Measured signals (n, 6) in the order of SENSORS; the fault acts from FAULT_AT."""
    u = np.column_stack([steps(n, 1.0, 0.01, rng), steps(n, 10.0, 0.006, rng)])
    nominal = models["nominal"]
    if fault in (None, "pressure_bias"):
        y = nominal.simulate(u)
    else:
        y1, x1 = nominal.simulate(u[:FAULT_AT], return_states=True)
        x0 = nominal.A @ x1[-1] + nominal.B @ u[FAULT_AT - 1]
        y2 = models[fault].simulate(u[FAULT_AT:], x0=x0)
        y = np.vstack([y1, y2])
    s = np.column_stack([u, y])
    if fault == "pressure_bias":
        s[FAULT_AT:, 2] += BIAS
    return s + rng.standard_normal(s.shape) * np.array(list(SENSORS.values()))


def build_detector(plant: Plant, rng: np.random.Generator) -> Detector:
    units = unit_residuals(plant, SENSORS)
    generator = units.stack(plant_innovations(plant, SENSORS))
    tests = [CusumTest(shift=1.0, groups=units.groups), ChiSquareTest(window=10, groups=("plant",))]
    detector = Detector(generator, tests, false_alarm_rate=RATE, diagnosis_window=40, lookback=20, warmup=WARMUP)
    models = {"nominal": measured_model(plant)}
    detector.calibrate(simulate(models, None, rng, n=5000))
    return detector


def evaluate(runs: int, seed: int = 2026) -> dict:
    rng = np.random.default_rng(seed)
    plant = boiler_house(Ts=TS)
    models = {"nominal": measured_model(plant)}
    models.update({f: measured_model(faulty_plant(f)) for f in ("fuel_gain", "pipe_drop")})
    detector = build_detector(plant, rng)
    false_alarms, clean_samples = 0, 0
    for _ in range(runs):
        result = detector.run(simulate(models, None, rng))
        false_alarms += int(np.sum(result.alarm_indices() >= WARMUP))
        clean_samples += N - WARMUP
    table, example = {}, {}
    for fault, truth in FAULTS.items():
        delays, correct = [], 0
        for run in range(runs):
            result = detector.run(simulate(models, fault, rng))
            idx = result.alarm_indices()
            false_alarms += int(np.sum((idx >= WARMUP) & (idx < FAULT_AT)))
            clean_samples += FAULT_AT - WARMUP
            after = idx[idx >= FAULT_AT]
            if after.size:
                delays.append(int(after[0] - FAULT_AT))
                diag = next((d for d in result.diagnoses if d.alarm_index >= FAULT_AT), None)
                correct += int(diag is not None and diag.best == truth)
            if run == 0:
                example[fault] = result
        table[fault] = {
            "detection_rate": len(delays) / runs,
            "median_delay_samples": float(np.median(delays)) if delays else None,
            "isolation_rate": correct / runs,
        }
    observed = false_alarms / clean_samples
    return {
        "table": table,
        "false_alarms_per_1e4": 1e4 * observed,
        "requested_per_1e4": 1e4 * RATE,
        "false_alarm_ratio": observed / RATE,
        "fault_free_samples": clean_samples,
        "thresholds": detector.describe()["thresholds"],
        "_examples": example,
        "_residual_names": detector.generator.residuals,
    }


def residual_figure(summary: dict, folder: Path) -> Path | None:
    try:
        plt = pyplot()
    except ImportError:
        return None
    names = summary["_residual_names"]
    fig, axes = plt.subplots(len(FAULTS), 1, figsize=(9, 8), sharex=True)
    for ax, (fault, result) in zip(axes, summary["_examples"].items()):
        for j, name in enumerate(names[:4]):
            ax.plot(result.residuals[:, j], lw=0.7, label=name)
        ax.axvline(FAULT_AT, color="k", ls="--", lw=1)
        for a in result.alarms:
            ax.axvline(a.index, color="r", alpha=0.3, lw=0.8)
        ax.set_ylabel("whitened residual")
        ax.set_title(fault)
        ax.set_ylim(-15, 15)
    axes[0].legend(ncol=4, fontsize=8)
    axes[-1].set_xlabel("sample")
    fig.tight_layout()
    return save_figure(fig, folder / "residuals.png")


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="20 runs per fault")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (20 if args.quick else 100)
    summary = evaluate(runs)
    figure = residual_figure(summary, args.output)
    print(f"boiler house, {runs} Monte Carlo runs per fault; requested false-alarm rate {RATE:g} per sample")
    print(f"{'fault':<15}{'detected':>10}{'median delay':>14}{'isolated':>10}")
    for fault, row in summary["table"].items():
        print(f"{fault:<15}{row['detection_rate']:>10.2f}{row['median_delay_samples']:>14}{row['isolation_rate']:>10.2f}")
    print(f"false alarms per 10^4 fault-free samples: {summary['false_alarms_per_1e4']:.2f} "
          f"(requested {summary['requested_per_1e4']:.2f}; {summary['fault_free_samples']} samples)")
    record = {k: v for k, v in summary.items() if not k.startswith("_")}
    (args.output / "fault_detection.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    if figure is not None:
        print(f"figure: {figure}")
    table = summary["table"]
    print_headline({
        "runs": runs,
        "detection_rate_min": min(r["detection_rate"] for r in table.values()),
        "median_delay_samples": {f: r["median_delay_samples"] for f, r in table.items()},
        "false_alarm_ratio": round(summary["false_alarm_ratio"], 3),
        "isolation_rate_min": min(r["isolation_rate"] for r in table.values()),
    })


if __name__ == "__main__":
    main()
