"""The model store: versioned submodels and plants with provenance, in SQLite or any SQL database."""

from __future__ import annotations

import json
import math
import os
import weakref
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from plantwise.errors import StoreError
from plantwise.store import database as db
from plantwise.store.diff import ModelDiff, diff_documents
from plantwise.store.serialize import document_kind, dumps, from_document, loads, to_document

__all__ = ["ModelStore", "VersionInfo"]

_PUT_ATTEMPTS = 5


@dataclass(frozen=True)
class VersionInfo:
    """The searchable record of one stored version.

    Attributes
    ----------
    version : int
        1, 2, ... per name.
    created : str
        UTC time of storage, ISO 8601 (``2025-01-31T12:00:00.000000+00:00``).
    kind : str
        ``"statespace"``, ``"arx"``, ``"fir"``, ``"oe"``, ``"armax"``,
        ``"polynomial"`` or ``"plant"``.
    note : str
        Free text given to :meth:`ModelStore.put`.
    method : str or None
        Estimation method from the model's provenance.
    fingerprint : str or None
        Fingerprint of the estimation data (:meth:`plantwise.data.IOData.fingerprint`).
    fit : float or None
        Fit on the estimation data in %, from the provenance.
    active : bool
        Whether this version is the one tagged active for its name.
    """

    version: int
    created: str
    kind: str
    note: str
    method: str | None
    fingerprint: str | None
    fit: float | None
    active: bool


