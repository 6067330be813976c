"""Prediction-error methods: interval coverage of OE, ARMAX and BJ, and resid's false rejections.

Data from three true models, one white input (unit variance), white noise e (std 0.5):

* OE:    ``y = (1 + 0.5 q^-1) q^-1 / (1 - 1.5 q^-1 + 0.7 q^-2) u + e``
* ARMAX: ``(1 - 1.5 q^-1 + 0.7 q^-2) y = (1 + 0.5 q^-1) q^-1 u + (1 - 0.5 q^-1) e``
* BJ:    ``y = (1 + 0.5 q^-1) q^-1 / (1 - 1.5 q^-1 + 0.7 q^-2) u + (1 + 0.3 q^-1)/(1 - 0.9 q^-1) e``

``--runs`` records (100; ``--quick`` 30) of N = 600 samples each are identified with the true
orders by :func:`plantwise.identify.oe`, :func:`~plantwise.identify.armax` and
:func:`~plantwise.identify.bj`. Coverage: the fraction of (run, parameter) pairs whose 95 %
interval ``theta_hat +- 1.96 std`` holds the true value (Ljung 1999, eq. 9.17 covariance); the
binomial 99 % range for the number of pairs is printed next to it. resid: the fraction of runs in
which :func:`plantwise.identify.resid` rejects the estimated (correct-structure) model at 95 % on a
fresh validation record of 600 samples (its family-wise verdict, whiteness and independence
together); the same for the true models, where the rate must be the nominal 5 %. Where SIPPY
(``sippy_unipi``) is installed, the same records are identified by its OE/ARMAX/BJ and the median
largest parameter difference from plantwise's is reported, over the runs where SIPPY returns
a stable model (a peer for comparison, not a dependency).

Writes ``pem_coverage.json`` under ``examples/output/pem_coverage/`` (or ``--output``).

Last line printed: one JSON object with ``runs``, ``coverage_oe``, ``coverage_armax``,
``coverage_bj``, ``resid_false_rejection`` (the true models, over the three structures),
``resid_rejection_estimated`` (the estimates), ``coverage_range_99``
(the binomial range as fractions), ``resid_false_rejection_by_structure``,
``resid_rejection_estimated_by_structure``, ``sippy_median_diff``
(structure -> median largest parameter difference, or null without SIPPY) and ``seconds``.

Usage: ``python examples/pem_coverage.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
import warnings

import numpy as np
from scipy import stats

from plantwise.data import IOData
from plantwise.identify import armax, bj, oe, resid
from plantwise.models import ARMAX, OE, PolynomialModel
from plantwise.scripting import ScriptParser, print_headline

N = 600
NOISE = 0.5
TRUE = {
    "oe": OE(b=[[1.0, 0.5]], f=[[1.0, -1.5, 0.7]], nk=1),
    "armax": ARMAX(a=[1.0, -1.5, 0.7], b=[[1.0, 0.5]], c=[1.0, -0.5], nk=1),
    "bj": PolynomialModel(b=[[1.0, 0.5]], f=[[1.0, -1.5, 0.7]], c=[1.0, 0.3], d=[1.0, -0.9], nk=1),
}
ORDERS = {"oe": (2, 2, 1), "armax": (2, 2, 1, 1), "bj": (2, 1, 1, 2, 1)}
ESTIMATORS = {"oe": oe, "armax": armax, "bj": bj}


def record(kind: str, rng: np.random.Generator) -> IOData:
    u = rng.standard_normal((N, 1))
    return IOData(TRUE[kind].simulate(u, e=NOISE * rng.standard_normal(N)), u)


def sippy_parameters(kind: str, data: IOData) -> np.ndarray | None:
    """SIPPY's estimate in plantwise's parameter order, or None (not installed, failed or unstable)."""
    try:
        import sippy_unipi
    except ImportError:
        return None
    y, u = data.y[:, 0], data.u[:, 0]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if kind == "oe":
                m = sippy_unipi.system_identification(y, u, "OE", OE_orders=[2, 2, 0])
            elif kind == "armax":
                m = sippy_unipi.system_identification(y, u, "ARMAX", ARMAX_orders=[2, 2, 1, 0])
            else:
                m = sippy_unipi.system_identification(y, u, "BJ", BJ_orders=[2, 1, 1, 2, 0])
    except Exception:  # a peer's failure is a data point, not ours to diagnose
        return None
    num, den, num_h, den_h = (np.atleast_1d(np.squeeze(np.asarray(p))) for p in
                              (m.NUMERATOR, m.DENOMINATOR, m.NUMERATOR_H, m.DENOMINATOR_H))
    if np.any(np.abs(np.roots(den)) >= 1) if den.size > 1 else False:
        return None
    # SIPPY's delay counts beyond one sample, so its 0 is nk = 1: NUM = [b1, b2] over z^2 + a1 z + a2.
    b = num[np.flatnonzero(np.abs(num) > 0)[0]:][:2] if np.any(num) else np.zeros(2)
    if kind == "oe":
        return np.r_[b, den[1:3]]
    if kind == "armax":
        return np.r_[den[1:3], b, num_h[1:2]]
    return np.r_[b, num_h[1:2], den_h[1:2], den[1:3]]


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="30 runs")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (30 if args.quick else 100)
    rng = np.random.default_rng(2026)
    coverage, rejections, rejections_true, sippy, seconds = {}, {}, {}, {}, {}
    for kind in TRUE:
        truth = TRUE[kind].parameters
        inside = pairs = rejected = rejected_true = 0
        diffs = []
        start = time.perf_counter()
        for _ in range(runs):
            data = record(kind, rng)
            model = ESTIMATORS[kind](data, ORDERS[kind]).model
            inside += int(np.sum(np.abs(model.parameters - truth) <= 1.96 * model.std))
            pairs += truth.size
            validation = record(kind, rng)
            rejected += int(not resid(model, validation, level=0.95).passed)
            rejected_true += int(not resid(TRUE[kind], validation, level=0.95).passed)
            peer = sippy_parameters(kind, data)
            if peer is not None and peer.size == truth.size:
                diffs.append(float(np.max(np.abs(peer - model.parameters))))
        seconds[kind] = round(time.perf_counter() - start, 2)
        coverage[kind] = inside / pairs
        rejections[kind] = rejected / runs
        rejections_true[kind] = rejected_true / runs
        sippy[kind] = None if not diffs else {"median": float(np.median(diffs)), "runs": len(diffs)}
        print(f"{kind:6s} coverage {coverage[kind]:.3f} over {pairs} intervals, resid rejects {rejected}/{runs} "
              f"(the true model {rejected_true}/{runs}), "
              f"SIPPY {sippy[kind]}  ({seconds[kind]} s)")
    pairs = {kind: runs * TRUE[kind].parameters.size for kind in TRUE}
    ranges = {kind: [float(stats.binom.ppf(q, n, 0.95) / n) for q in (0.005, 0.995)] for kind, n in pairs.items()}
    headline = {
        "runs": runs,
        "coverage_oe": round(coverage["oe"], 4),
        "coverage_armax": round(coverage["armax"], 4),
        "coverage_bj": round(coverage["bj"], 4),
        "resid_false_rejection": round(float(np.mean(list(rejections_true.values()))), 4),
        "resid_rejection_estimated": round(float(np.mean(list(rejections.values()))), 4),
        "coverage_range_99": ranges,
        "resid_false_rejection_by_structure": rejections_true,
        "resid_rejection_estimated_by_structure": rejections,
        "sippy_median_diff": sippy,
        "seconds": seconds,
    }
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "pem_coverage.json").write_text(json.dumps(headline, indent=1) + "\n", encoding="utf-8")
    print_headline(headline)


if __name__ == "__main__":
    main()
