"""The store's tables and transactions, in SQLAlchemy Core for every database.

SQLite (the default) is set up for safe concurrent use by several processes:
write-ahead logging (switched on by the first write, and off again by the last
writer to close, so that a store nobody writes is one file that reading leaves
bit for bit as it was), a busy timeout, and SQLite's own transaction control in
place of the ``sqlite3`` module's implicit one, so that a write transaction is
``BEGIN IMMEDIATE``: it takes the write lock before it reads the latest
version number, and two writers can never allocate the same number. PostgreSQL
(``postgresql+psycopg://``, tested against a real server) gets the same order from
a transaction-level advisory lock taken first in every write transaction. Other
databases get the same statements; there the primary key on (name, version)
catches a concurrent allocation and the caller retries.

Every SQLAlchemy or driver error leaves this module as a
:class:`~plantwise.errors.StoreError` that names the store and the action.
"""

from __future__ import annotations

import functools
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Connection, Engine

from plantwise.errors import MissingDependencyError, StoreError

__all__ = [
    "SCHEMA_VERSION",
    "metadata",
    "models",
    "active",
    "info",
    "open_engine",
    "read",
    "write",
    "translate_errors",
    "prepare",
    "release",
]

SCHEMA_VERSION = 1

metadata = sa.MetaData()

info = sa.Table(
    "plantwise_store",
    metadata,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
)

