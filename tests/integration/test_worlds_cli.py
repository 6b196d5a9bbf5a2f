"""`rlslam-worlds` as a real process: outputs, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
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
    (tmp_path / "env1.starts.toml").unlink()  # a map as other tools write it: no starts
    drawn = cli("show", str(tmp_path / "env1.yaml"), "--out", str(tmp_path / "map.png"))
    assert drawn.returncode == 0, drawn.stderr
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = cli("export", str(tmp_path / "env1.yaml"), "--out", str(tmp_path / "again"))
    assert_one_line_error(again, "rlslam-worlds", "the map has no start pose; pass --start")


def test_a_campus_map_is_drawn_at_a_coarse_resolution(tmp_path: Path) -> None:
    """A 4 km square at 2 m per pixel has no raster at 0.05 m that fits in memory
    (6.4 G cells): loading it needs none, so `--resolution 2` draws it, and the
    default resolution is refused in one line naming the flag."""
    pixels = np.full((2000, 2000), 254, np.uint8)
    pixels[[0, -1], :] = pixels[:, [0, -1]] = pixels[1000, 100:1900] = 0
    (tmp_path / "campus.pgm").write_bytes(b"P5\n2000 2000\n255\n" + pixels.tobytes())
    (tmp_path / "campus.yaml").write_text(
        "image: campus.pgm\nresolution: 2.0\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    out = tmp_path / "campus.png"
    drawn = cli("show", str(tmp_path / "campus.yaml"), "--out", str(out), "--resolution", "2")
    assert drawn.returncode == 0, drawn.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fine = cli("show", str(tmp_path / "campus.yaml"), "--out", str(tmp_path / "fine.png"))
    assert_one_line_error(fine, "rlslam-worlds", "--resolution 0.05: a raster of world 'campus'")


def test_an_exported_world_keeps_its_start_poses_and_evaluates_as_the_original(
    tmp_path: Path,
) -> None:
    """Env-3 has two starts; the map's side file carries them, the name and the limits,
    and an episode on the map runs step for step as on the world."""
    assert cli("export", "env3", "--out", str(tmp_path / "e3")).returncode == 0
    original, exported = load_world("env3"), load_world(tmp_path / "e3.yaml")
    assert exported.starts == original.starts
    assert (exported.name, exported.step_limit) == (original.name, original.step_limit)
    reports = []
    for world in ("env3", str(tmp_path / "e3.yaml")):
        out = tmp_path / f"{Path(world).stem}.json"
        result = run_cli(
            "rlslam-eval", "--world", world, "--planner", "frontier", "--slam", "ground-truth",
            "--max-steps", "20", "--json", out, timeout=300,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        episodes = json.loads(out.read_text())["episodes"]
        reports.append([{k: v for k, v in e.items() if k != "wall_s"} for e in episodes])
    assert reports[0] == reports[1]


def test_a_prefix_with_a_hash_or_yaml_suffix_exports_a_map_that_reads_back(
    tmp_path: Path,
) -> None:
    """`--out "run #1"` once wrote `image: run #1.pgm`, which YAML reads as `run`;
    `--out e1.yaml` wrote e1.yaml.yaml."""
    assert cli("export", "env1", "--out", str(tmp_path / "run #1")).returncode == 0
    drawn = cli("show", str(tmp_path / "run #1.yaml"), "--out", str(tmp_path / "m.png"))
    assert drawn.returncode == 0, drawn.stderr
    assert cli("export", "env1", "--out", str(tmp_path / "e1.yaml")).returncode == 0
    names = sorted(p.name for p in tmp_path.glob("e1*"))
    assert names == ["e1.pgm", "e1.starts.toml", "e1.yaml"]


def test_a_raster_that_cannot_fit_in_memory_is_refused_naming_the_flag_or_file(
    tmp_path: Path,
) -> None:
    fine = cli("show", "env1", "--out", str(tmp_path / "a.png"), "--resolution", "1e-6")
    assert_one_line_error(fine, "rlslam-worlds", "--resolution 1e-06:", "GB", "this machine has")
    huge = tmp_path / "huge.toml"
    huge.write_text(
        'name = "huge"\nstep_limit = 10\n[starts.s]\nx = 1.0\ny = 1.0\n[[walls]]\n'
        "points = [[0, 0], [30000, 0], [30000, 30000], [0, 30000], [0, 0]]\n"
    )
    shown = cli("show", str(huge), "--out", str(tmp_path / "x.png"))
    assert_one_line_error(shown, "rlslam-worlds", "huge.toml: walls:", "GB of memory")
    assert not list(tmp_path.glob("*.png"))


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


def test_a_bad_map_is_named_as_typed_by_eval_and_worlds(tmp_path: Path) -> None:
    """Two maps called room.yaml in two folders, one with a cut image: the line names
    it by the relative path given (or, from a world file, by that file's folder joined
    with the path it gives), not resolved to an absolute path."""
    for folder in ("maps", "other"):
        (tmp_path / folder).mkdir()
        assert cli("export", "env1", "--out", f"{folder}/room", cwd=tmp_path).returncode == 0
    (tmp_path / "maps" / "room.pgm").write_bytes(b"P5\n")
    (tmp_path / "worlds").mkdir()
    (tmp_path / "worlds" / "w.toml").write_text(
        "name = 'w'\nstep_limit = 10\noccupancy_map = '../maps/room.yaml'\n"
        "[starts.a]\nx = 1.5\ny = 1.5\ntheta = 0.0\n"
    )
    evaluated = run_cli("rlslam-eval", "--planner", "frontier", "--world", "maps/room.yaml",
                        cwd=tmp_path, timeout=120)  # fmt: skip
    line = assert_one_line_error(evaluated, "rlslam-eval")
    assert line == "rlslam-eval: error: maps/room.pgm: truncated PGM header"
    shown = cli("show", "worlds/w.toml", "--out", "w.png", cwd=tmp_path)
    line = assert_one_line_error(shown, "rlslam-worlds")
    assert line == "rlslam-worlds: error: worlds/../maps/room.pgm: truncated PGM header"
    (tmp_path / "maps" / "room.yaml").unlink()
    shown = cli("show", "worlds/w.toml", "--out", "w.png", cwd=tmp_path)
    line = assert_one_line_error(shown, "rlslam-worlds")
    assert line == (
        "rlslam-worlds: error: worlds/../maps/room.yaml: cannot read map YAML: "
        "No such file or directory"
    )
