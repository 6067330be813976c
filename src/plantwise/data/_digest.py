"""The digests behind ``fingerprint()``: of samples (IOData, arrays) and of files (chunk sources)."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

# Rows hashed per block, so that a memmap is never read whole.
_ROWS = 1 << 16


def sample_digest(header: dict[str, Any], arrays: Iterable[Any]) -> str:
    """SHA-256 of a JSON header (length-prefixed) followed by the float64 samples of ``arrays``.

    Each array is hashed row by row as little-endian float64, C order, with ``-0.0`` as
    ``0.0``, so the digest depends on neither memory layout nor the dtype the data came in.
    """
    encoded = json.dumps(header, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    digest = hashlib.sha256()
    digest.update(len(encoded).to_bytes(8, "little"))
    digest.update(encoded)
    for arr in arrays:
        for row in range(0, arr.shape[0], _ROWS):
            # Adding 0.0 maps -0.0 to 0.0 and yields a fresh C-ordered block.
            block = np.asarray(arr[row : row + _ROWS], dtype=float) + 0.0
            digest.update(block.astype("<f8", copy=False).tobytes())
    return digest.hexdigest()


def file_state(path: Path) -> dict[str, Any]:
    """What identifies a file's content without reading it: resolved path, size, modification time.

    For a directory (a Zarr store) the sizes and the latest modification time of all its files.
    """
    path = Path(path).resolve()
    if path.is_dir():
        stats = [Path(root, f).stat() for root, _, files in os.walk(path) for f in files]
        return {"path": str(path), "size": sum(s.st_size for s in stats),
                "mtime_ns": max((s.st_mtime_ns for s in stats), default=0), "files": len(stats)}
    stat = path.stat()
    return {"path": str(path), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}
