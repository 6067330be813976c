"""How well can equivalent data merge the seed Sec. 2.2 models at all? An oracle study.

The example ``merge_three_models.py`` builds each source model's equivalent data from its
covariance alone. This script cheats in the merge's favour: each source's equivalent record is
the model's noise-free response to a fresh realization of *the experiment's own input signal*
(the true excitation band, which the merge does not know), scaled so that its Gram matches P^-1
in least squares, weighted by 1/s_i^2 (or equally, ``--equal-weights``), and merged into ARX(4)
by least squares. Its figures bound what the issue's construction can reach at a given
equivalent-data length: at length 50 it merges worse than the spectral record of
:func:`plantwise.combine.merge`.

Writes ``merge_oracle.json`` under ``examples/output/merge_oracle/``.

Last line printed: one JSON object with ``runs``, ``length``, ``equal_weights``,
``frac_runs_better_than_each`` and ``median_ratio_to_pooled``.

Usage: ``python examples/merge_oracle.py [--quick] [--runs N] [--length L] [--equal-weights] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import merge_three_models as example

from plantwise.data import IOData
from plantwise.identify import arx
from plantwise.identify.arx import arx_regressor
from plantwise.models import ARX
from plantwise.scripting import ScriptParser, print_headline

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
    parser = ScriptParser(__doc__, __file__, quick="20 runs instead of 100")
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
        models = [arx(d, (n, n, 1)).model for d, n in zip(data, example.ORDERS)]
        pooled = arx(IOData.merge(*data), (4, 4, 1)).model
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
    (args.output / "merge_oracle.json").write_text(json.dumps(summary, indent=2))
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
