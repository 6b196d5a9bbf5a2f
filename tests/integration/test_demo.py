"""`rlslam-demo` as a subprocess: a tiny episode, a real PNG."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DEMO = [str(Path(sys.executable).with_name("rlslam-demo"))]  # the installed console script


def test_demo_writes_the_map_and_prints_the_summary(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = subprocess.run(
        [*DEMO, "--out", str(out), "--steps", "15", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    png = (out / "map.png").read_bytes()
    assert png.startswith(PNG_SIGNATURE)
    assert png[12:16] == b"IHDR" and int.from_bytes(png[16:20], "big") > 100  # width [px]
    assert "completeness" in done.stdout and "path length" in done.stdout


def test_demo_rejects_an_unknown_world_with_exit_status_2(tmp_path: Path) -> None:
    done = subprocess.run(
        [*DEMO, "--out", str(tmp_path), "--world", "env9"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "env1, env2, env3" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
