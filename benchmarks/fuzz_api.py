"""Hostile calls of the public API: what escapes that is not a plantwise error (issue 23).

A seeded driver (:mod:`plantwise.testing.fuzz`) calls the estimators (ARX, FIR, OE, ARMAX, MOESP,
N4SID, CVA, SUBID, SSARX), the state-space and ARX models' methods, the reduction, the merging,
the data container, the excitation spectrum, the Kalman gain and the stability test with random
shapes, dtypes, NaN/inf, extreme magnitudes (1e300, 1e-300), empty and absurd sizes (2^62) and
wrong types; ``--calls`` (10^5; ``--quick`` 10^4) calls, the targets in turn, one seed per call.
Each call either returns an answer that passes its check (poles of triangular matrices against
their diagonal, frequency responses and simulations against direct formulas, the stability test
against the eigenvalues) or raises a plantwise error, within 10 s.

Writes ``<output>/fuzz_api.json`` (``fuzz_api_quick.json`` with ``--quick``) with the counts per
module and the places other exceptions, time-outs and wrong answers came from.

Last line printed: one JSON object with ``calls``, ``package_errors``, ``other_exceptions``,
``timeouts``, ``wrong_answers`` (totals), ``modules`` (module -> the same counts), ``places``
(where each escape came from, with its count) and ``seconds``.

Usage::

    python benchmarks/fuzz_api.py --quick
    python benchmarks/fuzz_api.py --output benchmarks/results
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time

from plantwise.scripting import ScriptParser, print_headline
from plantwise.testing.fuzz import run_calls


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="10^4 calls instead of 10^5")
    parser.add_argument("--calls", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    calls = args.calls or (10_000 if args.quick else 100_000)
    start = time.perf_counter()
    report = run_calls(calls, seed=args.seed)
    seconds = time.perf_counter() - start
    kinds = ("calls", "package_errors", "other_exceptions", "timeouts", "wrong_answers")
    modules = {module: {k: int(getattr(report, k)[module]) for k in kinds} for module in sorted(report.calls)}
    summary = {**report.totals(), "modules": modules, "places": dict(sorted(report.places.items())),
               "seconds": round(seconds, 1)}
    name = "fuzz_api_quick.json" if args.quick else "fuzz_api.json"
    (args.output / name).write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    for module, row in modules.items():
        print(f"{module:10s} " + "  ".join(f"{k} {v}" for k, v in row.items()))
    print_headline(summary)


if __name__ == "__main__":
    main()
