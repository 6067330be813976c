"""Time the plant-wide workflow on the steam network, serial against a local Dask cluster, side by side.

The plant is ``--houses`` (10; ``--quick`` 3) boiler houses of the demo
(:mod:`plantwise.workflows.steam_network`, 5 submodels each plus the main header) under
pressure control: one estimation record of routine closed-loop operation of ``10 --samples``
samples (``--samples`` 20,000; ``--quick`` 3,000), every unit identified by SSARX
(``write_demo(closed_loop=True)``), a held-out validation experiment and a monitoring segment.
``--open-loop`` takes the open-loop demo instead (a step test and a routine experiment of
``--samples`` samples each, the units' own estimators). In one process the
workflow runs three times: serially, with a two-worker ``LocalCluster`` (units
and configurations as Dask tasks), and serially again with the model store of the
first run (every unit reused). Measured: the seconds of each step, the speed-up of
Dask for identification and for the reduction of every configuration (ratios, since
the machine is shared), whether the Dask models equal the serial ones, and the time a
rerun saves.

Writes ``<output>/workflow.json`` (``workflow_quick.json`` with ``--quick``) and a
bar chart under ``<output>/workflow/``.

Last line printed: one JSON object with ``submodels``, ``samples``, ``serial_identify_s``,
``dask_identify_s``, ``dask_speedup``, ``serial_reduce_s``, ``dask_reduce_s``,
``dask_reduce_speedup``, ``same_models``, ``closed_loop``, ``rerun_identify_s``, ``rerun_reused`` (units the
rerun took from the store), ``median_fit`` and ``total_serial_s``.

Usage::

    python benchmarks/workflow.py --quick
    python benchmarks/workflow.py --quick --open-loop
    python benchmarks/workflow.py --output benchmarks/results
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from plantwise.models.polynomial import PolynomialModel
from plantwise.scripting import ScriptParser, print_headline, save_figure
from plantwise.workflows import run_workflow, write_demo


def _parameters(model: object) -> np.ndarray:
    if isinstance(model, PolynomialModel):
        return model.parameters
    return np.concatenate([np.ravel(np.asarray(getattr(model, m))) for m in ("A", "B", "C", "D")])


def _run(paths: dict[str, Path], folder: Path, client: object = None) -> object:
    estimation = [paths[role] for role in ("closed_loop", "step_test", "routine") if role in paths]
    return run_workflow(paths["plant"], estimation, validation=paths["validation"],
                        monitoring=paths["monitoring"], store=folder / "models.db", output_dir=folder,
                        client=client, report=False)


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="3 houses, 3,000 samples")
    parser.add_argument("--houses", type=int, default=None)
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--open-loop", action="store_true", help="the open-loop demo (two experiments)")
    args = parser.parse_args()
    houses = args.houses or (3 if args.quick else 10)
    samples = args.samples or (3000 if args.quick else 20000)

    from dask.distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        paths = write_demo(root / "data", houses=houses, n_samples=samples, closed_loop=not args.open_loop)
        serial = _run(paths, root / "serial")
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            parallel = _run(paths, root / "dask", client)
        rerun = _run(paths, root / "serial")
    same = all(np.array_equal(_parameters(serial.units[n].model), _parameters(parallel.units[n].model))
               for n in serial.units)
    summary = {
        "submodels": len(serial.plant.submodels),
        "samples": samples,
        "serial_identify_s": serial.timings["identify"],
        "dask_identify_s": parallel.timings["identify"],
        "dask_speedup": serial.timings["identify"] / parallel.timings["identify"],
        "serial_reduce_s": serial.timings["reduce"],
        "dask_reduce_s": parallel.timings["reduce"],
        "dask_reduce_speedup": serial.timings["reduce"] / parallel.timings["reduce"],
        "same_models": same,
        "closed_loop": not args.open_loop,
        "rerun_identify_s": rerun.timings["identify"],
        "rerun_reused": rerun.summary()["reused"],
        "median_fit": serial.summary()["median_fit"],
        "total_serial_s": sum(serial.timings.values()),
    }
    record = {"summary": summary, "serial_timings": serial.timings, "dask_timings": parallel.timings,
              "rerun_timings": rerun.timings, "machine": {"python": platform.python_version(),
                                                          "cpus": os.cpu_count()}}
    name = "workflow_quick.json" if args.quick else "workflow.json"
    (args.output / name).write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        pass
    else:
        fig = Figure(figsize=(7, 3.5), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        steps = list(serial.timings)
        x = np.arange(len(steps))
        for k, (label, run) in enumerate((("serial", serial), ("Dask, 2 workers", parallel), ("rerun", rerun))):
            ax.bar(x + (k - 1) * 0.27, [run.timings[s] for s in steps], 0.27, label=label)
        ax.set_xticks(x, steps)
        ax.set_ylabel("seconds")
        mode = f"closed loop, {10 * samples} samples" if not args.open_loop else f"{samples} samples per experiment"
        ax.set_title(f"steam network, {summary['submodels']} submodels, {mode}")
        ax.legend()
        save_figure(fig, args.output / "workflow" / ("steps_quick.png" if args.quick else "steps.png"))
    for step in serial.timings:
        print(f"{step:<10} serial {serial.timings[step]:8.2f} s   dask {parallel.timings[step]:8.2f} s   "
              f"rerun {rerun.timings[step]:8.2f} s")
    print_headline(summary)


if __name__ == "__main__":
    main()
