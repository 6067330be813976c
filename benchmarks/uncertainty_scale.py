"""Plant-wide DC-gain uncertainty at scale: first-order propagation against a sparse Monte Carlo.

The plant: the demo steam network (:func:`plantwise.workflows.steam_network`) of 50 boiler houses
(``--quick``: 5), 251 units (26), inputs the fuel of every boiler and the demand, an output per unit.
Every unit is an ARX model identified (:func:`plantwise.identify.arx`, its true orders) from one
the demo's step test of the whole plant (:func:`~plantwise.workflows.steam_network.demo_experiments`,
2000 samples, the demo's equation noise, seed 0; each unit's boundary data by
:func:`~plantwise.workflows.steps.boundary_datasets`), so it
carries the covariance s^2 P an identification gives (correlated coefficients: the boilers'
pressure coefficients, which sum to zero, are known far better as a sum than one by one).

Timed: :func:`plantwise.combine.delta_method` (first order, one sparse LU at z = 1, adjoint or
forward gradients) against :func:`plantwise.combine.monte_carlo_response` with 10,000 draws
(``--quick``: 2000) through the same sparse solve, serial (``--workers N``: a local Dask cluster).
Compared: every DC gain's std (outputs x inputs), ``dcgain_std_max_rel_diff`` = max over the
channels of |std_MC / std_delta - 1|, beside its median and the Monte Carlo's own relative
standard error of a std, 1 / sqrt(2 (n - 1)). Also timed: the delta method's bands at 60 frequencies.

BLAS is single-threaded (``OPENBLAS_NUM_THREADS=1`` unless set).

Writes ``<output>/uncertainty_scale.json`` (``uncertainty_scale_quick.json`` with ``--quick``).

Last line printed: one JSON object with ``submodels``, ``channels``, ``draws``, ``dcgain_std_max_rel_diff``,
``dcgain_std_median_rel_diff``, ``mc_rel_se_of_std``, ``delta_seconds``, ``delta_bands_seconds`` and
``monte_carlo_seconds``.

Usage::

    python benchmarks/uncertainty_scale.py --quick
    python benchmarks/uncertainty_scale.py --output benchmarks/results
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import os
import platform
import time

import numpy as np
import scipy

from plantwise.combine import delta_method, monte_carlo_response
from plantwise.identify import arx
from plantwise.plant import Plant
from plantwise.scripting import ScriptParser, print_headline
from plantwise.workflows.steam_network import demo_experiments, network_spec, steam_network
from plantwise.workflows.steps import boundary_datasets

SEED = 0
N_SAMPLES = 2000


def identified_plant(houses: int) -> Plant:
    """The steam network with every unit replaced by its ARX estimate (true orders) from the demo's step test."""
    spec = network_spec(houses=houses, seed=SEED)
    plant = steam_network(spec)
    step_test = demo_experiments(spec, SEED, N_SAMPLES)["step_test"]
    for name, local in boundary_datasets(plant, step_test).items():
        true = plant[name].polynomial
        plant.replace_submodel(name, arx(local, (true.na, list(true.nb), list(true.nk))).model)
    return plant


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="5 houses and 2000 draws instead of 50 houses and 10,000 draws")
    parser.add_argument("--houses", type=int, default=None, help="boiler houses (default 50, --quick 5)")
    parser.add_argument("--draws", type=int, default=None, help="Monte Carlo draws (default 10,000, --quick 2000)")
    parser.add_argument("--workers", type=int, default=0, help="Dask workers for the Monte Carlo (0: serial)")
    args = parser.parse_args(argv)
    houses = args.houses or (5 if args.quick else 50)
    draws = args.draws or (2000 if args.quick else 10_000)

    plant = identified_plant(houses)
    start = time.perf_counter()
    delta = delta_method(plant, [])
    delta_s = time.perf_counter() - start
    start = time.perf_counter()
    bands = delta_method(plant)
    bands_s = time.perf_counter() - start
    client, cluster = None, None
    if args.workers:
        from dask.distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    try:
        start = time.perf_counter()
        mc = monte_carlo_response(plant, draws, [], rng=SEED, client=client, batch_size=250)
        mc_s = time.perf_counter() - start
    finally:
        if client is not None:
            client.close()
            cluster.close()

    ratio = mc.dcgain_std / delta.dcgain_std - 1.0
    worst = np.unravel_index(np.argmax(np.abs(ratio)), ratio.shape)
    result = {
        "submodels": len(plant.active_submodels),
        "channels": int(ratio.size),
        "draws": draws,
        "dcgain_std_max_rel_diff": float(np.max(np.abs(ratio))),
        "dcgain_std_median_rel_diff": float(np.median(np.abs(ratio))),
        "mc_rel_se_of_std": float(1.0 / np.sqrt(2.0 * (draws - 1))),
        "delta_seconds": delta_s,
        "delta_bands_seconds": bands_s,
        "monte_carlo_seconds": mc_s,
    }
    record = {
        **result,
        "houses": houses,
        "worst_channel": {"output": delta.outputs[worst[0]], "input": delta.inputs[worst[1]],
                          "dcgain": float(delta.dcgain[worst]), "std_delta": float(delta.dcgain_std[worst]),
                          "std_monte_carlo": float(mc.dcgain_std[worst])},
        "bands_frequencies": int(bands.omega.size),
        "workers": args.workers,
        "identification": {"samples": N_SAMPLES, "seed": SEED, "method": "arx, true orders, one step test"},
        "timing": "wall clock (time.perf_counter), one run each; delta_seconds: DC gains only",
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__},
        "machine": platform.platform(),
    }
    suffix = "_quick" if args.quick else ""
    path = args.output / f"uncertainty_scale{suffix}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")

    print(f"DC-gain uncertainty of the {houses}-house steam network: {result['submodels']} identified ARX units, "
          f"{len(delta.outputs)} outputs x {len(delta.inputs)} inputs")
    print(f"  delta method (DC gains)           {delta_s:10.3f} s")
    print(f"  delta method ({bands.omega.size} frequencies + DC)  {bands_s:10.3f} s")
    print(f"  Monte Carlo n = {draws:,} (sparse)    {mc_s:10.3f} s   x{mc_s / delta_s:.0f}")
    print(f"  |std_MC / std_delta - 1|: max {result['dcgain_std_max_rel_diff']:.4f}, median "
          f"{result['dcgain_std_median_rel_diff']:.4f} (MC relative SE of a std {result['mc_rel_se_of_std']:.4f})")
    print(f"  worst channel {record['worst_channel']}")
    print(f"  wrote {path}")
    print_headline(result)
    return result


if __name__ == "__main__":
    main()
