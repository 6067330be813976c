"""A throw-away PostgreSQL server for the store tests, from the server binaries on this machine.

:func:`start_server` runs ``initdb`` into a fresh folder and ``pg_ctl start`` on a Unix socket in
that folder (no TCP port, trust authentication, fsync on as in production), and yields a
:class:`Server` that hands out empty databases as SQLAlchemy URLs. The binaries are looked up on
PATH and in Debian's ``/usr/lib/postgresql/<version>/bin``. PostgreSQL refuses to run as root, so
under root the server runs as the ``postgres`` user (created by Debian's package) via ``runuser``.

:func:`require_server` skips a test when no server binary is found, and fails it instead when
PLANTWISE_REQUIRE_POSTGRES=1 (CI), like the browser tests.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import pwd
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import count
from pathlib import Path

import pytest

_DATABASES = count(1)


def find_binaries() -> Path | None:
    """The folder that holds ``initdb`` and ``pg_ctl``, or None."""
    found = shutil.which("pg_ctl")
    if found and shutil.which("initdb"):
        return Path(os.path.realpath(found)).parent
    debian = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=lambda p: int(Path(p).parts[3]))
    return Path(debian[-1]).parent if debian else None


def missing_reason() -> str | None:
    """Why no server can be started here, or None when it can."""
    if find_binaries() is None:
        return "no PostgreSQL server binaries (apt-get install postgresql)"
    if importlib.util.find_spec("psycopg") is None:
        return "the psycopg driver is not installed (pip install 'plantwise[postgres]')"
    if os.geteuid() == 0:
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root and there is no 'postgres' user to run the server as"
    return None


def require_server() -> None:
    reason = missing_reason()
    if reason is not None:
        if os.environ.get("PLANTWISE_REQUIRE_POSTGRES") == "1":
            pytest.fail(f"PLANTWISE_REQUIRE_POSTGRES=1 but {reason}")
        pytest.skip(reason)


@dataclass
class Server:
    socket_dir: Path
    user: str

    def new_database(self) -> str:
        """Create an empty database and return its SQLAlchemy URL."""
        import psycopg

        name = f"store_{os.getpid()}_{next(_DATABASES)}"
        with psycopg.connect(host=str(self.socket_dir), user=self.user, dbname="postgres", autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return f"postgresql+psycopg://{self.user}@/{name}?host={self.socket_dir}"


@contextmanager
def start_server() -> Iterator[Server]:
    binaries = find_binaries()
    assert binaries is not None
    root = Path(tempfile.mkdtemp(prefix="plantwise-pg-"))
    prefix: list[str] = []
    user = pwd.getpwuid(os.geteuid()).pw_name
    if os.geteuid() == 0:
        user = "postgres"
        account = pwd.getpwnam(user)
        os.chown(root, account.pw_uid, account.pw_gid)
        prefix = ["runuser", "-u", user, "--"]
    data, log = root / "data", root / "server.log"

    def run(*args: str) -> None:
        done = subprocess.run(prefix + list(args), capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            server_log = log.read_text() if log.exists() else ""
            raise RuntimeError(f"{' '.join(args[:2])} failed: {done.stdout}{done.stderr}{server_log}")

    try:
        run(str(binaries / "initdb"), "-D", str(data), "-U", user, "--auth=trust", "-E", "UTF8", "--no-locale")
        options = f"-c listen_addresses='' -c unix_socket_directories={root} -c max_connections=40"
        run(str(binaries / "pg_ctl"), "-D", str(data), "-l", str(log), "-o", options, "-w", "-t", "60", "start")
        try:
            yield Server(root, user)
        finally:
            run(str(binaries / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop")
    finally:
        shutil.rmtree(root, ignore_errors=True)