class ModelStore:
    """Versioned storage of models and plants, with provenance and free-text notes.

    Every :meth:`put` under a name adds the next version (1, 2, ...); nothing
    is overwritten. One version per name may be tagged active; :meth:`get`
    returns it by default (else the latest). A model is kept as the JSON text
    of its own ``to_dict()`` (parameter mean, covariance, provenance with
    method, options, data fingerprint and fit figures) beside searchable
    columns. No pickle.

    Parameters
    ----------
    url : str or path-like, default "models.db"
        An SQLite file name, or any SQLAlchemy URL (``sqlite:///path``,
        ``postgresql+psycopg://user@host/db`` where that driver is installed).
    create : bool, default True
        Create the store if the database has none. With False a missing file
        or store raises :class:`StoreError` (for read-only use, e.g. the CLI).
    timeout : float, default 30.0
        Seconds an SQLite writer waits for another one to finish.
    read_only : bool, default False
        Open for reading only (implies ``create=False``): an SQLite file is opened with
        ``mode=ro`` and its journal mode is left alone, so a store in a folder or file without
        write access can be read; writes raise :class:`StoreError`.

    Before anything is opened, an existing SQLite file that is not SQLite, or that holds
    another application's tables and no plantwise store, is refused without being changed.

    Raises
    ------
    StoreError
        The file is not an SQLite database, the database holds a store of
        another schema version, or (``create=False``) there is no store.

    Notes
    -----
    The model management of the seed (Background; Sec. 1, subtask T3.1.1,
    consistent modelling and self-maintaining models): every identified,
    merged or reduced model is kept with its provenance, so a plant can be
    rebuilt from the versions it was assembled from.

    Writes are transactions: a process killed during :meth:`put` leaves the
    store as it was before that call. On SQLite the store uses write-ahead
    logging and ``BEGIN IMMEDIATE`` write transactions, so several processes
    can read and write one file at once; the version number is allocated in
    the transaction that inserts it, so no two writers get the same number.

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> store = ModelStore("sqlite://")  # in memory; a file: ModelStore("models.db")
    >>> store.put("boiler1", ARX(a=[1, -0.5], b=[[1.0]]), note="first step test")
    1
    >>> store.put("boiler1", ARX(a=[1, -0.6], b=[[1.0]]), note="second step test")
    2
    >>> store.get("boiler1").a
    array([ 1. , -0.6])
    >>> store.tag_active("boiler1", 1)
    >>> store.get("boiler1").a
    array([ 1. , -0.5])
    >>> [(v.version, v.note, v.active) for v in store.versions("boiler1")]
    [(1, 'first step test', True), (2, 'second step test', False)]
    >>> print(store.diff("boiler1", 1, 2))
    boiler1 v1 -> boiler1 v2: 1 change
    ~ parameters.a1: -0.5 -> -0.6
    """

    def __init__(
        self, url: str | os.PathLike[str] = "models.db", *, create: bool = True, timeout: float = 30.0,
        read_only: bool = False,
    ) -> None:
        create = create and not read_only
        full_url = _as_url(url, create)
        # Messages and repr show the URL without its password.
        self._url = sa.make_url(full_url).render_as_string(hide_password=True)
        self._read_only = bool(read_only)
        parsed = sa.make_url(full_url)
        if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
            db.inspect_sqlite_file(parsed.database, self._url)
        self._engine = db.open_engine(full_url, timeout, read_only=self._read_only)
        try:
            db.prepare(self._engine, self._url, create)
        except BaseException:
            self._engine.dispose()
            raise
        sqlite_file = None if self._read_only or parsed.get_backend_name() != "sqlite" else parsed.database
        # Run by close(), by garbage collection or at exit, whichever comes first.
        self._finalizer = weakref.finalize(self, db.release, self._engine, sqlite_file)

    def _require_writable(self, action: str) -> None:
        if self._read_only:
            raise StoreError(f"model store {self._url} was opened read-only; cannot {action}.")

    @property
    def url(self) -> str:
        """The SQLAlchemy URL of the database (password hidden)."""
        return self._url

    def __repr__(self) -> str:
        return f"ModelStore({self._url!r})"

    def close(self) -> None:
        """Release the database connections.

        The last writer of an SQLite file to close switches it back from write-ahead logging to a
        rollback journal, so that readers (opened ``mode=ro``) find nothing to create beside it: a
        store that nobody writes is one file that reading leaves bit for bit as it was.
        """
        self._finalizer()

    def __enter__(self) -> ModelStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writing
    def put(self, name: str, model: Any, note: str = "") -> int:
        """Store ``model`` as the next version of ``name`` and return that version number.

        Parameters
        ----------
        name : str
            Model name, e.g. a unit ``"boiler2"`` or a plant ``"boiler house"``.
        model : StateSpace, PolynomialModel or Plant
            The model; its ``to_dict()`` is what is kept.
        note : str
            Free text: why this version exists.

        Returns
        -------
        int
            The new version number (1 for a new name).

        Raises
        ------
        StoreError
            The model is of an unsupported type, its document is not JSON-safe
            or does not load back, or the database refuses the write.
        """
        name = _check_name(name)
        self._require_writable(f"store a version of {name!r}")
        if not isinstance(note, str):
            raise StoreError(f"note must be a string; got {type(note).__name__}.")
        doc = to_document(model)
        text = dumps(doc)
        # Only a document that loads back is stored, so every stored version loads.
        from_document(loads(text))
        provenance = doc.get("provenance") or {}
        row = {
            "name": name,
            "kind": document_kind(doc),
            "note": note,
            "method": provenance.get("method"),
            "data_fingerprint": provenance.get("data_fingerprint"),
            "fit_percent": _finite_or_none(provenance.get("fit_percent")),
            "document": text,
        }
        with db.translate_errors(self._url, f"store a version of {name!r}"):
            for _ in range(_PUT_ATTEMPTS):
                try:
                    with db.write(self._engine) as conn:
                        version = _next_version(conn, name)
                        created = datetime.now(timezone.utc).isoformat(timespec="microseconds")
                        conn.execute(sa.insert(db.models).values(**row, version=version, created=created))
                    return version
                except sa.exc.IntegrityError:
                    # A concurrent writer took this number (databases without BEGIN IMMEDIATE); retry.
                    continue
        raise StoreError(
            f"could not allocate a version number for {name!r} in {_PUT_ATTEMPTS} attempts; "
            "other writers keep taking them. Retry later."
        )

    def tag_active(self, name: str, version: int) -> None:
        """Make ``version`` the active version of ``name`` (the one :meth:`get` returns by default).

        Parameters
        ----------
        name : str
            Stored model name.
        version : int
            An existing version of it; replaces any earlier tag.

        Raises
        ------
        StoreError
            No such name or version.
        """
        _check_version(version)
        self._require_writable(f"tag {name!r} v{version} active")
        with db.translate_errors(self._url, f"tag {name!r} v{version} active"), db.write(self._engine) as conn:
            self._row(conn, name, version)
            conn.execute(sa.delete(db.active).where(db.active.c.name == name))
            conn.execute(sa.insert(db.active).values(name=name, version=version))

    # ------------------------------------------------------------------ reading
    def names(self) -> list[str]:
        """Names with at least one stored version, sorted.

        Returns
        -------
        list of str
            The names.
        """
        with db.translate_errors(self._url, "list names"), db.read(self._engine) as conn:
            return list(conn.execute(sa.select(db.models.c.name).distinct().order_by(db.models.c.name)).scalars())

    def active(self, name: str) -> int | None:
        """The version tagged active for ``name``, or None.

        Parameters
        ----------
        name : str
            Stored model name.

        Returns
        -------
        int or None
            The active version, None when no version is tagged.

        Raises
        ------
        StoreError
            No version of ``name`` is stored.
        """
        with db.translate_errors(self._url, f"read {name!r}"), db.read(self._engine) as conn:
            self._latest(conn, name)
            return _active_version(conn, name)

    def versions(self, name: str) -> list[VersionInfo]:
        """The records of all versions of ``name``, oldest first.

        Parameters
        ----------
        name : str
            Stored model name.

        Returns
        -------
        list of VersionInfo
            One record per version.

        Raises
        ------
        StoreError
            No version of ``name`` is stored.
        """
        with db.translate_errors(self._url, f"read {name!r}"), db.read(self._engine) as conn:
            self._latest(conn, name)
            tagged = _active_version(conn, name)
            rows = conn.execute(
                sa.select(*_INFO_COLUMNS).where(db.models.c.name == name).order_by(db.models.c.version)
            ).all()
        return [_info(r, tagged) for r in rows]

    def info(self, name: str, version: int | None = None) -> VersionInfo:
        """The record of one version (default: the active one, else the latest).

        Parameters
        ----------
        name : str
            Stored model name.
        version : int, optional
            The version; None picks the active one, else the latest.

        Returns
        -------
        VersionInfo
            Its searchable record.

        Raises
        ------
        StoreError
            No such name or version.
        """
        row, tagged = self._fetch(name, version)
        return _info(row, tagged)

    def document(self, name: str, version: int | None = None) -> dict[str, Any]:
        """The stored JSON document of one version (default: the active one, else the latest).

        Parameters
        ----------
        name : str
            Stored model name.
        version : int, optional
            The version; None picks the active one, else the latest.

        Returns
        -------
        dict
            The model's ``to_dict()`` as stored.

        Raises
        ------
        StoreError
            No such name or version, or the stored text is not a JSON object.
        """
        return self._document(name, self._fetch(name, version)[0])

    def get(self, name: str, version: int | None = None) -> Any:
        """The model of one version (default: the active one, else the latest).

        Parameters
        ----------
        name : str
            Stored model name.
        version : int, optional
            The version; None picks the active one, else the latest.

        Returns
        -------
        StateSpace, PolynomialModel or Plant
            The model rebuilt from its document, equal to the one stored.

        Raises
        ------
        StoreError
            No such name or version, or the stored document does not load.
        """
        row, _ = self._fetch(name, version)
        try:
            return from_document(self._document(name, row))
        except StoreError as exc:
            raise StoreError(f"{name!r} v{row.version} in {self._url} does not load: {exc}") from exc

    def diff(self, name: str, v1: int, v2: int) -> ModelDiff:
        """The structured difference from version ``v1`` to ``v2`` of ``name``.

        See :func:`plantwise.store.diff_documents` for what is compared.

        Parameters
        ----------
        name : str
            Stored model name.
        v1, v2 : int
            The old and the new version.

        Returns
        -------
        ModelDiff
            Labelled ``"name v1"`` and ``"name v2"``.

        Raises
        ------
        StoreError
            No such name or version.
        """
        return diff_documents(self.document(name, v1), self.document(name, v2), f"{name} v{v1}", f"{name} v{v2}")

    def export(self, name: str, version: int | None, path: str | os.PathLike[str]) -> Path:
        """Write the JSON document of one version to ``path`` and return the path.

        ``version=None`` exports the active version, else the latest.
        :func:`plantwise.store.from_document` of the parsed file rebuilds the
        model exactly.

        Parameters
        ----------
        name : str
            Stored model name.
        version : int or None
            The version; None picks the active one, else the latest.
        path : str or path-like
            The JSON file to write (replaced if it exists).

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        StoreError
            No such name or version, or the file cannot be written.
        """
        doc = self.document(name, version)
        path = Path(path)
        try:
            path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            raise StoreError(f"cannot write {path}: {exc.strerror}.") from None
        return path

    # ----------------------------------------------------------------- helpers
    def _fetch(self, name: str, version: int | None) -> tuple[sa.Row[Any], int | None]:
        """The row of one version and the active version of ``name``, read in one snapshot."""
        with db.translate_errors(self._url, f"read {name!r}"), db.read(self._engine) as conn:
            return self._row(conn, name, version), _active_version(conn, name)

    def _document(self, name: str, row: sa.Row[Any]) -> dict[str, Any]:
        try:
            return loads(row.document)
        except StoreError as exc:
            raise StoreError(f"{name!r} v{row.version} in {self._url} is damaged: {exc}") from exc

    def _latest(self, conn: Connection, name: str) -> int:
        latest = _max_version(conn, name)
        if latest is None:
            known = conn.execute(sa.select(db.models.c.name).distinct().order_by(db.models.c.name).limit(20)).scalars()
            raise StoreError(f"no model named {name!r} in {self._url}; stored names include {list(known)}.")
        return latest

    def _row(self, conn: Connection, name: str, version: int | None) -> sa.Row[Any]:
        latest = self._latest(conn, name)
        if version is None:
            version = _active_version(conn, name) or latest
        _check_version(version)
        row = conn.execute(
            sa.select(*_INFO_COLUMNS, db.models.c.document).where(
                db.models.c.name == name, db.models.c.version == version
            )
        ).first()
        if row is None:
            raise StoreError(f"{name!r} has no version {version}; stored versions are 1 to {latest}.")
        return row


