"""atomic_write: the new content or the old, never a partial file, and no temporary left behind."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from plantwise._files import atomic_write


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


def test_writes_bytes_text_and_writer_output(tmp_path):
    assert atomic_write(tmp_path / "a.bin", b"\x00\x01").read_bytes() == b"\x00\x01"
    assert atomic_write(tmp_path / "b.txt", "päd").read_bytes() == "päd".encode()
    atomic_write(tmp_path / "c.npz", lambda f: np.savez(f, x=np.arange(3)))
    with np.load(tmp_path / "c.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["x"], [0, 1, 2])
    assert _listing(tmp_path) == ["a.bin", "b.txt", "c.npz"]


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "plant.yaml"
    target.write_text("old")

    def half_then_fail(f):
        f.write(b"new and incomp")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        atomic_write(target, half_then_fail)
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["plant.yaml"]


def test_an_interrupt_also_leaves_the_old_file(tmp_path):
    target = tmp_path / "run.json"
    target.write_text("{}")

    def interrupted(f):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, interrupted)
    assert target.read_text() == "{}" and _listing(tmp_path) == ["run.json"]


def test_a_new_file_gets_the_mode_of_open_and_a_replaced_one_keeps_its_own(tmp_path):
    mask = os.umask(0o022)
    try:
        new = atomic_write(tmp_path / "new.txt", "x")
        assert stat.S_IMODE(new.stat().st_mode) == 0o644
        kept = tmp_path / "kept.txt"
        kept.write_text("old")
        kept.chmod(0o600)
        atomic_write(kept, "new")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o600 and kept.read_text() == "new"
    finally:
        os.umask(mask)


def test_a_missing_folder_raises_oserror_and_creates_nothing(tmp_path):
    with pytest.raises(OSError):
        atomic_write(tmp_path / "no" / "such" / "file.txt", "x")
    assert _listing(tmp_path) == []
