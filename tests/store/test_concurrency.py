"""Crash safety and concurrent writers, with real processes on one store: an SQLite file, and a
database on a real PostgreSQL server (``store_url``, see conftest.py).

A writer process puts versions in a loop and prints each version number once
``put`` has returned. The crash tests kill it with SIGKILL, at a random moment
of the loop (twelve times on one store) and once while its INSERT has run but
the transaction is not committed. The store must then open, hold versions 1..k
with k the last acknowledged version (or one more, if the kill fell between
commit and print), every one of them complete and loading to exactly the model
that was put. Two and four writers at once, 200 puts each, must share out the
version numbers of one name without duplicates or gaps.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from plantwise.store import ModelStore, to_document
from plantwise.store.database import _set_wal

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL is POSIX")

MODEL_CODE = """
import numpy as np
from plantwise.models import StateSpace

def model(item: int) -> StateSpace:
    # 40 states: a version is ~35 kB of JSON, so a put spends its time in the database write.
    rng = np.random.default_rng(item)
    A = 0.9 * np.diag(rng.uniform(0.1, 1.0, 40)) + 1e-3 * rng.standard_normal((40, 40))
    return StateSpace(A, rng.standard_normal((40, 2)), rng.standard_normal((3, 40)), name=f"item{item}")
"""

WRITER = MODEL_CODE + """
import sys, time
from pathlib import Path
from plantwise.store import ModelStore

db, names, count, hold, go = sys.argv[1], sys.argv[2].split(","), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
if go != "-":
    print("ready", flush=True)
    while not Path(go).exists():
        time.sleep(0.001)
store = ModelStore(db)  # opened after the start signal: concurrent writers also race to create the store
for item in range(1, count + 1):
    if item == hold:
        from sqlalchemy import event
        from sqlalchemy.engine import Engine

        @event.listens_for(Engine, "after_cursor_execute")
        def pause(conn, cursor, statement, *args):
            if statement.startswith("INSERT INTO plantwise_models"):
                print(f"inserted {item}, not committed", flush=True)
                time.sleep(600)
    name = names[item % len(names)]
    version = store.put(name, model(item), note=f"{sys.argv[6]} item {item}")
    print(f"{name} {version} {item}", flush=True)
