"""Atomic writes: the new content or the old, and no temporary file left behind."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from rlslam.adapters.files import remove_temporaries, write_atomic


def test_write_replaces_the_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_bytes(b"old")
    write_atomic(target, b"new")
    assert target.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_bytes(b"old")
    with pytest.raises(TypeError):
        write_atomic(target, "not bytes")  # type: ignore[arg-type]
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_the_written_file_gets_the_mode_the_umask_gives(tmp_path: Path, umask: int) -> None:
    target = tmp_path / "map.png"
    old = os.umask(umask)
    try:
        write_atomic(target, b"png")
    finally:
        os.umask(old)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


def test_a_killed_writes_temporaries_are_removed_and_only_its_own(tmp_path: Path) -> None:
    target = tmp_path / "checkpoint.pt"
    write_atomic(target, b"whole")
    torn = [tmp_path / ".checkpoint.pt.0badf00d.tmp", tmp_path / ".checkpoint.pt.12345678.tmp"]
    others = [tmp_path / ".policy.pt.0badf00d.tmp", tmp_path / ".checkpoint.ptx.1.tmp"]
    for p in torn + others:
        p.write_bytes(b"half")
    assert sorted(remove_temporaries(target)) == sorted(torn)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["checkpoint.pt", *(p.name for p in others)]
    )
