"""ModelStore: versions, the active tag, records, export, and clear errors for bad names, versions and files."""

from __future__ import annotations

import json
import sqlite3
from datetime import datetime, timezone

import numpy as np
import pytest

from plantwise.errors import MissingDependencyError, StoreError
from plantwise.models import ARX, FIR, Provenance, StateSpace
from plantwise.store import ModelStore, VersionInfo, from_document, modelstore


def _arx(a1: float, fit: float = 91.5) -> ARX:
    prov = Provenance(method="arx", options={"na": 1}, data_fingerprint="f" * 64, n_samples=100, fit_percent=fit)
    return ARX(a=[1.0, a1], b=[[1.0]], covariance=np.eye(2), provenance=prov)


@pytest.fixture
def store(store_url):
    with ModelStore(store_url) as s:
        yield s


def test_versions_count_up_from_one_per_name(store):
    assert [store.put("boiler1", _arx(-0.5)) for _ in range(3)] == [1, 2, 3]
    assert store.put("boiler2", _arx(-0.5)) == 1
    assert store.names() == ["boiler1", "boiler2"]


def test_get_returns_the_latest_version_until_one_is_tagged_active(store):
    for a1 in (-0.1, -0.2, -0.3):
        store.put("boiler1", _arx(a1))
    assert store.get("boiler1").a[1] == -0.3
    assert store.active("boiler1") is None
    store.tag_active("boiler1", 2)
    assert store.active("boiler1") == 2
    assert store.get("boiler1").a[1] == -0.2
    assert store.get("boiler1", 1).a[1] == -0.1
    store.put("boiler1", _arx(-0.4))
    assert store.get("boiler1").a[1] == -0.2, "a new version must not move the active tag"
    store.tag_active("boiler1", 4)
    assert [v.active for v in store.versions("boiler1")] == [False, False, False, True]


def test_version_records_carry_provenance_note_and_utc_time(store):
    before = datetime.now(timezone.utc)
    store.put("boiler1", _arx(-0.5, fit=87.25), note="step test 2024-05")
    store.put("boiler1", StateSpace([[0.5]], [[1.0]], [[1.0]]))
    first, second = store.versions("boiler1")
    assert first == VersionInfo(
        version=1, created=first.created, kind="arx", note="step test 2024-05", method="arx",
        fingerprint="f" * 64, fit=87.25, active=False,
    )
    created = datetime.fromisoformat(first.created)
    assert created.utcoffset().total_seconds() == 0 and created >= before
    assert (second.kind, second.method, second.fingerprint, second.fit) == ("statespace", None, None, None)
    assert second.note == ""
    assert store.info("boiler1") == second
    with pytest.raises(AttributeError):
        first.note = "changed"


def test_a_fit_that_was_not_computed_is_recorded_as_missing(store):
    store.put("unit", ARX(a=[1.0, -0.5], b=[[1.0]], provenance=Provenance(method="arx")))
    assert store.info("unit").fit is None


def test_store_persists_across_reopening(tmp_path):
    with ModelStore(tmp_path / "m.db") as s:
        s.put("unit", _arx(-0.5))
        s.tag_active("unit", 1)
    with ModelStore(f"sqlite:///{tmp_path / 'm.db'}") as s:
        assert s.active("unit") == 1 and s.get("unit").a[1] == -0.5
        assert s.put("unit", _arx(-0.6)) == 2


def test_unknown_names_and_versions_raise_store_error_naming_what_exists(store):
    store.put("boiler1", _arx(-0.5))
    with pytest.raises(StoreError, match=r"no model named 'boiler9'.*\['boiler1'\]"):
        store.get("boiler9")
    with pytest.raises(StoreError, match="no version 5; stored versions are 1 to 1"):
        store.get("boiler1", 5)
    with pytest.raises(StoreError, match="no version 2"):
        store.tag_active("boiler1", 2)
    with pytest.raises(StoreError, match="no model named"):
        store.versions("boiler9")
    with pytest.raises(StoreError, match="no model named"):
        store.active("boiler9")
    with pytest.raises(StoreError, match="version must be an integer"):
        store.get("boiler1", "1")


def test_bad_names_and_notes_are_refused(store):
    with pytest.raises(StoreError, match="non-empty string"):
        store.put("  ", _arx(-0.5))
    with pytest.raises(StoreError, match="note must be a string"):
        store.put("unit", _arx(-0.5), note=3)


