"""The plant-wide job at scale: every step of ``run_workflow`` on the demo plant from 26 to 1,001 submodels (issue 20).

The plant is the demo steam network (:mod:`plantwise.workflows.steam_network`) at ``--sizes``
boiler houses (5, 20, 50 and 200: 26 to 1,001 submodels; ``--quick`` 5 and 20), with two
estimation experiments of ``--samples`` samples (10,000; ``--quick`` 3,000), a held-out
validation experiment and a monitoring segment, written as Parquet. Each size runs in two fresh
child processes of this script: one writes the data (not counted), the other runs the whole job
(store in SQLite, report included unless ``--no-report``) and reports the seconds of every step
(the keys of ``RunResult.timings``: ``read``, ``identify`` (with the store writes of the units),
``assemble`` (with the Monte Carlo uncertainty), ``reduce``, ``validate``, ``detect``,
``report``), the peak resident memory of the process over the run (``ru_maxrss``) and the largest
resident memory sampled during each step. A size whose run takes longer than ``--timeout``
seconds is stopped and recorded as ``"timeout"``, with the steps it finished and the one it was
in. The growth exponent of a step is the least-squares slope of log(seconds) against
log(submodels) over the sizes at which the step finished (also before a timeout); steps under
0.05 s at every size, or measured at fewer than two sizes, have none (listed as skipped).

``--baseline-commit`` (default ``153224a``; skipped under ``--quick`` unless ``--baseline`` or
``--baseline-commit`` is given) unpacks that commit with ``git archive`` into a temporary folder
and runs the ``--baseline-houses`` (10) demo there (``PYTHONPATH=<folder>/src``), next to the
working tree on the same data: each commit writes its own description (the settings keys
changed) and the data files of both are checked to be equal. ``--dask`` runs the largest size
(or ``--dask-houses``) on a ``LocalCluster`` of one and of two single-threaded worker processes
and reads the workers' memory before and after the run (and their peak, ``ru_maxrss``).

The issue's other figures are collected from ``benchmarks/results/hinf_norm.json`` and
``benchmarks/results/detect.json`` when those files exist (else null).

Writes ``<output>/workflow_scale.json`` (``workflow_scale_quick.json`` with ``--quick``) and the
log-log figure of seconds per step (and peak memory) against submodels under
``<output>/workflow_scale/``. The machine is shared: the figures are single runs.

Last line printed: one JSON object with ``houses``, ``submodels``, ``seconds_by_size`` (whole
run per size in houses, or ``"timeout"``/``"failed"``), ``peak_mb_by_size``, ``step_exponents``
(null for a skipped step), ``max_exponent_except_reduce``, ``reduce_exponent``,
``speedup_vs_153224a_10_houses`` (seconds at the base commit over seconds now; null when not
run), ``dask_speedup_2_vs_1`` (whole run, one worker over two; null without ``--dask``),
``hinf_max_rel_diff_vs_slycot``, ``hinf_speedup_vs_grid`` and ``detect_speedup``.

Usage::

    python benchmarks/workflow_scale.py --quick
    python benchmarks/workflow_scale.py --dask
    python benchmarks/workflow_scale.py --sizes 5 10 --baseline --output /tmp/scale
"""

from __future__ import annotations

import sys

if sys.argv[1:2] != ["--child"]:
    # A child may run under an older checkout without the harness; its parent set its BLAS threads.
    from plantwise.scripting import single_threaded_blas

    single_threaded_blas()

import json
import os
import platform
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

ROLES = ("step_test", "routine", "validation", "monitoring")
BASE_COMMIT = "153224a"
MIN_STEP_S = 0.05
MB = 1024.0 * 1024.0
# The first word of the line run_workflow echoes at the end of each step.
STEP_OF_ECHO = {"read": "read", "identified": "identify", "assembled": "assemble", "reduced": "reduce",
                "validated": "validate", "fault": "detect", "report": "report"}


