"""`rlslam-worlds` as a real process: outputs, and one-line errors with exit status 2."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from clitools import assert_one_line_error, run_cli

from rlslam.adapters.rosmap import load_ros_map
from rlslam.adapters.worlds import load_world


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return run_cli("rlslam-worlds", *args, cwd=cwd, timeout=120)


def test_generate_writes_the_same_valid_worlds_for_a_seed(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli("generate", "--seed", "5", "--count", "3", "--out", str(a)).returncode == 0
    assert cli("generate", "--seed", "5", "--count", "2", "--out", str(b)).returncode == 0
    files = sorted(a.glob("*.toml"))
    assert len(files) == 3
    for f in sorted(b.glob("*.toml")):
        assert f.read_text() == (a / f.name).read_text()
    for f in files:
        assert load_world(f).starts


def test_show_draws_a_png(tmp_path: Path) -> None:
    out = tmp_path / "env3.png"
    result = cli("show", "env3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_writes_a_ros_map_that_loads_back_as_a_world(tmp_path: Path) -> None:
    prefix = tmp_path / "env1"
    assert cli("export", "env1", "--out", str(prefix)).returncode == 0
    ros = load_ros_map(tmp_path / "env1.yaml")
    floor = load_world("env1").known_free_area_m2()
    assert floor > 20  # the whole floor, not a corner of it
    assert (ros.trinary() == 0).sum() * 0.05**2 == pytest.approx(floor)
    world = load_world(tmp_path / "env1.yaml", start="1.5,1.5,0")
    assert world.known_free_area_m2() == pytest.approx(floor)


def test_a_ros_map_without_starts_is_drawn_but_not_exported(tmp_path: Path) -> None:
    assert cli("export", "env1", "--out", str(tmp_path / "env1")).returncode == 0
    drawn = cli("show", str(tmp_path / "env1.yaml"), "--out", str(tmp_path / "map.png"))
    assert drawn.returncode == 0, drawn.stderr
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = cli("export", str(tmp_path / "env1.yaml"), "--out", str(tmp_path / "again"))
    assert_one_line_error(again, "rlslam-worlds", "the map has no start pose; pass --start")


@pytest.mark.parametrize(
    "args",
    [
        ("show", "env9", "--out", "x.png"),
        ("show", "env1", "--start", "0.1,0.1,0", "--out", "x.png"),
        ("show", "env1", "--start", "50,1,0", "--out", "x.png"),
        ("show", "env1", "--start", "a,b", "--out", "x.png"),
        ("show", "env1", "--out", "/no/such/folder/x.png"),
        ("export", "missing.yaml", "--out", "m"),
        ("generate", "--seed", "x", "--out", "d"),
        ("generate", "--seed", "1", "--count", "0", "--out", "d"),
        ("frobnicate",),
        (),
    ],
)
def test_bad_input_gives_one_error_line_and_exit_status_2(args, tmp_path: Path) -> None:
    assert_one_line_error(cli(*args, cwd=tmp_path), "rlslam-worlds")


def test_a_malformed_world_file_is_reported_with_its_name(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'b'\nstep_limit = [1, 2]\n")
    result = cli("show", str(bad), "--out", str(tmp_path / "b.png"))
    assert_one_line_error(result, "rlslam-worlds", "bad.toml", "step_limit")