_INFO_COLUMNS = tuple(
    db.models.c[c] for c in ("version", "created", "kind", "note", "method", "data_fingerprint", "fit_percent")
)


def _info(row: sa.Row[Any], tagged: int | None) -> VersionInfo:
    return VersionInfo(
        version=row.version, created=row.created, kind=row.kind, note=row.note, method=row.method,
        fingerprint=row.data_fingerprint, fit=row.fit_percent, active=row.version == tagged,
    )


def _max_version(conn: Connection, name: str) -> int | None:
    return conn.execute(sa.select(sa.func.max(db.models.c.version)).where(db.models.c.name == name)).scalar()


def _next_version(conn: Connection, name: str) -> int:
    return (_max_version(conn, name) or 0) + 1


def _active_version(conn: Connection, name: str) -> int | None:
    return conn.execute(sa.select(db.active.c.version).where(db.active.c.name == name)).scalar()


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or not name.strip():
        raise StoreError(f"a model name must be a non-empty string; got {name!r}.")
    return name


def _check_version(version: Any) -> None:
    if isinstance(version, bool) or not isinstance(version, int):
        raise StoreError(f"version must be an integer; got {version!r}.")


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _as_url(url: str | os.PathLike[str], create: bool) -> str:
    """SQLAlchemy URL of ``url``: a file name becomes ``sqlite:///<absolute path>``.

    For an SQLite file the folder must exist, and with ``create=False`` the
    file too (SQLite would otherwise create an empty one).
    """
    text = os.fspath(url)
    if "://" not in text:
        text = f"sqlite:///{Path(text).expanduser().resolve()}"
    try:
        parsed = sa.make_url(text)
    except sa.exc.ArgumentError as exc:
        raise StoreError(f"{text!r} is not a database URL or SQLite file name: {exc}.") from None
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        path = Path(parsed.database)
        if not create and not path.is_file():
            raise StoreError(
                f"no model store file {path}; check the path, or create one with ModelStore({os.fspath(url)!r})."
            )
        if not path.parent.is_dir():
            raise StoreError(f"cannot create the model store {path}: the folder {path.parent} does not exist.")
    return text
