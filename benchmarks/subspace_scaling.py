"""Subspace identification at plant scale: wall time and peak memory against N.

One random stable system (10 states, m = 10 inputs, l = 10 outputs, seed 0),
white Gaussian inputs and white output noise, horizon i = 20, order 10, and
N in {10^4, 10^5, 10^6, 10^7} samples (``--quick``: up to 10^6). Every
method at every N runs in its own subprocess:

- ``hankel``   plantwise reference MOESP: explicit block-Hankel matrix + LQ;
- ``nfoursid`` the peer nfoursid 1.0.2 (``NFourSID(df, y_cols, u_cols, num_block_rows=i)``,
  ``.subspace_identification()``, ``.system_identification(rank=10)``);
- ``sippy``    the peer SIPPY, PyPI ``sippy-unipi`` 1.0.1
  (``system_identification(y, u, "MOESP", SS_f=i, SS_fixed_order=10, SS_D_required=True)``);
- ``gram``     plantwise parsimonious MOESP (``method="gram"``, one pass of lagged correlations);
- ``tsqr``     plantwise streaming TSQR (``method="tsqr"``);
- ``dask1``, ``dask2``  ``method="gram"`` on a dask.distributed LocalCluster of 1 / 2
  single-threaded worker processes;
- ``blas``     the BLAS floor: one chunked product (q x N) @ (N x 2iq), q = m + l, with the flop
  count 2 N q 2iq of the Gram's correlation pass (the time of the products only).

The peers are benchmarking tools, not plantwise dependencies: install them by hand
(``pip install nfoursid==1.0.2 sippy-unipi==1.0.1``); a peer that is not importable is
skipped and the output says so.

What is measured
----------------
The parent writes the data set once, for the largest N, to a ``.npy`` file in a
temporary folder (columns u_1..u_10, y_1..y_10); a run at N uses its first N rows,
so every method sees identical data. In a child:

- ``time_s``: wall time of the identification call only (for the peers, their API calls
  from the in-memory arrays; imports, data loading, the cluster start and the validation
  are excluded);
- ``peak_rss_mb``: ``getrusage(RUSAGE_SELF).ru_maxrss`` of the child at the end, which includes
  the interpreter and libraries (``base_rss_mb``, measured just before the call) and, for the
  in-memory methods (hankel and the peers), the N x 20 data array they need (read with
  ``np.fromfile``, not mapped). The streaming methods (gram, tsqr, dask) get a source that reads the
  files in chunks of 2^16 rows with plain reads, so their RSS measures the method, not the data.
  (``--source memmap`` passes memmaps instead, the documented plantwise route; then the RSS also
  counts the pages of the file read so far, up to the data size.) For dask the workers are separate
  processes: ``worker_rss_mb`` is each worker's own ``ru_maxrss``;
- ``fit``: NRMSE simulation fit, 1 - ||y - y_sim|| / ||y - mean(y)||, per output and averaged, on a
  separate validation record (10^4 samples, its own seed, noisy output), all models simulated by
  plantwise.

Every child runs with one BLAS thread (``--blas-threads``; the same for every method, so the Dask
runs with 1 and 2 single-threaded workers compare with the serial path on one core; multi-threaded
BLAS on a shared 2-core machine slowed an 800 x 800 SVD 17-fold in a test), ``RLIMIT_AS`` = 16 GiB and a 10-minute timeout (``--quick``: 30 s, and runs
stop once 160 s are spent, so that the whole run stays under 3 minutes), and a failure (out of memory, timeout, exception) is recorded as such. Before each run the time and
memory are predicted from the smaller sizes (a power law through the last two finished sizes, or
linear from one, and at least the size of the explicit Hankel or N x N factors a method forms);
a run predicted above the limits is skipped with the prediction as the reason.

Writes ``<output>/subspace_scaling.json`` (``subspace_scaling_quick.json`` with ``--quick``) and
``<output>/subspace_scaling/subspace_scaling[_quick].png``, and prints a table.

Last line printed: one JSON object with ``n_max``, ``time_s_n_max``, ``rss_mb_n_max``,
``ratio_to_blas_floor``, ``rss_growth_1e5_to_n_max``, ``best_peer``, ``n_common``,
``speedup_vs_best_peer`` and ``dask_speedup_2_vs_1``.

Usage::

    python benchmarks/subspace_scaling.py --quick
    python benchmarks/subspace_scaling.py --output benchmarks/results
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from plantwise.linalg.chunks import ExperimentSource, SignalLayout
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

N_STATES, N_INPUTS, N_OUTPUTS = 10, 10, 10
Q = N_INPUTS + N_OUTPUTS
HORIZON, ORDER = 20, 10
SEED, VALIDATION_SEED, N_VALIDATION = 0, 1, 10_000
SPECTRAL_RADIUS, NOISE_STD = 0.9, 0.1
WRITE_CHUNK = 1 << 18
READ_CHUNK = 1 << 16
BLAS_CHUNK = 1 << 12  # a (2^12 x 2iq) operand is 26 MB
MEMORY_CAP = 16 * 2**30
TIME_CAP = 600.0
QUICK_BUDGET, QUICK_TIME_CAP = 160.0, 30.0  # --quick: total seconds of runs, and per run
CHILD_OVERHEAD = 3.0  # interpreter start, imports, data loading and validation of one child
SIZES, QUICK_SIZES = [10**4, 10**5, 10**6, 10**7], [10**4, 10**5, 10**6]
# Run order at each N: plantwise's streaming paths and the floor first, so that a --quick run
# spends its budget on the numbers of the summary line.
METHODS = ["gram", "blas", "dask1", "dask2", "tsqr", "hankel", "sippy", "nfoursid"]
PEERS = {"nfoursid": "nfoursid", "sippy": "sippy_unipi"}
STREAMING = ("gram", "tsqr", "dask1", "dask2")
LABELS = {
    "hankel": "plantwise hankel (reference)", "nfoursid": "nfoursid 1.0.2", "sippy": "SIPPY 1.0.1",
    "gram": "plantwise gram", "tsqr": "plantwise tsqr", "dask1": "gram, dask 1 worker",
    "dask2": "gram, dask 2 workers", "blas": "BLAS floor",
}


def _explicit_bytes(method: str, n: int) -> float:
    """Lower bound of the memory of the explicit matrices a method forms (0 for the streaming ones)."""
    hankel = 2 * HORIZON * Q * n * 8.0
    return {
        "hankel": 2 * hankel,  # H and the copy the QR of H^T works on
        "nfoursid": 8.0 * n * n + 2 * hankel,  # the N x N right factor of its full SVD, Hankel and Q
        "sippy": 2 * hankel,  # past/future Hankel blocks and their projections
    }.get(method, 0.0)


# ------------------------------------------------------------------ the data
def true_system() -> Any:
    """Gaussian A scaled to spectral radius 0.9; Gaussian B, C, D scaled to unit-order gains."""
    from plantwise.models import StateSpace

    rng = np.random.default_rng(SEED)
    A = rng.standard_normal((N_STATES, N_STATES))
    A *= SPECTRAL_RADIUS / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((N_STATES, N_INPUTS)) / np.sqrt(N_INPUTS)
    C = rng.standard_normal((N_OUTPUTS, N_STATES)) / np.sqrt(N_STATES)
    D = rng.standard_normal((N_OUTPUTS, N_INPUTS)) / np.sqrt(N_INPUTS)
    return StateSpace(A, B, C, D, Ts=1.0, name="bench")


def write_data(folder: Path, n: int, seed: int = SEED) -> None:
    """Simulate n samples in chunks into ``u.npy`` (n, m) and ``y.npy`` (n, l) (outputs with noise)."""
    system = true_system()
    A, B = np.asarray(system.A), np.asarray(system.B)
    rng = np.random.default_rng([seed, 1])
    u_out = np.lib.format.open_memmap(folder / "u.npy", mode="w+", dtype=np.float64, shape=(n, N_INPUTS))
    y_out = np.lib.format.open_memmap(folder / "y.npy", mode="w+", dtype=np.float64, shape=(n, N_OUTPUTS))
    x0 = np.zeros(N_STATES)
    for start in range(0, n, WRITE_CHUNK):
        stop = min(start + WRITE_CHUNK, n)
        u = rng.standard_normal((stop - start, N_INPUTS))
        y, x = system.simulate(u, x0=x0, return_states=True)
        u_out[start:stop] = u
        y_out[start:stop] = y + NOISE_STD * rng.standard_normal(y.shape)
        x0 = A @ x[-1] + B @ u[-1]
    u_out.flush()
    y_out.flush()
    del u_out, y_out


def _npy_layout(path: str) -> tuple[int, int]:
    """(byte offset of the data, number of columns) of a C-ordered float64 .npy file."""
    with open(path, "rb") as f:
        major, _ = np.lib.format.read_magic(f)
        read_header = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, _, _ = read_header(f)
        return f.tell(), shape[1]


def read_rows(path: str, start: int, stop: int) -> np.ndarray:
    """Rows start..stop-1 of a .npy file, read (not mapped) into a new array."""
    offset, width = _npy_layout(path)
    with open(path, "rb") as f:
        f.seek(offset + start * width * 8)
        return np.fromfile(f, dtype=np.float64, count=(stop - start) * width).reshape(-1, width)


class NpyFileSource(ExperimentSource):
    """The first n rows of ``u.npy`` / ``y.npy`` in a folder, read with plain file reads.

    Reading a memmap leaves every page read so far mapped, so the process RSS grows by the data
    read (up to 1.6 GB at N = 10^7) although the method holds only a chunk; plain reads keep the
    RSS to the method's own memory. The source pickles to the folder name, so Dask workers read
    their own row ranges (they import this module: the parent puts its folder on PYTHONPATH).
    """

    random_access = True
    portable = True

    def __init__(self, folder: str, n: int) -> None:
        self._folder = folder
        super().__init__(SignalLayout.of(N_INPUTS, N_OUTPUTS), n, "benchmark data")

    def fingerprint(self) -> None:
        """No provenance digest: the benchmark measures time and memory, not models."""
        return None

    def _read_raw(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        return read_rows(f"{self._folder}/u.npy", start, stop), read_rows(f"{self._folder}/y.npy", start, stop)

    def _iter_raw(self, chunk_size: int) -> Any:
        for start in range(0, self._n, chunk_size):
            yield self._read_raw(start, min(start + chunk_size, self._n))


def memmap_source(folder: str, n: int) -> Any:
    """The first n rows of u.npy / y.npy as memmaps (``(y, u)``, the documented plantwise route)."""
    def open_rows(name: str) -> np.memmap:
        offset, width = _npy_layout(f"{folder}/{name}.npy")
        return np.memmap(f"{folder}/{name}.npy", dtype=np.float64, mode="r", offset=offset, shape=(n, width))

    return (open_rows("y"), open_rows("u"))


def validation_data() -> tuple[np.ndarray, np.ndarray]:
    """A separate record of N_VALIDATION samples (own seed, noisy output)."""
    rng = np.random.default_rng([VALIDATION_SEED, 1])
    u = rng.standard_normal((N_VALIDATION, N_INPUTS))
    y = true_system().simulate(u)
    return u, y + NOISE_STD * rng.standard_normal(y.shape)


def nrmse_fit(y: np.ndarray, y_sim: np.ndarray) -> float:
    """Mean over outputs of 1 - ||y - y_sim|| / ||y - mean(y)||."""
    err = np.linalg.norm(y - y_sim, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0)
    return float(np.mean(1.0 - err))


# ------------------------------------------------------------------ the methods (run inside a child)
def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _run_in_memory(method: str, path: str, n: int) -> dict[str, Any]:
    u, y = read_rows(f"{path}/u.npy", 0, n), read_rows(f"{path}/y.npy", 0, n)
    if method == "hankel":
        from plantwise.data import IOData
        from plantwise.identify import subspace_id

        iodata = IOData(y, u)
        base = _rss_mb()
        start = time.perf_counter()
        fit = subspace_id(iodata, ORDER, horizon=HORIZON, method="hankel", stochastic=False)
        elapsed = time.perf_counter() - start
        m = fit.model
        return {"time_s": elapsed, "base_rss_mb": base, "abcd": [np.asarray(M) for M in (m.A, m.B, m.C, m.D)]}
    if method == "nfoursid":
        import pandas as pd
        from nfoursid.nfoursid import NFourSID

        u_cols, y_cols = [f"u{k}" for k in range(N_INPUTS)], [f"y{k}" for k in range(N_OUTPUTS)]
        frame = pd.DataFrame(np.hstack([u, y]), columns=u_cols + y_cols)
        del u, y
        base = _rss_mb()
        start = time.perf_counter()
        model = NFourSID(frame, output_columns=y_cols, input_columns=u_cols, num_block_rows=HORIZON)
        model.subspace_identification()
        ss, _ = model.system_identification(rank=ORDER)
        elapsed = time.perf_counter() - start
        return {"time_s": elapsed, "base_rss_mb": base, "abcd": [ss.a, ss.b, ss.c, ss.d]}
    if method == "sippy":
        import sippy_unipi.OLSims_methods  # noqa: F401  (imported lazily by the call; kept out of the timing)
        from sippy_unipi import system_identification

        base = _rss_mb()
        start = time.perf_counter()
        model = system_identification(y, u, "MOESP", SS_f=HORIZON, SS_fixed_order=ORDER, SS_D_required=True)
        elapsed = time.perf_counter() - start
        return {"time_s": elapsed, "base_rss_mb": base, "abcd": [model.A, model.B, model.C, model.D]}
    raise ValueError(method)


def _run_streaming(method: str, path: str, n: int, source_kind: str) -> dict[str, Any]:
    from plantwise.identify import subspace_id
    from plantwise.linalg import Execution

    source = NpyFileSource(path, n) if source_kind == "file" else memmap_source(path, n)
    execution: dict[str, Any] = {"chunk_size": READ_CHUNK}
    cluster = client = None
    if method.startswith("dask"):
        from dask.distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=int(method[-1]), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
        execution["client"] = client
    try:
        base = _rss_mb()
        start = time.perf_counter()
        fit = subspace_id(source, ORDER, horizon=HORIZON, method="tsqr" if method == "tsqr" else "gram",
                          stochastic=False, execution=Execution(**execution))
        elapsed = time.perf_counter() - start
        out: dict[str, Any] = {"time_s": elapsed, "base_rss_mb": base}
        if client is not None:
            out["worker_rss_mb"] = sorted(
                v / 1024.0 for v in client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss).values()
            )
    finally:
        if client is not None:
            client.close()
            cluster.close()
    m = fit.model
    out["abcd"] = [np.asarray(M) for M in (m.A, m.B, m.C, m.D)]
    return out


def _run_blas(n: int) -> dict[str, Any]:
    """(q x N) @ (N x 2iq) in chunks of BLAS_CHUNK columns; one random chunk pair, reused."""
    rng = np.random.default_rng(SEED)
    c = min(BLAS_CHUNK, n)
    Z, W = rng.standard_normal((Q, c)), rng.standard_normal((c, 2 * HORIZON * Q))
    out = np.zeros((Q, 2 * HORIZON * Q))
    base = _rss_mb()
    start = time.perf_counter()
    for lo in range(0, n, c):
        width = min(c, n - lo)
        out += Z[:, :width] @ W[:width]
    elapsed = time.perf_counter() - start
    return {"time_s": elapsed, "base_rss_mb": base, "flops": 2.0 * n * Q * 2 * HORIZON * Q,
            "checksum": float(out[0, 0])}


def worker(args: dict[str, Any]) -> dict[str, Any]:
    """Run one method at one N; the result as a JSON-able dict."""
    method, path, n = args["method"], args["data"], args["n"]
    if method == "blas":
        out = _run_blas(n)
    elif method in STREAMING:
        out = _run_streaming(method, path, n, args["source"])
    else:
        out = _run_in_memory(method, path, n)
    out["peak_rss_mb"] = _rss_mb()
    abcd = out.pop("abcd", None)
    if abcd is not None:
        from plantwise.models import StateSpace

        u_val, y_val = validation_data()
        model = StateSpace(*(np.atleast_2d(np.asarray(M, dtype=float)) for M in abcd), Ts=1.0)
        out["fit"] = nrmse_fit(y_val, model.simulate(u_val))
        out["spectral_radius"] = float(np.max(np.abs(np.linalg.eigvals(np.asarray(abcd[0])))))
    out["status"] = "ok"
    return out


# ------------------------------------------------------------------ the parent
def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def run_child(method: str, n: int, data: Path, timeout: float, source: str = "file",
              blas_threads: int | None = 1) -> dict[str, Any]:
    """One method at one N in a fresh interpreter with RLIMIT_AS, a timeout and a BLAS thread count."""
    payload = json.dumps({"method": method, "n": n, "data": str(data), "source": source})
    here = str(Path(__file__).resolve().parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))}
    if blas_threads is not None:
        env.update({k: str(blas_threads) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")})
    start = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, __file__, "--worker", payload], capture_output=True, text=True,
                              timeout=timeout, preexec_fn=_limit_memory, env=env)
    except subprocess.TimeoutExpired:
        return {"status": "failed", "reason": f"timeout after {timeout:.0f} s"}
    wall = time.perf_counter() - start
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode == 0 and lines:
        out = json.loads(lines[-1])
        out["child_wall_s"] = wall
        return out
    tail = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
    if "MemoryError" in proc.stderr or "Unable to allocate" in proc.stderr or proc.returncode in (-9, -6, 137):
        tail = f"out of memory under the 16 GiB cap ({tail[:160]})"
    return {"status": "failed", "reason": tail[:240], "returncode": proc.returncode}


def predict(method: str, n: int, done: list[tuple[int, dict[str, Any]]]) -> tuple[float, float]:
    """(time s, peak RSS bytes) at n from the finished smaller sizes of the method."""
    def power_law(value: Any, lo: float, hi: float) -> float:
        if not done:
            return 0.0
        n2, r2 = done[-1]
        p = 1.0
        if len(done) >= 2:
            n1, r1 = done[-2]
            p = math.log(max(value(r2), 1e-3) / max(value(r1), 1e-3)) / math.log(n2 / n1)
        return value(r2) * (n / n2) ** min(max(p, lo), hi)

    time_s = power_law(lambda r: r["time_s"], 1.0, 3.0)
    # Scale what the method added to the interpreter's memory, not the interpreter itself.
    base = done[-1][1]["base_rss_mb"] if done else 0.0
    rss = (base + power_law(lambda r: r["peak_rss_mb"] - r["base_rss_mb"], 0.0, 2.0)) * 2**20
    return time_s, max(rss, _explicit_bytes(method, n))


def skip_reason(method: str, n: int, results: dict[str, dict[int, dict[str, Any]]],
                budget: float | None) -> str | None:
    """Why the run of ``method`` at ``n`` is skipped (``budget``: seconds left of a --quick run), or None."""
    if method in PEERS:
        try:
            __import__(PEERS[method])
        except ImportError:
            return f"skipped: {PEERS[method]} not importable (pip install nfoursid==1.0.2 sippy-unipi==1.0.1)"
    smaller = sorted((k, v) for k, v in results[method].items() if k < n)
    failed = [(k, v) for k, v in smaller if v["status"] == "failed"]
    if failed:
        return f"skipped: failed at N = {failed[0][0]:.0e} ({failed[0][1]['reason'][:60]})"
    time_s, rss = predict(method, n, [(k, v) for k, v in smaller if v["status"] == "ok"])
    if rss > MEMORY_CAP:
        return f"skipped: predicted {rss / 2**30:.0f} GiB"
    if time_s > TIME_CAP:
        return f"skipped: predicted {time_s / 60:.0f} min"
    if budget is not None and time_s + CHILD_OVERHEAD > min(budget, QUICK_TIME_CAP):
        return f"skipped: predicted {time_s:.0f} s, {budget:.0f} s left of the --quick budget"
    return None


def summary(results: dict[str, dict[int, dict[str, Any]]], sizes: list[int]) -> dict[str, Any]:
    """The last-line summary (None where a number is not available)."""
    def ok(method: str, n: int) -> dict[str, Any] | None:
        r = results[method].get(n)
        return r if r is not None and r["status"] == "ok" else None

    done = [n for n in sizes if ok("gram", n)]
    n_max = done[-1] if done else None
    gram, blas = (ok("gram", n_max), ok("blas", n_max)) if n_max else (None, None)
    base = ok("gram", 10**5)
    peer_sizes = [n for n in sizes if any(ok(p, n) for p in PEERS)]
    n_common = peer_sizes[-1] if peer_sizes else None
    best_peer = speedup = None
    if n_common is not None:
        best_peer = min((p for p in PEERS if ok(p, n_common)), key=lambda p: ok(p, n_common)["time_s"])
        if ok("gram", n_common):
            speedup = ok(best_peer, n_common)["time_s"] / ok("gram", n_common)["time_s"]
    d1, d2 = (ok("dask1", n_max), ok("dask2", n_max)) if n_max else (None, None)
    return {
        "n_max": n_max,
        "time_s_n_max": gram["time_s"] if gram else None,
        "rss_mb_n_max": gram["peak_rss_mb"] if gram else None,
        "ratio_to_blas_floor": gram["time_s"] / blas["time_s"] if gram and blas else None,
        "rss_growth_1e5_to_n_max": gram["peak_rss_mb"] / base["peak_rss_mb"] if gram and base else None,
        "best_peer": best_peer,
        "n_common": n_common,
        "speedup_vs_best_peer": speedup,
        "dask_speedup_2_vs_1": d1["time_s"] / d2["time_s"] if d1 and d2 else None,
    }


def fit_comparison(results: dict[str, dict[int, dict[str, Any]]], sizes: list[int]) -> list[dict[str, Any]]:
    """Validation fit of each peer against plantwise gram (and the reference) at every common N."""
    rows = []
    for n in sizes:
        ours = results["gram"].get(n, {})
        for other in ("hankel", *PEERS):
            theirs = results[other].get(n, {})
            if ours.get("status") == "ok" and theirs.get("status") == "ok":
                diff = 100.0 * (ours["fit"] - theirs["fit"])
                rows.append({"n": n, "method": other, "fit_gram": ours["fit"], "fit_other": theirs["fit"],
                             "difference_percent_points": diff, "within_1_percent": abs(diff) <= 1.0})
    return rows


def print_table(results: dict[str, dict[int, dict[str, Any]]], sizes: list[int]) -> None:
    order = ["hankel", "nfoursid", "sippy", "gram", "tsqr", "dask1", "dask2", "blas"]
    header = f"{'method':30s} {'N':>9s} {'time (s)':>10s} {'peak RSS (MB)':>14s} {'base (MB)':>10s} {'fit':>8s}  note"
    print(header)
    print("-" * len(header))
    for method in order:
        for n in sizes:
            r = results[method].get(n)
            if r is None:
                continue
            if r["status"] != "ok":
                print(f"{LABELS[method]:30s} {n:>9.0e} {'-':>10s} {'-':>14s} {'-':>10s} {'-':>8s}  {r['reason']}")
                continue
            fit = f"{r['fit']:.4f}" if "fit" in r else "-"
            note = ""
            if "worker_rss_mb" in r:
                note = "workers " + ", ".join(f"{w:.0f}" for w in r["worker_rss_mb"]) + " MB"
            if method == "blas":
                note = f"{r['flops'] / r['time_s'] / 1e9:.1f} GFLOP/s"
            print(f"{LABELS[method]:30s} {n:>9.0e} {r['time_s']:>10.3f} {r['peak_rss_mb']:>14.0f} "
                  f"{r['base_rss_mb']:>10.0f} {fit:>8s}  {note}")


def scaling_figure(results: dict[str, dict[int, dict[str, Any]]], folder: Path, name: str) -> Path:
    """Time and peak RSS against N, log-log, one line per method."""
    plt = pyplot()

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method in METHODS:
        pts = sorted((n, r) for n, r in results[method].items() if r["status"] == "ok")
        if not pts:
            continue
        ns = [n for n, _ in pts]
        style = {"ls": "--", "color": "k"} if method == "blas" else {"marker": "o"}
        ax_t.loglog(ns, [r["time_s"] for _, r in pts], label=LABELS[method], **style)
        if method != "blas":
            ax_m.loglog(ns, [r["peak_rss_mb"] for _, r in pts], label=LABELS[method], **style)
    ax_m.axhline(MEMORY_CAP / 2**20, color="tab:red", lw=0.8, ls=":", label="16 GiB cap")
    for ax, label in ((ax_t, "wall time (s)"), (ax_m, "peak RSS of the process (MB)")):
        ax.set_xlabel("N (samples)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    ax_t.set_title(f"MOESP, m = l = {N_INPUTS}, n = {ORDER}, i = {HORIZON}")
    ax_t.legend(fontsize=7, loc="upper left")
    ax_m.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, folder / f"{name}.png")


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="N up to 10^6, under 3 minutes")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=METHODS)
    parser.add_argument("--source", choices=["file", "memmap"], default="file",
                        help="how the streaming paths read the data: plain reads (default) or memmaps")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads of every child (default 1; 0 leaves the library default)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        # Run as the importable module ``subspace_scaling`` (not ``__main__``), so that Dask workers
        # can unpickle NpyFileSource by reference.
        import subspace_scaling

        print(json.dumps(subspace_scaling.worker(json.loads(args.worker))))
        return
    sizes = QUICK_SIZES if args.quick else SIZES
    name = "subspace_scaling" + ("_quick" if args.quick else "") + ("_memmap" if args.source == "memmap" else "")
    threads = args.blas_threads or None
    results: dict[str, dict[int, dict[str, Any]]] = {m: {} for m in METHODS}
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="plantwise-subspace-") as tmp:
        data = Path(tmp)
        write_data(data, sizes[-1])
        size_mb = sum(f.stat().st_size for f in data.glob("*.npy")) / 2**20
        print(f"data: {sizes[-1]:,} x {Q} float64 ({size_mb:.0f} MB) written in "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
        for n in sizes:
            for method in args.methods:
                budget = QUICK_BUDGET - (time.perf_counter() - t0) if args.quick else None
                reason = skip_reason(method, n, results, budget)
                timeout = min(QUICK_TIME_CAP, budget) if budget is not None else TIME_CAP
                r = {"status": "skipped", "reason": reason} if reason else run_child(method, n, data, timeout,
                                                                                      args.source, threads)
                results[method][n] = r
                shown = f"{r['time_s']:.3f} s, {r['peak_rss_mb']:.0f} MB" if r["status"] == "ok" else r["reason"]
                print(f"  N = {n:.0e} {method:9s} {shown}", flush=True)
    total = time.perf_counter() - t0
    result = {
        "system": {"states": N_STATES, "inputs": N_INPUTS, "outputs": N_OUTPUTS, "horizon": HORIZON,
                   "order": ORDER, "seed": SEED, "spectral_radius": SPECTRAL_RADIUS, "noise_std": NOISE_STD},
        "sizes": sizes,
        "limits": {"memory_bytes": MEMORY_CAP, "timeout_s": QUICK_TIME_CAP if args.quick else TIME_CAP,
                   "quick_budget_s": QUICK_BUDGET if args.quick else None},
        "streaming_source": args.source,
        "blas_threads": threads,
        "load_average_start_end": [load_start[0], os.getloadavg()[0]],
        "results": {m: {str(n): r for n, r in v.items()} for m, v in results.items()},
        "fit_comparison": fit_comparison(results, sizes),
        "summary": summary(results, sizes),
        "total_s": total,
        "platform": {"python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
                     "cpus": os.cpu_count()},
    }
    (args.output / f"{name}.json").write_text(json.dumps(result, indent=2))
    figure = scaling_figure(results, args.output / "subspace_scaling", name)
    print()
    print_table(results, sizes)
    print()
    for row in result["fit_comparison"]:
        print(f"fit at N = {row['n']:.0e}: gram {row['fit_gram']:.4f} vs {row['method']} {row['fit_other']:.4f} "
              f"({row['difference_percent_points']:+.2f} points, within 1%: {row['within_1_percent']})")
    print(f"total {total:.0f} s; figure {figure}")
    print_headline(result["summary"])


if __name__ == "__main__":
    main()