# ----------------------------------------------------------------------------- child processes
class _StepLog:
    """Closes a step at each line ``run_workflow`` echoes: its seconds and the largest resident memory sampled.

    Each closed step is appended to ``path`` at once, so a run stopped by its timeout still tells how far
    it came. Memory is sampled every ``interval`` seconds by a thread (psutil), if available.
    """

    def __init__(self, path: Path, interval: float = 0.02) -> None:
        import threading

        try:
            import psutil
        except ImportError:
            self._rss = None
        else:
            self._rss = psutil.Process().memory_info
        self.path = path
        self.seconds: dict[str, float] = {}
        self.peak_mb: dict[str, float] = {}
        self._peak = self._now()
        self._since = time.perf_counter()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._poll, args=(interval,), daemon=True)
        if self._rss is not None:
            self._thread.start()

    def _now(self) -> int:
        return 0 if self._rss is None else self._rss().rss

    def _poll(self, interval: float) -> None:
        while not self._done.wait(interval):
            self._peak = max(self._peak, self._now())

    def mark(self, line: str) -> None:
        step = STEP_OF_ECHO.get(line.split(" ", 1)[0])
        if step is None:
            return
        now, clock = self._now(), time.perf_counter()
        self.seconds[step] = clock - self._since
        if self._rss is not None:
            self.peak_mb[step] = max(self._peak, now) / MB
        self._peak, self._since = now, clock
        with self.path.open("a", encoding="utf-8") as out:
            out.write(json.dumps({"step": step, "seconds": self.seconds[step],
                                  "peak_mb": self.peak_mb.get(step)}) + "\n")

    def stop(self) -> None:
        self._done.set()


