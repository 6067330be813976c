"""Time the one-pass Hankel Gram (seed Sec. 2.5) against a BLAS floor of the same flop count.

One random record of N samples of m = l = 10 channels (seed 0; N = 10^6, or
10^5 with ``--quick``) goes through :func:`plantwise.linalg.hankel_gram` with
horizon i = 20, i.e. a Gram of 2iq = 800 rows. The Gram needs the products
z(t) z(t-d)^T for all lags d = 0..2i-1: 2 N q (2iq) flops, the flops of one
GEMM (q x N) (N x 2iq). The "BLAS floor" is the time of one square GEMM
(n x n)(n x n) with 2 n^3 equal to that count, the shape BLAS runs fastest;
``ratio`` = gram time / floor. Each time is the best of a few repeats; the
1-minute load average is recorded, since other work on the machine slows both.

Writes ``<output>/gram_pass.json`` (``gram_pass_quick.json`` with ``--quick``).

Last line printed: one JSON object with ``n``, ``gram_s``, ``blas_floor_s``, ``ratio``,
``n_inputs``, ``n_outputs``, ``horizon``, ``flops``, ``gram_gflops``, ``floor_gemm_side``,
``load_average_1min``, ``machine`` and ``cpus``.

Usage::

    python benchmarks/gram_pass.py --quick
    python benchmarks/gram_pass.py --output benchmarks/results
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from plantwise.data import as_chunk_source
from plantwise.linalg import hankel_gram
from plantwise.scripting import ScriptParser, print_headline

N_INPUTS = N_OUTPUTS = 10
HORIZON = 20


def best_time(run: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="N = 10^5 instead of 10^6")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    n = 10**5 if args.quick else 10**6
    q = N_INPUTS + N_OUTPUTS
    rng = np.random.default_rng(0)
    u = rng.standard_normal((n, N_INPUTS))
    y = rng.standard_normal((n, N_OUTPUTS))
    flops = 2.0 * n * q * (2 * HORIZON * q)
    side = round((flops / 2) ** (1 / 3))
    a, b = rng.standard_normal((side, side)), rng.standard_normal((side, side))

    hankel_gram(as_chunk_source((y[:1000], u[:1000])), HORIZON)  # warm-up: imports, BLAS threads
    gram_s = best_time(lambda: hankel_gram(as_chunk_source((y, u)), HORIZON), args.repeats)
    floor_s = best_time(lambda: a @ b, args.repeats) * flops / (2.0 * side**3)
    result = {
        "n": n,
        "n_inputs": N_INPUTS,
        "n_outputs": N_OUTPUTS,
        "horizon": HORIZON,
        "flops": flops,
        "gram_s": round(gram_s, 4),
        "blas_floor_s": round(floor_s, 4),
        "ratio": round(gram_s / floor_s, 2),
        "gram_gflops": round(flops / gram_s / 1e9, 1),
        "floor_gemm_side": side,
        "load_average_1min": os.getloadavg()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    name = "gram_pass_quick.json" if args.quick else "gram_pass.json"
    (args.output / name).write_text(json.dumps(result, indent=2) + "\n")
    print_headline({k: result[k] for k in ("n", "gram_s", "blas_floor_s", "ratio")} | result)


if __name__ == "__main__":
    main()