"""


def _model(item: int):
    namespace: dict = {}
    exec(MODEL_CODE, namespace)
    return namespace["model"](item)


def _start(tmp_path: Path, db: str, names: str, count: int, hold: int = 0, go: str = "-", tag: str = "w"):
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(WRITER))
    return subprocess.Popen(
        [sys.executable, str(script), db, names, str(count), str(hold), go, tag],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _sqlite_file(url: str) -> Path | None:
    return Path(url.removeprefix("sqlite:///")) if url.startswith("sqlite:///") else None


def _check_complete(db: str, name: str) -> list[int]:
    """Open the store after a crash; every version must be there, consecutive, and load exactly."""
    path = _sqlite_file(db)
    if path is not None:
        with sqlite3.connect(path) as con:
            assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        con.close()
    with ModelStore(db, create=False) as store:
        infos = store.versions(name)
        numbers = [v.version for v in infos]
        assert numbers == list(range(1, len(numbers) + 1))
        for info in infos:
            item = int(info.note.split()[-1])
            assert json.dumps(to_document(store.get(name, info.version))) == json.dumps(to_document(_model(item)))
    return numbers


def test_killing_a_writer_at_random_moments_loses_no_committed_version(store_url, tmp_path):
    db = store_url
    rng = np.random.default_rng(0)
    trials = 12
    for round_ in range(trials):
        writer = _start(tmp_path, db, "boiler", count=10_000)
        acked = []
        while len(acked) < 8:
            acked.append(int(writer.stdout.readline().split()[1]))
        time.sleep(rng.uniform(0.0, 0.02))  # lands anywhere in a put: building, encoding, inserting, committing
        os.kill(writer.pid, signal.SIGKILL)
        rest, _ = writer.communicate()
        assert writer.returncode == -signal.SIGKILL
        acked += [int(line.split()[1]) for line in rest.splitlines()]
        found = _check_complete(db, "boiler")
        print(f"round {round_}: last acknowledged v{acked[-1]}, found v1..v{found[-1]}")
        assert found[-1] in (acked[-1], acked[-1] + 1)
    assert acked[-1] >= 8 * trials, "each round must add versions to the same store"
    print(f"{db.split(':')[0]}: {trials} SIGKILL trials, v1..v{found[-1]} contiguous and exact, none lost")


def test_a_writer_killed_inside_its_transaction_leaves_no_trace(store_url, tmp_path):
    db = store_url
    writer = _start(tmp_path, db, "boiler", count=100, hold=25)
    for _ in range(24):
        writer.stdout.readline()
    assert writer.stdout.readline().strip() == "inserted 25, not committed"
    os.kill(writer.pid, signal.SIGKILL)
    writer.communicate()
    if _sqlite_file(db) is not None:
        assert Path(f"{_sqlite_file(db)}-wal").exists(), "the writer must have died without closing the store"
    assert _check_complete(db, "boiler") == list(range(1, 25))
    with ModelStore(db) as store:
        assert store.put("boiler", _model(25), note="w item 25") == 25


def test_connections_switching_a_new_file_to_wal_at_once_all_succeed(tmp_path):
    """SQLite answers SQLITE_BUSY at once, without waiting, to some of several connections that switch a
    new file to WAL at the same moment (about 1 in 40 here without the retry); none may fail.

    Threads with their own connections meet SQLite's locks as processes do, and a barrier lines them up
    more tightly than process start-up could.
    """
    failures = []

    def switch(path: Path, barrier: threading.Barrier) -> None:
        cursor = sqlite3.connect(path, timeout=30, isolation_level=None, check_same_thread=False).cursor()
        barrier.wait()
        try:
            _set_wal(cursor, time.monotonic() + 30)
            assert cursor.execute("PRAGMA journal_mode").fetchone() == ("wal",)
        except sqlite3.OperationalError as exc:
            failures.append(str(exc))
        finally:
            cursor.connection.close()

    for trial in range(200):
        barrier = threading.Barrier(4)
        threads = [threading.Thread(target=switch, args=(tmp_path / f"{trial}.db", barrier)) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert failures == []


@pytest.mark.parametrize("n_writers", [2, 4])
def test_concurrent_writers_never_duplicate_or_skip_version_numbers(store_url, tmp_path, n_writers):
    db, go = store_url, tmp_path / "go"
    count = 200
    tags = "abcd"[:n_writers]
    writers = [_start(tmp_path, db, f"shared,{tag}", count, go=str(go), tag=tag) for tag in tags]
    for w in writers:
        assert w.stdout.readline().strip() == "ready"
    go.touch()
    outputs = [w.communicate(timeout=600) for w in writers]
    for w, (_, err) in zip(writers, outputs):
        assert w.returncode == 0, err
    got = {tag: [line.split() for line in out.splitlines()] for tag, (out, _) in zip(tags, outputs)}
    n_shared = n_writers * count // 2
    with ModelStore(db, create=False) as store:
        shared = store.versions("shared")
        assert [v.version for v in shared] == list(range(1, n_shared + 1))
        for tag in tags:
            mine = [int(v) for name, v, _ in got[tag] if name == "shared"]
            assert mine == sorted(mine), "a writer's own versions must increase"
            assert [v.version for v in store.versions(tag)] == list(range(1, count // 2 + 1))
            by_version = {int(v): int(item) for name, v, item in got[tag] if name == "shared"}
            for version, item in by_version.items():
                assert shared[version - 1].note == f"{tag} item {item}"
        order = "".join(v.note[0] for v in shared)
    switches = sum(a != b for a, b in zip(order, order[1:]))
    print(f"{db.split(':')[0]}: {n_writers} writers x {count} puts: shared v1..v{n_shared} contiguous, "
          f"no duplicates, {switches} switches between writers")
    assert switches >= 2, "the writers did not overlap in time; the test did not exercise concurrency"
    assert set(_check_complete(db, "shared")) == set(range(1, n_shared + 1))