def test_export_writes_a_json_document_that_rebuilds_the_model(store, tmp_path):
    model = FIR(b=[[0.1, 0.2, 1.0 / 3.0]], covariance=np.eye(3) / 3.0)
    store.put("unit", FIR(b=[[1.0]]))
    store.put("unit", model)
    path = store.export("unit", 2, tmp_path / "unit.json")
    back = from_document(json.loads(path.read_text()))
    assert np.array_equal(back.parameters, model.parameters)
    assert np.array_equal(back.normalized_covariance, model.normalized_covariance)
    store.tag_active("unit", 1)
    assert json.loads(store.export("unit", None, tmp_path / "active.json").read_text()) == store.document("unit", 1)


def test_export_to_a_missing_folder_raises_store_error(store, tmp_path):
    store.put("unit", FIR(b=[[1.0]]))
    with pytest.raises(StoreError, match="cannot write"):
        store.export("unit", 1, tmp_path / "missing" / "unit.json")


def test_a_file_that_is_not_a_database_raises_store_error(tmp_path):
    path = tmp_path / "models.db"
    path.write_bytes(b"this is a CSV file, not SQLite\n" * 200)
    with pytest.raises(StoreError, match="is not an SQLite database .* nothing was changed"):
        ModelStore(path)
    assert path.read_bytes() == b"this is a CSV file, not SQLite\n" * 200


def _digest(folder):
    import hashlib

    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_a_foreign_database_is_refused_and_left_as_it_was(tmp_path):
    import sqlite3

    path = tmp_path / "app.db"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
        conn.execute("INSERT INTO customers VALUES (1, 'a')")
    before = _digest(tmp_path)
    for kwargs in ({}, {"create": False}, {"read_only": True}):
        with pytest.raises(StoreError, match=r"another application \(tables \['customers'\]\); nothing was changed"):
            ModelStore(path, **kwargs)
    assert _digest(tmp_path) == before  # no WAL switch, no plantwise tables, no -wal/-shm files


def test_reading_needs_no_write_access_and_writing_read_only_is_refused(tmp_path, monkeypatch):
    import os

    path = tmp_path / "store" / "models.db"
    path.parent.mkdir()
    with ModelStore(path) as s:
        s.put("unit", _arx(-0.5), note="first")
    before = _digest(path.parent)
    # A folder without write access (as root, file modes do not stop writes: the check is os.access).
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if mode == os.W_OK else real_access(p, mode, **kw))
    with ModelStore(path, read_only=True) as s:
        assert s.get("unit").parameters.tolist() == _arx(-0.5).parameters.tolist()
        with pytest.raises(StoreError, match="opened read-only; cannot store a version"):
            s.put("unit", _arx(-0.6))
    assert _digest(path.parent) == before  # no -wal or -shm file, the database unchanged


def test_an_empty_file_is_refused_for_reading_and_left_empty(tmp_path):
    path = tmp_path / "empty.db"
    path.write_bytes(b"")
    with pytest.raises(StoreError, match="holds no plantwise model store"):
        ModelStore(path, read_only=True)
    assert path.read_bytes() == b"" and _digest(tmp_path) == {"empty.db": _digest(tmp_path)["empty.db"]}


def test_a_damaged_database_raises_store_error_not_a_driver_error(tmp_path):
    path = tmp_path / "models.db"
    with ModelStore(path) as s:
        for i in range(30):
            s.put("unit", StateSpace(np.full((20, 20), 0.01 * i), np.ones((20, 1)), np.ones((1, 20))))
    raw = bytearray(path.read_bytes())
    raw[4096:] = b"\xff" * (len(raw) - 4096)  # keep the header page, destroy the rest
    path.write_bytes(bytes(raw))
    with pytest.raises(StoreError, match="model store .*malformed"):
        with ModelStore(path) as s:
            s.versions("unit")


