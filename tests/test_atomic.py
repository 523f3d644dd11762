"""Atomic writes: whole files or none, with the permissions of an ordinary write."""

import os
import stat

import pytest

from dexgys.atomic import write_bytes_atomic, write_json_atomic


def test_written_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_bytes_atomic(tmp_path / "a.bin", b"abc")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644  # not mkstemp's owner-only 0600
        os.umask(0o077)
        assert stat.S_IMODE(write_json_atomic(tmp_path / "b.json", {"x": 1}).stat().st_mode) == 0o600
    finally:
        os.umask(old)
    assert path.read_bytes() == b"abc"


def test_a_failed_write_leaves_nothing(tmp_path, monkeypatch):
    write_bytes_atomic(tmp_path / "c.bin", b"old")

    def crash(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk gone"):
        write_bytes_atomic(tmp_path / "c.bin", b"new")
    assert [p.name for p in tmp_path.iterdir()] == ["c.bin"] and (tmp_path / "c.bin").read_bytes() == b"old"