models = sa.Table(
    "plantwise_models",
    metadata,
    sa.Column("name", sa.String(255), primary_key=True),
    sa.Column("version", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("kind", sa.String(32), nullable=False),
    sa.Column("created", sa.String(40), nullable=False),
    sa.Column("note", sa.Text, nullable=False),
    sa.Column("method", sa.String(64)),
    sa.Column("data_fingerprint", sa.String(128)),
    sa.Column("fit_percent", sa.Float),
    sa.Column("document", sa.Text, nullable=False),
    sa.Index("ix_plantwise_models_fingerprint", "data_fingerprint"),
)

active = sa.Table(
    "plantwise_active",
    metadata,
    sa.Column("name", sa.String(255), primary_key=True),
    sa.Column("version", sa.Integer, nullable=False),
    sa.ForeignKeyConstraint(["name", "version"], ["plantwise_models.name", "plantwise_models.version"]),
)

_WRITE = "plantwise_write"
# The key of the writers' advisory lock on PostgreSQL: the bytes of "plantwise" as a signed 64-bit integer.
_ADVISORY_LOCK = int.from_bytes(b"plantwise"[:8], "big", signed=True)


@contextmanager
def translate_errors(url: str, action: str) -> Iterator[None]:
    """Turn database errors inside the block into a StoreError about ``action`` on ``url``."""
    try:
        yield
    except sa.exc.SQLAlchemyError as exc:
        reason = getattr(exc, "orig", None) or exc
        hint = ""
        if "not a database" in str(reason) or "malformed" in str(reason):
            hint = "; the file is not a valid SQLite database (damaged, or another format)"
        raise StoreError(f"model store {url}: cannot {action}: {reason}{hint}.") from exc


_SQLITE_MAGIC = b"SQLite format 3\x00"


def inspect_sqlite_file(path: Any, url: str) -> None:
    """Refuse, without writing to it, a file that is not SQLite or holds another application's tables.

    Read with the sqlite3 module as an immutable file (``immutable=1``): nothing about the file changes,
    not its journal mode nor its header. An empty file is a new database.

    Raises
    ------
    StoreError
        Not an SQLite file, or tables but no plantwise store among them.
    """
    from pathlib import Path

    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        return
    with open(path, "rb") as handle:
        magic = handle.read(len(_SQLITE_MAGIC))
    if magic != _SQLITE_MAGIC:
        raise StoreError(f"model store {url}: {path} is not an SQLite database (another format, or damaged); "
                         "nothing was changed. Give a new file name for the store.")
    try:
        conn = sqlite3.connect(f"file:{path}?immutable=1", uri=True)  # no -wal or -shm file either
        try:
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            conn.close()
    except sqlite3.Error:
        return  # a database being written right now, or in a read-only folder: the engine will say
    if tables and info.name not in tables:
        raise StoreError(
            f"model store {url}: {path} is a database of another application (tables {sorted(tables)[:5]}); "
            "nothing was changed. A plantwise store needs its own file."
        )


def open_engine(url: str, timeout: float, read_only: bool = False) -> Engine:
    """Create the engine; for SQLite add WAL, the busy timeout and explicit BEGIN.

    ``url`` must be a valid SQLAlchemy URL. ``read_only`` opens an SQLite file with
    ``mode=ro`` (``immutable=1`` in a folder that cannot be written, where SQLite could not
    create its shared-memory file) and leaves its journal mode alone; a PostgreSQL session is
    opened with ``default_transaction_read_only``.

    Raises
    ------
    MissingDependencyError
        The URL names a database driver that is not installed.
    """
    parsed = sa.make_url(url)
    sqlite = parsed.get_backend_name() == "sqlite"
    if sqlite and read_only and parsed.database not in (None, "", ":memory:"):
        import os
        from pathlib import Path

        path = Path(parsed.database)
        flag = "mode=ro" if os.access(path.parent, os.W_OK) else "immutable=1"

        def connect() -> sqlite3.Connection:
            conn = sqlite3.connect(f"file:{path}?{flag}", uri=True, timeout=timeout)
            conn.isolation_level = None
            return conn

        engine = sa.create_engine("sqlite://", creator=connect)
        event.listen(engine, "begin", _sqlite_begin)
        return engine
    connect_args: dict[str, Any] = {}
    if sqlite:
        connect_args["timeout"] = timeout
    elif parsed.get_backend_name() == "postgresql" and read_only:
        connect_args["options"] = "-c default_transaction_read_only=on"
    try:
        engine = sa.create_engine(url, connect_args=connect_args)
    except (ImportError, sa.exc.NoSuchModuleError) as exc:
        raise MissingDependencyError(
            f"the database driver for {parsed.render_as_string(hide_password=True)!r} is not installed "
            f"({exc}); install it with pip, e.g. `pip install psycopg` for postgresql+psycopg://."
        ) from None
    if sqlite:
        engine.plantwise_wrote = False
        event.listen(engine, "connect", _sqlite_connect)
        event.listen(engine, "begin", functools.partial(_sqlite_begin, timeout=timeout))
    return engine


def release(engine: Engine, sqlite_file: str | None) -> None:
    """Dispose of ``engine``; then, if it wrote and no other connection has ``sqlite_file`` open, leave WAL.

    Switching out of WAL needs the only connection to the file; with a zero busy timeout the switch
    is skipped at once when another process has the store open (it keeps WAL, and its own close
    will try again). A process killed while writing never gets here and leaves WAL in place, which
    the next connection recovers from as usual.
    """
    engine.dispose()
    if sqlite_file is None or not getattr(engine, "plantwise_wrote", False):
        return
    try:
        conn = sqlite3.connect(sqlite_file, timeout=0, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=DELETE")
        finally:
            conn.close()
    except sqlite3.Error:
        pass


def _sqlite_connect(dbapi_connection: Any, _record: Any) -> None:
    # Hand transaction control to SQLite itself; _sqlite_begin emits BEGIN. These settings belong to
    # the connection: the file is not touched until the first write transaction.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    try:
        # FULL: a committed version survives a power cut too, not only a killed process.
        cursor.execute("PRAGMA synchronous=FULL")
        cursor.execute("PRAGMA foreign_keys=ON")
    finally:
        cursor.close()


def _set_wal(cursor: Any, deadline: float) -> None:
    """Switch to write-ahead logging, waiting while other processes switch a new file too.

    Processes that convert a fresh file at the same moment get SQLITE_BUSY at
    once: SQLite skips the busy handler there to avoid a deadlock.
    """
    while True:
        try:
            cursor.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as exc:
            if getattr(exc, "sqlite_errorname", "") != "SQLITE_BUSY" or time.monotonic() > deadline:
                raise
            time.sleep(0.005)


def _sqlite_begin(conn: Connection, timeout: float | None = None) -> None:
    if not conn.get_execution_options().get(_WRITE):
        conn.exec_driver_sql("BEGIN")
        return
    # A file is switched to write-ahead logging by its first write, not by opening or reading it.
    cursor = conn.connection.dbapi_connection.cursor()
    try:
        if cursor.execute("PRAGMA journal_mode").fetchone()[0] != "wal":
            _set_wal(cursor, time.monotonic() + (timeout or 0.0))
    finally:
        cursor.close()
    conn.engine.plantwise_wrote = True
    conn.exec_driver_sql("BEGIN IMMEDIATE")


@contextmanager
def read(engine: Engine) -> Iterator[Connection]:
    """A read transaction: one consistent snapshot of the store."""
    with engine.connect() as conn, conn.begin():
        yield conn


@contextmanager
def write(engine: Engine) -> Iterator[Connection]:
    """A write transaction: committed whole at the end of the block, or not at all.

    Writers of one store take turns, as SQLite's ``BEGIN IMMEDIATE`` makes them: on PostgreSQL the
    transaction first takes a transaction-level advisory lock, so it reads the latest version number
    only once no other writer can allocate one, and it is released by commit, rollback or the death of
    the connection's process.
    """
    with engine.connect() as conn:
        conn.execution_options(**{_WRITE: True})
        with conn.begin():
            if conn.dialect.name == "postgresql":
                conn.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": _ADVISORY_LOCK})
            yield conn


def prepare(engine: Engine, url: str, create: bool) -> None:
    """Check that ``engine`` holds a plantwise store of this schema; create it if allowed.

    Raises
    ------
    StoreError
        The database has no store and ``create`` is False, its store has
        another schema version, or it holds foreign tables of the store's names.
    """
    with translate_errors(url, "open the store"):
        with read(engine) as conn:
            found = _schema_version(conn, url)
        if found is not None:
            return
        if not create:
            raise StoreError(f"{url} holds no plantwise model store; create one with ModelStore({url!r}).")
        with write(engine) as conn:
            # Re-checked under the write lock: another process may have created it meanwhile.
            if _schema_version(conn, url) is None:
                metadata.create_all(conn)
                conn.execute(sa.insert(info).values(key="schema_version", value=str(SCHEMA_VERSION)))


def _schema_version(conn: Connection, url: str) -> int | None:
    tables = set(sa.inspect(conn).get_table_names())
    ours = {t.name for t in metadata.sorted_tables}
    if info.name not in tables:
        clash = sorted(tables & ours)
        if clash:
            raise StoreError(f"{url} has tables {clash} that do not belong to a plantwise model store.")
        return None
    value = conn.execute(sa.select(info.c.value).where(info.c.key == "schema_version")).scalar()
    if value != str(SCHEMA_VERSION):
        raise StoreError(
            f"{url} is a plantwise model store of schema version {value}; this plantwise reads version "
            f"{SCHEMA_VERSION}. Open it with the plantwise version that wrote it and export the models."
        )
    return SCHEMA_VERSION
