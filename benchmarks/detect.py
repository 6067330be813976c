"""Time residual generation and change tests for a 1,000-submodel plant at 10^5 samples.

The plant is a chain of ``--units`` (1000) second-order units (``x1+ = 0.9 x1 + 0.1 u``,
``x2+ = 0.05 x1 + 0.95 x2``, output x2, unit static gain), unit i fed by
``0.5 feed + 0.5 unit_{i-1}.level``; the feed and every level are measured with
noise 0.01. Data: one random-step feed, ``--samples`` (10^5; ``--quick`` 10^4) samples
simulated with the sparse global model. The detector: per-unit residuals (1000
Kalman predictors, 2000 states in one sparse bank), a two-sided CUSUM per unit, a
chi-square test on windows of 10 samples and a GLR variance test (window 20) per
unit, false-alarm rate 1e-3 per sample in total, isolation after every alarm episode.

Measured, side by side on the same record: the per-sample loop (``Detector.update``
for every sample, the streaming path) and the block run (``Detector.run``: residual
bank and tests in compiled loops per unit and statistic, without and with every test
statistic kept), in samples per second; whether both give the same alarms (sample,
test, residual); the largest residual difference of the block filter from the
per-sample recursion; set-up time (1000 Riccati equations, whitening, thresholds);
the residual filter alone; alarms per 10^4 samples. The plant-wide Kalman filter is
left out (a dense 2000-state filter costs 4 x 10^6 flops a sample; it is timed on the
boiler house in the example).

Writes ``<output>/detect.json`` (default ``benchmarks/results``; ``detect_quick.json``
with ``--quick``) and a bar chart under ``<output>/detect/``.

Last line printed: one JSON object with ``units``, ``samples``, ``setup_s``, ``run_s``,
``samples_per_second`` (block run), ``residual_samples_per_second``, ``alarms_per_1e4``,
``per_sample_samples_per_second``, ``statistics_samples_per_second``, ``detect_speedup``
(block / per-sample samples per second, side by side), ``speedup_vs_issue_20_baseline``
(block samples per second over the 806.8 of the per-sample loop when issue 20 was filed),
``same_alarms`` and ``residual_max_difference``. Both block runs follow a short warm-up
run that compiles (or loads from the cache) the compiled loops.

Usage::

    python benchmarks/detect.py --quick
    python benchmarks/detect.py --output benchmarks/results
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import platform
import time

import numpy as np

from plantwise.detect import ChiSquareTest, CusumTest, Detector, GLRVarianceTest, unit_residuals
from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

NOISE = 0.01
RATE = 1e-3
# Samples per second of the per-sample loop at 1,000 units and 10^5 samples when issue 20 was
# filed (benchmarks/results/detect.json at commit 153224a).
ISSUE_20_BASELINE = 806.8


def chain_plant(units: int) -> Plant:
    unit = StateSpace([[0.9, 0.0], [0.05, 0.95]], [[0.1], [0.0]], [[0.0, 1.0]],
                      input_names=["inflow"], output_names=["level"])
    plant = Plant("chain", Ts=1.0)
    plant.add_input("feed")
    for i in range(units):
        plant.add_submodel(f"u{i}", unit)
        plant.connect(f"u{i}.inflow", "feed" if i == 0 else {"feed": 0.5, f"u{i - 1}.level": 0.5})
    for i in range(units):
        plant.add_output(f"l{i}", f"u{i}.level")
    return plant


def record(plant: Plant, samples: int, rng: np.random.Generator) -> np.ndarray:
    feed = np.where(np.cumsum(rng.random(samples) < 0.02) % 2 == 0, 1.0, -1.0)
    levels = plant.global_model(sparse=True).simulate(feed[:, None])
    s = np.column_stack([feed, levels])
    return s + NOISE * rng.standard_normal(s.shape)


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="10^4 samples")
    parser.add_argument("--units", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=None)
    args = parser.parse_args()
    samples = args.samples or (10_000 if args.quick else 100_000)
    rng = np.random.default_rng(0)
    plant = chain_plant(args.units)
    sensors = {"feed": NOISE, **{f"u{i}.level": NOISE for i in range(args.units)}}

    start = time.perf_counter()
    generator = unit_residuals(plant, sensors)
    detector = Detector(generator, [CusumTest(1.0), ChiSquareTest(window=10), GLRVarianceTest(window=20)],
                        false_alarm_rate=RATE, warmup=100)
    setup = time.perf_counter() - start

    signals = record(plant, samples, rng)
    order = [1 + int(name[1:].split(".")[0]) if name != "feed" else 0 for name in generator.signals]
    signals = signals[:, order]

    start = time.perf_counter()
    generator.run(signals[: min(samples, 20_000)])
    filter_rate = min(samples, 20_000) / (time.perf_counter() - start)
    check = min(samples, 2000)
    r_block, _ = generator.run(signals[:check])
    x, r_step = generator.initial_state(), np.empty_like(r_block)
    for k in range(check):
        x, r_step[k] = generator.step(x, signals[k])
    residual_diff = float(np.max(np.abs(r_block - r_step)))

    detector.run(signals[:500], statistics=True)  # compiles (or loads) the loops of both runs
    start = time.perf_counter()
    result = detector.run(signals, statistics=False)
    run = time.perf_counter() - start
    alarms = int(np.sum(result.alarm_indices() >= 100))

    start = time.perf_counter()
    detector.run(signals, statistics=True)
    run_stats = time.perf_counter() - start

    detector.reset()
    start = time.perf_counter()
    streamed = []
    for row in signals:
        streamed += detector.update(row)
    per_sample = time.perf_counter() - start
    key = [(a.index, a.test, a.signal) for a in result.alarms]
    same = key == [(a.index, a.test, a.signal) for a in streamed] and len(detector.diagnoses) == len(result.diagnoses)

    summary = {
        "units": args.units,
        "samples": samples,
        "setup_s": round(setup, 3),
        "run_s": round(run, 3),
        "samples_per_second": round(samples / run, 1),
        "residual_samples_per_second": round(filter_rate, 1),
        "alarms_per_1e4": round(1e4 * alarms / (samples - 100), 3),
        "per_sample_samples_per_second": round(samples / per_sample, 1),
        "statistics_samples_per_second": round(samples / run_stats, 1),
        "detect_speedup": round(per_sample / run, 1),
        "speedup_vs_issue_20_baseline": round(samples / run / ISSUE_20_BASELINE, 1),
        "same_alarms": bool(same),
        "residual_max_difference": residual_diff,
    }
    record_doc = {
        **summary,
        "requested_alarms_per_1e4": 1e4 * RATE,
        "diagnoses": len(result.diagnoses),
        "tests": ["cusum(shift=1)", "chi2(window=10)", "glr_variance(window=20)"],
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    name = "detect_quick.json" if args.quick else "detect.json"
    (args.output / name).write_text(json.dumps(record_doc, indent=1) + "\n", encoding="utf-8")
    try:
        plt = pyplot()

        fig, ax = plt.subplots(figsize=(5, 3))
        ax.bar(["per-sample loop", "block, statistics kept", "block", "residuals only"],
               [samples / per_sample, samples / run_stats, samples / run, filter_rate])
        ax.set_yscale("log")
        ax.tick_params(axis="x", labelsize=7)
        ax.set_ylabel("samples / s")
        ax.set_title(f"{args.units} submodels")
        fig.tight_layout()
        save_figure(fig, args.output / "detect" / ("throughput_quick.png" if args.quick else "throughput.png"))
    except ImportError:
        pass
    print(f"{args.units} submodels, {samples} samples: set-up {setup:.2f} s; block run {run:.2f} s "
          f"({samples / run:.0f} samples/s; {samples / run_stats:.0f} with statistics kept; residual filter "
          f"alone {filter_rate:.0f} samples/s), per-sample loop {per_sample:.2f} s ({samples / per_sample:.0f} "
          f"samples/s): speed-up {per_sample / run:.1f}, same alarms {same}, residuals within {residual_diff:.1e}; "
          f"{alarms} alarms ({summary['alarms_per_1e4']} per 10^4, requested {1e4 * RATE:g})")
    print_headline(summary)


if __name__ == "__main__":
    main()