def test_a_stored_document_that_does_not_load_raises_store_error(tmp_path):
    path = tmp_path / "models.db"
    with ModelStore(path) as s:
        s.put("unit", _arx(-0.5))
        s.put("unit", _arx(-0.6))
    with sqlite3.connect(path) as con:
        con.execute("UPDATE plantwise_models SET document = '{\"structure\": \"arx\"' WHERE version = 1")
        con.execute("UPDATE plantwise_models SET document = '{\"structure\": \"arx\"}' WHERE version = 2")
    con.close()
    with ModelStore(path) as s:
        with pytest.raises(StoreError, match="'unit' v1 .* is damaged: the stored document is not valid JSON"):
            s.get("unit", 1)
        with pytest.raises(StoreError, match="'unit' v2 .* does not load: the arx document does not load"):
            s.get("unit", 2)


def test_opening_without_create_refuses_missing_files_and_stores(tmp_path):
    with pytest.raises(StoreError, match="no model store file"):
        ModelStore(tmp_path / "typo.db", create=False)
    assert not (tmp_path / "typo.db").exists()
    sqlite3.connect(tmp_path / "other.db").execute("CREATE TABLE readings (t REAL)").connection.close()
    with pytest.raises(StoreError, match="database of another application"):
        ModelStore(tmp_path / "other.db", create=False)
    with pytest.raises(StoreError, match="folder .* does not exist"):
        ModelStore(tmp_path / "missing" / "m.db")


def test_a_store_of_another_schema_version_is_refused(tmp_path):
    path = tmp_path / "m.db"
    ModelStore(path).close()
    with sqlite3.connect(path) as con:
        con.execute("UPDATE plantwise_store SET value = '99' WHERE key = 'schema_version'")
    con.close()
    with pytest.raises(StoreError, match="schema version 99"):
        ModelStore(path)


def test_a_database_with_foreign_tables_of_the_stores_names_is_refused(tmp_path):
    path = tmp_path / "m.db"
    sqlite3.connect(path).execute("CREATE TABLE plantwise_models (x INTEGER)").connection.close()
    with pytest.raises(StoreError, match=r"another application \(tables \['plantwise_models'\]\)"):
        ModelStore(path)


def test_put_retries_when_a_concurrent_writer_took_the_version_number(store, monkeypatch):
    store.put("unit", _arx(-0.5))
    allocate = modelstore._next_version
    stale = iter([1])  # the first attempt sees the number version 1 already has

    def racing(conn, name):
        return next(stale, None) or allocate(conn, name)

    monkeypatch.setattr(modelstore, "_next_version", racing)
    assert store.put("unit", _arx(-0.6)) == 2
    assert [v.version for v in store.versions("unit")] == [1, 2]


def test_database_urls_are_accepted_and_passwords_kept_out_of_messages(tmp_path):
    with ModelStore("sqlite://") as memory:
        assert memory.put("unit", _arx(-0.5)) == 1
    with pytest.raises(MissingDependencyError, match="not installed") as info:
        ModelStore("postgresql+nosuchdriver://engineer:secret@localhost/plant")
    assert "secret" not in str(info.value)


def test_a_read_only_postgresql_session_refuses_writes_in_the_database(postgres_server):
    import sqlalchemy as sa

    from plantwise.store import database as db

    url = postgres_server.new_database()
    with ModelStore(url) as s:
        s.put("unit", _arx(-0.5))
    engine = db.open_engine(url, timeout=5.0, read_only=True)
    try:
        with pytest.raises(sa.exc.InternalError, match="read-only transaction"), db.write(engine) as conn:
            conn.execute(sa.delete(db.models))
    finally:
        engine.dispose()
    with ModelStore(url, read_only=True) as s:
        assert [v.version for v in s.versions("unit")] == [1]


def test_a_store_nobody_writes_is_one_file_that_opening_and_reading_leave_as_it_was(tmp_path):
    path = tmp_path / "models.db"
    with ModelStore(path) as s:
        s.put("unit", _arx(-0.5))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["models.db"]  # the writer left WAL on closing
    before = _digest(tmp_path)
    for read_only in (True, False):
        with ModelStore(path, read_only=read_only) as s:
            assert [v.version for v in s.versions("unit")] == [1]
            s.get("unit")
        assert _digest(tmp_path) == before
    while_open = ModelStore(path)
    while_open.put("unit", _arx(-0.6))
    with ModelStore(path) as other:
        other.put("unit", _arx(-0.7))
    assert (tmp_path / "models.db-wal").exists(), "WAL stays while another writer has the store open"
    while_open.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["models.db"]
    with ModelStore(path, read_only=True) as s:
        assert [v.version for v in s.versions("unit")] == [1, 2, 3]
