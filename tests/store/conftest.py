"""Store back ends for the tests: an SQLite file, and a database on a real PostgreSQL server."""

from __future__ import annotations

import pytest

from support.postgres import require_server, start_server

BACKENDS = ["sqlite", "postgresql"]


@pytest.fixture(scope="session")
def postgres_server():
    require_server()
    with start_server() as server:
        yield server


@pytest.fixture(params=BACKENDS)
def store_url(request, tmp_path) -> str:
    """A URL of an empty database, once per back end."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'models.db'}"
    return request.getfixturevalue("postgres_server").new_database()
