"""Writing files so that a reader sees the old content or the new, never a partial file.

Usable from every layer: the plant description, the run record and the HTML report write
through :func:`atomic_write`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_write"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike[str], data: bytes | str | Callable[[IO[bytes]], Any]) -> Path:
    """Replace the file ``path`` by new content in one step.

    Parameters
    ----------
    path : str or path-like
        The file to write; its folder must exist.
    data : bytes, str or callable
        The content: bytes, text (written as UTF-8), or a function ``writer(stream)`` that
        writes to a binary stream (e.g. ``lambda f: numpy.savez(f, **arrays)``).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        If the temporary file cannot be created or written, or the rename fails; whatever
        ``writer`` raises is passed on. In every case the temporary file is removed and an
        existing ``path`` is left as it was.

    Notes
    -----
    The content goes to a temporary file in the same folder (so that the rename does not
    cross file systems), is flushed and ``fsync``-ed, given the mode of the file it replaces
    (or, for a new file, the mode a plain ``open()`` gives: ``0o666`` less the umask; the
    temporary file itself is private), and renamed over ``path`` with :func:`os.replace`,
    which is atomic on POSIX and Windows.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = atomic_write(os.path.join(tmp, "a.txt"), "new")
    ...     path.read_text()
    'new'
    """
    target = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    handle, temp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            if isinstance(data, bytes):
                stream.write(data)
            else:
                data(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temp, target.stat().st_mode & 0o7777 if target.exists() else 0o666 & ~_umask())
        os.replace(temp, target)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
    return target
