"""A real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes give the serial run's models (issue 20).

The processes are started here from the ``dask`` command beside this interpreter (not a
``LocalCluster``), the client connects by the scheduler's address as ``plantwise run --scheduler``
does, and the two-house demo run on them is compared with the serial run of ``conftest.run2``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from plantwise.models import StateSpace
from plantwise.workflows.run import run_workflow

DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT_S = 60.0


def _same_model(a: object, b: object) -> None:
    """Equal to 1e-12 relative to the largest entry: StateSpace matrices, or polynomial parameters and covariance."""
    if isinstance(a, StateSpace):
        assert isinstance(b, StateSpace)
        pairs = [(np.asarray(getattr(a, m)), np.asarray(getattr(b, m))) for m in ("A", "B", "C", "D")]
    else:
        assert type(a) is type(b)
        pairs = [(a.parameters, b.parameters), (a.covariance, b.covariance)]
    for x, y in pairs:
        assert x.shape == y.shape
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, float(np.abs(x).max(initial=0.0))))


def _stop(processes: list[subprocess.Popen]) -> None:
    """Terminate the processes (workers first, then the scheduler); kill their groups if they linger."""
    for process in reversed(processes):
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 20.0
    for process in reversed(processes):
        try:
            process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for process in processes:
        # Each was started in its own session, so its group holds it and the nanny's worker process.
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        process.wait()


@pytest.fixture
def dask_client(tmp_path: Path) -> Iterator[object]:
    """A client of a ``dask scheduler`` with two single-threaded ``dask worker`` processes, all started here."""
    if not DASK.exists():
        pytest.skip(f"the dask command line is not installed beside {sys.executable} (pip install 'dask[distributed]')")
    distributed = pytest.importorskip("dask.distributed")
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    processes: list[subprocess.Popen] = []
    logs: list[Path] = []

    def start(name: str, *arguments: str) -> subprocess.Popen:
        log = tmp_path / f"{name}.log"
        logs.append(log)
        with log.open("w") as out:
            process = subprocess.Popen([str(DASK), *arguments], stdout=out, stderr=subprocess.STDOUT, env=env,
                                       cwd=tmp_path, start_new_session=True)
        processes.append(process)
        return process

    def tails() -> str:
        return "\n".join(f"--- {log.name}\n{log.read_text(errors='replace')[-1500:]}" for log in logs if log.exists())

    client = None
    try:
        scheduler = start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                          "--scheduler-file", str(scheduler_file))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            assert scheduler.poll() is None, f"the scheduler exited ({scheduler.returncode}):\n{tails()}"
            assert time.monotonic() < deadline, f"no scheduler file after {START_TIMEOUT_S} s:\n{tails()}"
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        for k in range(2):
            start(f"worker-{k}", "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                  "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", "--name", f"worker-{k}",
                  "--local-directory", str(tmp_path / f"worker-{k}"), "--death-timeout", "60s")
        client = distributed.Client(address, timeout="30s")
        try:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        except TimeoutError:
            pytest.fail(f"two workers did not join in {START_TIMEOUT_S} s:\n{tails()}")
        yield client
    finally:
        if client is not None:
            try:
                client.shutdown()  # scheduler and workers close themselves; _stop then waits for them
            except Exception:  # a cluster that failed half-way is stopped by the signals below
                client.close()
        _stop(processes)


def test_scheduler_and_two_worker_processes_give_the_serial_models(dask_client, run2, demo2, tmp_path):
    from dask.distributed import get_task_stream

    workers = dask_client.run(os.getpid)
    assert len(workers) == 2 and os.getpid() not in workers.values()
    with get_task_stream(dask_client) as stream:
        parallel = run_workflow(demo2["plant"], [demo2["step_test"], demo2["routine"]],
                                validation=demo2["validation"], monitoring=demo2["monitoring"], store=None,
                                output_dir=tmp_path / "out", client=dask_client, report=False)
    assert {task["worker"] for task in stream.data} == set(workers), "both worker processes took tasks"

    assert list(parallel.units) == list(run2.units)
    for name, unit in parallel.units.items():
        serial = run2.units[name]
        _same_model(unit.model, serial.model)
        assert list(unit.individual) == list(serial.individual)
        for exp, model in unit.individual.items():
            _same_model(model, serial.individual[exp])
        if serial.noise is None:
            assert unit.noise is None
        else:
            for mine, theirs in zip(unit.noise, serial.noise):
                np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12 * max(1.0, np.abs(theirs).max()))

    assert [(r.group, r.units_on) for r in parallel.reductions] == [(r.group, r.units_on) for r in run2.reductions]
    for mine, serial in zip(parallel.reductions, run2.reductions):
        assert (mine.order, mine.states_full, mine.states_reduced, mine.stable) == \
            (serial.order, serial.states_full, serial.states_reduced, serial.stable)
        _same_model(mine.reduced, serial.reduced)
        assert mine.hinf_error == pytest.approx(serial.hinf_error, rel=1e-9, abs=1e-12)
        assert mine.hinf_full == pytest.approx(serial.hinf_full, rel=1e-9, abs=1e-12)
    assert parallel.summary()["median_fit"] == pytest.approx(run2.summary()["median_fit"], rel=1e-9)
    assert parallel.summary()["alarmed_units"] == run2.summary()["alarmed_units"]
