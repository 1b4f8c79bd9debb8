"""Atomic writes: the file appears whole, with a new file's usual permissions, and a
failed write leaves the old file and no temporary behind."""

import os
import stat

import pytest

from jaxbrach.io import atomic_write_text


def test_atomic_write_mode_and_no_leftovers(tmp_path, monkeypatch):
    p = tmp_path / "sub" / "a.txt"
    atomic_write_text(p, "one")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask
    assert p.read_text() == "one"

    def boom(*a):
        raise RuntimeError("disk full")

    monkeypatch.setattr(os, "replace", boom)  # fail after the temporary is written
    with pytest.raises(RuntimeError):
        atomic_write_text(p, "two")
    assert p.read_text() == "one"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.txt"]