def _worker_memory() -> dict[str, float]:
    """Resident and peak memory of a Dask worker process, MB (run on the workers by ``client.run``)."""
    import resource

    import psutil

    return {"rss_mb": psutil.Process().memory_info().rss / MB,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def _child(spec: dict[str, Any]) -> None:
    """Write the demo data or run the job on it, as ``spec`` says; the figures go to ``spec["result"]`` as JSON.

    Runs under whichever ``plantwise`` is first on the path (the working tree or a base commit), so it
    uses only ``write_demo`` and ``run_workflow``, whose signatures both share.
    """
    import resource

    import plantwise
    from plantwise.workflows.run import run_workflow
    from plantwise.workflows.steam_network import write_demo

    folder = Path(spec["folder"])
    doc: dict[str, Any] = {"plantwise": str(Path(plantwise.__file__).parent)}
    if spec["task"] == "write":
        t = time.perf_counter()
        write_demo(folder / "data", houses=spec["houses"], seed=0, n_samples=spec["samples"], fmt="parquet")
        doc["write_s"] = time.perf_counter() - t
    else:
        data = folder / "data"
        client = cluster = None
        if spec.get("workers"):
            from dask.distributed import Client, LocalCluster

            cluster = LocalCluster(n_workers=spec["workers"], threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
            client.wait_for_workers(spec["workers"])
            doc["workers_before"] = client.run(_worker_memory)
        steps = _StepLog(Path(spec["result"]).with_suffix(".steps"))
        doc["peak_mb_before_run"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        result = run_workflow(data / "plant.toml", [data / "step_test.parquet", data / "routine.parquet"],
                              validation=data / "validation.parquet", monitoring=data / "monitoring.parquet",
                              store=folder / "out" / "models.db", output_dir=folder / "out", client=client,
                              report=spec["report"], echo=steps.mark)
        doc["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        steps.stop()
        doc["step_peak_mb"] = steps.peak_mb
        doc["timings"] = dict(result.timings)
        summary = result.summary()
        doc["summary"] = {k: summary[k] for k in ("submodels", "states_full", "states_reduced", "configurations",
                                                  "max_relative_reduction_error", "median_fit", "min_fit",
                                                  "alarms", "alarmed_units")}
        if client is not None:
            doc["workers_after"] = client.run(_worker_memory)
            client.close()
            cluster.close()
    Path(spec["result"]).write_text(json.dumps(doc, default=float), encoding="utf-8")


def _spawn(spec: dict[str, Any], timeout: float, pythonpath: Path | None = None) -> dict[str, Any]:
    """Run :func:`_child` in a new process group; ``{"status": "timeout"}`` when it outlives ``timeout``."""
    result = Path(spec["folder"]) / f"{spec['task']}-{spec.get('workers', 0)}.json"
    spec = {**spec, "result": str(result)}
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    Path(spec["folder"]).mkdir(parents=True, exist_ok=True)
    log = Path(spec["folder"]) / f"{spec['task']}-{spec.get('workers', 0)}.log"
    result.with_suffix(".steps").unlink(missing_ok=True)
    t = time.perf_counter()
    with log.open("w", encoding="utf-8") as err:
        child = subprocess.Popen([sys.executable, __file__, "--child", json.dumps(spec)], env=env,
                                 stdout=err, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            code = child.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)  # the child and its Dask workers, nothing else
            child.wait()
            return {"status": "timeout", "timeout_s": timeout, **_finished_steps(result.with_suffix(".steps"))}
        except BaseException:  # Ctrl-C: the child's own session does not get it
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
            raise
    if code != 0 or not result.exists():
        lines = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        return {"status": "failed", "error": lines[-1] if lines else f"exit code {code}"}
    return {"status": "ok", "wall_s": time.perf_counter() - t, **json.loads(result.read_text(encoding="utf-8"))}


def _finished_steps(path: Path) -> dict[str, Any]:
    """The steps a stopped run finished (seconds, peak MB) and the one it was in."""
    done = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()] if path.exists() else []
    order = list(dict.fromkeys(STEP_OF_ECHO.values()))
    last = order.index(done[-1]["step"]) if done else -1
    return {"finished_steps": {d["step"]: d["seconds"] for d in done},
            "finished_step_peak_mb": {d["step"]: d["peak_mb"] for d in done},
            "stopped_in": order[last + 1] if last + 1 < len(order) else None}


def _measure(folder: Path, houses: int, samples: int, timeout: float, report: bool,
             pythonpath: Path | None = None, workers: int = 0, write: bool = True) -> dict[str, Any]:
    """Write the ``houses`` demo into ``folder`` (unless ``write`` is False) and run the job on it."""
    entry: dict[str, Any] = {"houses": houses, "submodels": 5 * houses + 1}
    if write:
        written = _spawn({"task": "write", "folder": str(folder), "houses": houses, "samples": samples},
                         timeout, pythonpath)
        if written["status"] != "ok":
            return {**entry, "status": f"write {written['status']}", "error": written.get("error")}
        entry["write_s"] = written["write_s"]
    shutil.rmtree(folder / "out", ignore_errors=True)
    ran = _spawn({"task": "run", "folder": str(folder), "report": report, "workers": workers}, timeout, pythonpath)
    if ran["status"] == "ok":
        ran["total_s"] = sum(ran["timings"].values())
    return {**entry, **ran}


# ----------------------------------------------------------------------------- figures
def _step_seconds(run: dict[str, Any], step: str) -> float | None:
    """Seconds of ``step`` (or ``total``) in a run: all of a finished run, the finished steps of a stopped one."""
    if run["status"] == "ok":
        return run["total_s"] if step == "total" else run["timings"].get(step)
    return None if step == "total" else run.get("finished_steps", {}).get(step)


def _exponents(runs: list[dict[str, Any]], steps: list[str]) -> tuple[dict[str, float | None], list[str]]:
    """Least-squares slope of log(seconds) on log(submodels) per step (and ``total``), and the skipped steps.

    A step's points are the sizes at which it finished, including the finished steps of a run stopped
    by its timeout; a step with fewer than two points, or under :data:`MIN_STEP_S` at all of them, is
    skipped.
    """
    import numpy as np

    slopes: dict[str, float | None] = {}
    skipped = []
    for step in [*steps, "total"]:
        points = [(r["submodels"], s) for r in runs if (s := _step_seconds(r, step)) is not None]
        if len(points) < 2 or max(s for _, s in points) < MIN_STEP_S:
            slopes[step] = None
            skipped.append(step)
            continue
        n, seconds = np.array(points).T
        slopes[step] = float(np.polyfit(np.log(n), np.log(np.maximum(seconds, 1e-6)), 1)[0])
    return slopes, skipped


def _figure_from(path: Path, key: str) -> Any:
    """``key`` of a benchmark's results file (top level or its ``summary``), None if absent."""
    if not path.exists():
        return None
    doc = json.loads(path.read_text(encoding="utf-8"))
    for part in (doc, doc.get("summary") or {}):
        if isinstance(part, dict) and key in part:
            return part[key]
    return None


def _cell(run: dict[str, Any], step: str) -> str:
    if run["status"] == "timeout" and step in run.get("finished_steps", {}):
        return f"{run['finished_steps'][step]:10.2f}"
    if run["status"] == "timeout" and step not in ("total", run.get("stopped_in")):
        return f"{'-':>10}"
    if run["status"] != "ok":
        return f"{run['status']:>10}"
    value = run["total_s"] if step == "total" else run["timings"].get(step)
    return f"{'-':>10}" if value is None else f"{value:10.2f}"


def _table(runs: list[dict[str, Any]], steps: list[str], slopes: dict[str, float | None]) -> str:
    lines = [f"{'seconds':<14}" + "".join(f"{str(r['houses']) + ' h/' + str(r['submodels']):>10}" for r in runs)
             + f"{'exponent':>10}"]
    for step in [*steps, "total"]:
        slope = slopes.get(step)
        lines.append(f"{step:<14}" + "".join(_cell(r, step) for r in runs)
                     + (f"{'skipped':>10}" if slope is None else f"{slope:10.2f}"))
    lines.append(f"{'peak MB':<14}" + "".join(f"{r['peak_mb']:10.0f}" if r["status"] == "ok" else f"{'-':>10}"
                                            for r in runs))
    return "\n".join(lines)


def _plot(runs: list[dict[str, Any]], steps: list[str], path: Path) -> Path | None:
    from plantwise.scripting import pyplot, save_figure

    try:
        plt = pyplot()
    except ImportError:
        return None
    fig, (ax, mem) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for step in [*steps, "total"]:
        points = [(r["submodels"], s) for r in runs if (s := _step_seconds(r, step)) is not None]
        if points:
            ax.loglog(*zip(*points), "o-", label=step, lw=2.5 if step == "total" else 1.2)
    ax.set_xlabel("submodels")
    ax.set_ylabel("seconds")
    ax.set_title("run_workflow, seconds per step")
    ax.legend(fontsize=8)
    done = [r for r in runs if r["status"] == "ok"]
    n = [r["submodels"] for r in done]
    mem.loglog(n, [r["peak_mb"] for r in done], "o-", label="whole run (ru_maxrss)")
    for step in ("identify", "assemble", "reduce", "report"):
        points = [(r["submodels"], mb) for r in runs
                  if (mb := (r.get("step_peak_mb") or r.get("finished_step_peak_mb") or {}).get(step)) is not None]
        if points:
            mem.loglog(*zip(*points), ".--", label=f"during {step}")
    mem.set_xlabel("submodels")
    mem.set_ylabel("peak resident memory, MB")
    mem.legend(fontsize=8)
    return save_figure(fig, path)


# ----------------------------------------------------------------------------- the benchmark
def main() -> None:
    from plantwise.scripting import ScriptParser, default_output, print_headline

    parser = ScriptParser(__doc__, __file__, quick="5 and 20 houses, 3,000 samples, no baseline, at most 3 minutes")
    parser.add_argument("--sizes", type=int, nargs="+", default=None, metavar="HOUSES",
                        help="boiler houses per size (default 5 20 50 200; --quick 5 20)")
    parser.add_argument("--samples", type=int, default=None, help="samples per experiment (10000; --quick 3000)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per size (3600; --quick 75)")
    parser.add_argument("--no-report", action="store_true", help="skip the report step")
    parser.add_argument("--baseline", action="store_true", help="compare with the base commit under --quick too")
    parser.add_argument("--baseline-commit", default=None, help=f"the base commit (default {BASE_COMMIT})")
    parser.add_argument("--baseline-houses", type=int, default=10, help="houses of the comparison (10)")
    parser.add_argument("--dask", action="store_true", help="one against two Dask workers at the largest size")
    parser.add_argument("--dask-houses", type=int, default=None, help="houses of the Dask comparison")
    args = parser.parse_args()
    sizes = sorted(set(args.sizes or ([5, 20] if args.quick else [5, 20, 50, 200])))
    samples = args.samples or (3000 if args.quick else 10000)
    timeout = args.timeout or (75.0 if args.quick else 3600.0)
    report = not args.no_report
    base = args.baseline_commit or BASE_COMMIT
    with_baseline = not args.quick or args.baseline or args.baseline_commit is not None
    dask_houses = args.dask_houses or sizes[-1]

    repo = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    changed = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--", "src"], capture_output=True,
                             text=True)
    record: dict[str, Any] = {"commit": head.stdout.strip() or None, "src_changed": bool(changed.stdout.strip()),
                              "samples": samples, "timeout_s": timeout, "report": report,
                              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                                          "load_average_start": os.getloadavg()}}
    runs = []
    with tempfile.TemporaryDirectory(prefix="workflow-scale-") as tmp:
        root = Path(tmp)
        for houses in sizes:
            folder = root / f"houses-{houses}"
            run = _measure(folder, houses, samples, timeout, report)
            runs.append(run)
            print(f"{houses} houses ({run['submodels']} submodels): {run['status']}"
                  + (f", {run['total_s']:.1f} s, peak {run['peak_mb']:.0f} MB" if run["status"] == "ok" else ""),
                  flush=True)
            if houses != dask_houses or not args.dask:
                shutil.rmtree(folder, ignore_errors=True)

        speedup = None
        if with_baseline:
            record["baseline"] = _baseline(root / "baseline", base, args.baseline_houses, samples, timeout, report)
            speedup = record["baseline"].get("speedup")
            print(f"baseline {base} at {args.baseline_houses} houses: "
                  + (f"{record['baseline']['base']['total_s']:.1f} s then, "
                     f"{record['baseline']['current']['total_s']:.1f} s now, speed-up {speedup:.2f}"
                     if speedup is not None else str(record["baseline"].get("status"))), flush=True)

        dask_speedup = None
        if args.dask:
            folder = root / f"houses-{dask_houses}"
            record["dask"] = {"houses": dask_houses}
            for workers in (1, 2):
                record["dask"][f"workers_{workers}"] = _measure(folder, dask_houses, samples, timeout, report,
                                                                workers=workers, write=not folder.exists())
            one, two = record["dask"]["workers_1"], record["dask"]["workers_2"]
            if one["status"] == two["status"] == "ok":
                dask_speedup = one["total_s"] / two["total_s"]
                record["dask"].update({f"{step}_speedup": one["timings"][step] / two["timings"][step]
                                       for step in ("identify", "reduce")})
                record["dask"].update({f"worker_peak_mb_{k}": max(w["peak_mb"] for w in run["workers_after"].values())
                                       for k, run in ((1, one), (2, two))})
            print(f"Dask at {dask_houses} houses: 1 worker {one['status']}, 2 workers {two['status']}"
                  + ("" if dask_speedup is None else
                     f", speed-up {dask_speedup:.2f} (identify {record['dask']['identify_speedup']:.2f}, reduce "
                     f"{record['dask']['reduce_speedup']:.2f}); largest worker peak "
                     f"{record['dask']['worker_peak_mb_1']:.0f} MB with 1, "
                     f"{record['dask']['worker_peak_mb_2']:.0f} MB with 2"), flush=True)

    seen = {step for r in runs for step in (r.get("timings") or r.get("finished_steps") or {})}
    order = list(dict.fromkeys(STEP_OF_ECHO.values()))
    steps = [s for s in order if s in seen] + sorted(seen - set(order))
    slopes, skipped = _exponents(runs, steps)
    step_slopes = {s: slopes[s] for s in steps}
    others = [v for s, v in step_slopes.items() if s != "reduce" and v is not None]
    results = default_output(__file__)
    headline = {
        "houses": sizes,
        "submodels": [5 * h + 1 for h in sizes],
        "seconds_by_size": {str(r["houses"]): round(r["total_s"], 2) if r["status"] == "ok" else r["status"]
                            for r in runs},
        "peak_mb_by_size": {str(r["houses"]): round(r["peak_mb"], 1) if r["status"] == "ok" else None for r in runs},
        "step_exponents": {s: None if v is None else round(v, 3) for s, v in step_slopes.items()},
        "max_exponent_except_reduce": round(max(others), 3) if others else None,
        "reduce_exponent": None if step_slopes.get("reduce") is None else round(step_slopes["reduce"], 3),
        "speedup_vs_153224a_10_houses": None if speedup is None else round(speedup, 3),
        "dask_speedup_2_vs_1": None if dask_speedup is None else round(dask_speedup, 3),
        "hinf_max_rel_diff_vs_slycot": _figure_from(results / "hinf_norm.json", "hinf_max_rel_diff_vs_slycot"),
        "hinf_speedup_vs_grid": _figure_from(results / "hinf_norm.json", "hinf_speedup_vs_grid"),
        "detect_speedup": _figure_from(results / "detect.json", "detect_speedup"),
    }
    record.update({"runs": runs, "steps": steps, "exponents": slopes, "total_exponent": slopes.get("total"),
                   "skipped_steps": {"steps": skipped, "rule": f"under {MIN_STEP_S} s at every size"},
                   "headline": headline})
    record["machine"]["load_average_end"] = os.getloadavg()
    name = "workflow_scale_quick.json" if args.quick else "workflow_scale.json"
    (args.output / name).write_text(json.dumps(record, indent=1, default=float) + "\n", encoding="utf-8")
    figure = _plot(runs, steps, args.output / "workflow_scale" / ("steps_quick.png" if args.quick else "steps.png"))
    print(_table(runs, steps, slopes))
    if skipped:
        print(f"no exponent (under {MIN_STEP_S} s at every size, or fewer than 2 sizes): {', '.join(skipped)}")
    if figure is not None:
        print(f"figure: {os.path.relpath(figure)}")
    print_headline(headline)


def _baseline(folder: Path, commit: str, houses: int, samples: int, timeout: float, report: bool) -> dict[str, Any]:
    """The ``houses`` demo at ``commit`` and now, each commit writing its own description of the same data."""
    import pandas as pd

    checkout = folder / "checkout"
    checkout.mkdir(parents=True)
    repo = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repo), "archive", commit], capture_output=True, check=False)
    if archive.returncode != 0:
        return {"status": f"git archive {commit} failed: {archive.stderr.decode(errors='replace').strip()}"}
    subprocess.run(["tar", "-x", "-C", str(checkout)], input=archive.stdout, check=True)
    current = _measure(folder / "current", houses, samples, timeout, report)
    then = _measure(folder / "base", houses, samples, timeout, report, pythonpath=checkout / "src")
    doc: dict[str, Any] = {"commit": commit, "houses": houses, "current": current, "base": then}
    same = [pd.read_parquet(folder / "current" / "data" / f"{role}.parquet").equals(
        pd.read_parquet(folder / "base" / "data" / f"{role}.parquet")) for role in ROLES]
    doc["same_data"] = all(same)
    if current["status"] == then["status"] == "ok":
        doc["speedup"] = then["total_s"] / current["total_s"]
        doc["step_speedups"] = {s: then["timings"][s] / current["timings"][s] for s in current["timings"]
                                if s in then["timings"] and current["timings"][s] > 0}
    if not doc["same_data"]:
        doc["speedup"] = None
        doc["status"] = "the two commits wrote different data"
    return doc


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        _child(json.loads(sys.argv[2]))
    else:
        main()
