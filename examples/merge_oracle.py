"""How well can equivalent data merge the seed Sec. 2.2 models at all? An oracle study.

The example ``merge_three_models.py`` builds each source model's equivalent data from its
covariance alone. This script cheats in the merge's favour: each source's equivalent record is
the model's noise-free response to a fresh realization of *the experiment's own input signal*
(the true excitation band, which the merge does not know), scaled so that its Gram matches P^-1
in least squares, weighted by 1/s_i^2 (or equally, ``--equal-weights``), and merged into ARX(4)
by least squares. Its figures bound what the issue's construction can reach at a given
equivalent-data length: at length 50 it merges worse than the spectral record of
:func:`plantwise.combine.merge`.

Usage: ``python examples/merge_oracle.py [--quick] [--runs N] [--length L] [--equal-weights]``.
The last line printed is a JSON object with ``runs``, ``length``, ``frac_runs_better_than_each``
and ``median_ratio_to_pooled``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import merge_three_models as example  # noqa: E402

from plantwise.data import IOData  # noqa: E402
from plantwise.identify import arx  # noqa: E402
from plantwise.identify.arx import arx_regressor  # noqa: E402
from plantwise.models import ARX  # noqa: E402

WARM_UP = 20


def oracle_merge(models: list, bands: list, length: int, rng: np.random.Generator, equal_weights: bool) -> ARX:
    rows, rhs = [], []
    for model, band in zip(models, bands):
        u = example.band_input(length + WARM_UP, band, rng)[:, None]
        y = model.simulate(u)
        phi, target = arx_regressor(y, u, 4, [4], [1])
        own, _ = arx_regressor(y, u, model.na, model.nb, model.nk)
        phi, target, own = phi[WARM_UP - 4:], target.ravel()[WARM_UP - 4:], own[WARM_UP - model.na:]
        gram, info = own.T @ own, np.linalg.inv(model.normalized_covariance)
        scale2 = np.sum(gram * info) / np.sum(gram * gram)
        weight = 1.0 if equal_weights else 1.0 / model.noise_variance
        rows.append(np.sqrt(weight * scale2) * phi)
        rhs.append(np.sqrt(weight * scale2) * target)
    theta = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return ARX(a=np.r_[1.0, theta[:4]], b=[theta[4:]], nk=1, Ts=example.TS)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 runs instead of 100")
    parser.add_argument("--runs", type=int, default=None)
    parser.add_argument("--length", type=int, default=example.LENGTH)
    parser.add_argument("--equal-weights", action="store_true", help="weights 1 instead of 1/s_i^2")
    args = parser.parse_args(argv)
    runs = args.runs or (20 if args.quick else 100)
    omega = np.linspace(0.01, np.pi / example.TS, 400)
    true = example.true_system()
    bands = example.BANDS["narrow"]
    results = []
    for seed in range(runs):
        rng = np.random.default_rng(seed)
        data = [example.experiment(true, band, rng, "equation") for band in bands]
        models = [arx(d, na=n, nb=n, nk=1) for d, n in zip(data, example.ORDERS)]
        pooled = arx(IOData.merge(*data), na=4, nb=4, nk=1)
        merged = oracle_merge(models, bands, args.length, np.random.default_rng(1000 + seed), args.equal_weights)
        results.append({"merged": example.fr_error(merged, true, omega), "pooled": example.fr_error(pooled, true, omega),
                        "sources": [example.fr_error(m, true, omega) for m in models], "fd": 1.0, "coverage": 1.0})
    table = example.summarize(results)
    summary = {"runs": runs, "length": args.length, "equal_weights": args.equal_weights,
               "frac_runs_better_than_each": table["frac_runs_better_than_each"],
               "median_ratio_to_pooled": table["median_ratio_to_pooled"]}
    print(f"oracle merge, narrow bands, equation-error noise, length {args.length}: better than each source in "
          f"{summary['frac_runs_better_than_each']:.2f} of {runs} runs, median {summary['median_ratio_to_pooled']:.2f}x "
          "the pooled ARX(4)")
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
