"""`rlslam-eval` as a user runs it: real subprocesses, tiny worlds and step counts."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from clitools import assert_one_line_error, run_cli

SHIPPED = Path(__file__).resolve().parents[2] / "policies" / "env1-completeness.pt"
EPISODE_KEYS = {"path_length_m", "completed", "completeness", "steps", "collisions", "wall_s"}

TINY_WORLD = """\
name = "tiny"
step_limit = 300
completeness_threshold = 0.95

[starts.start]
x = 0.5
y = 0.5
theta = 0.0

[[walls]]
points = [[0, 0], [4.0, 0], [4.0, 2.0], [0, 2.0], [0, 0]]
thickness = 0.1

[[walls]]
points = [[2.0, 0], [2.0, 1.2]]
thickness = 0.1

[[walls]]
points = [[2.0, 1.8], [2.0, 2.0]]
thickness = 0.1
"""


def run_eval(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return run_cli("rlslam-eval", *args, timeout=timeout)


def random_ground_truth(world: Path, report: Path, *args: str) -> dict[str, Any]:
    """The JSON report of one random-planner episode on `world`, mapped with true poses."""
    done = run_eval(
        "--planner", "random", "--world", world, "--slam", "ground-truth", "--json", report, *args
    )
    assert done.returncode == 0, done.stderr
    doc: dict[str, Any] = json.loads(report.read_text())
    return doc


@pytest.fixture
def tiny_world(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_WORLD)
    return path


def test_frontier_episode_completes_a_small_world_and_reports_it(
    tiny_world: Path, tmp_path: Path
) -> None:
    report, plot = tmp_path / "out.json", tmp_path / "out.png"
    done = run_eval(
        "--planner",
        "frontier",
        "--world",
        tiny_world,
        "--slam",
        "ground-truth",
        "--episodes",
        "2",
        "--json",
        report,
        "--plot",
        plot,
    )
    assert done.returncode == 0, done.stderr
    doc = json.loads(report.read_text())
    assert len(doc["episodes"]) == 2
    for episode in doc["episodes"]:
        assert set(episode) >= EPISODE_KEYS
        assert episode["completed"] is True
        assert episode["completeness"] >= 0.95
        assert episode["collisions"] == 0
        assert 1.0 < episode["path_length_m"] < 15.0
    summary = doc["summary"]
    assert summary["episodes"] == 2 and summary["completed"] == 2
    assert summary["collisions_total"] == 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "path [m]" in done.stdout


def test_frontier_completes_env1_with_the_particle_filter(tmp_path: Path) -> None:
    report = tmp_path / "env1.json"
    done = run_eval("--planner", "frontier", "--world", "env1", "--json", report)
    assert done.returncode == 0, done.stderr
    doc = json.loads(report.read_text())
    (episode,) = doc["episodes"]
    assert episode["completed"] is True and episode["collisions"] == 0
    assert doc["frontier_weights"] == [3.0, 1.0]


def test_not_completing_is_a_result_not_an_error(tiny_world: Path, tmp_path: Path) -> None:
    doc = random_ground_truth(tiny_world, tmp_path / "random.json", "--max-steps", "3")
    (episode,) = doc["episodes"]
    assert episode["completed"] is False and episode["steps"] == 3
    assert "frontier_weights" not in doc  # they weigh only the frontier planner


def test_start_pose_given_as_coordinates(tiny_world: Path, tmp_path: Path) -> None:
    start = ("--start", "3.0,1.0,1.57", "--max-steps", "2")
    doc = random_ground_truth(tiny_world, tmp_path / "start.json", *start)
    assert doc["start"] == "3.0,1.0,1.57"


@pytest.mark.parametrize(
    ("planner", "content"),
    [
        ("no/such/policy.pt", None),
        ("garbage.pt", b"this is not a checkpoint"),
        ("empty.pt", b""),
    ],
)
def test_bad_planner_gives_one_line_and_exit_2(
    tmp_path: Path, planner: str, content: bytes | None
) -> None:
    path = tmp_path / planner
    if content is not None:
        path.write_bytes(content)
    done = run_eval("--planner", path, "--world", "env1", "--max-steps", "1")
    assert_one_line_error(done, "rlslam-eval", path.name)


def test_a_torch_file_that_is_no_rlslam_checkpoint_is_refused(tmp_path: Path) -> None:
    import torch

    path = tmp_path / "weights.pt"
    torch.save({"weights": torch.zeros(3)}, path)
    done = run_eval("--planner", path, "--world", "env1")
    assert_one_line_error(done, "rlslam-eval", "not an rlslam policy")


def test_unknown_world_gives_one_line_and_exit_2() -> None:
    done = run_eval("--planner", "frontier", "--world", "env9")
    assert_one_line_error(done, "rlslam-eval", "unknown world 'env9'")


def test_table_has_the_papers_layout_and_numbers(tmp_path: Path) -> None:
    out, report = tmp_path / "table.md", tmp_path / "table.json"
    done = run_eval(
        "table",
        "--planners",
        "random",
        "--slam",
        "ground-truth",
        "--max-steps",
        "2",
        "--out",
        out,
        "--json",
        report,
    )
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert "| planner | Env-1 | Env-2 | Env-3 top-left | Env-3 bottom-right |" in text
    assert "| frontier (explore-lite) (paper) | 3.9 | 20.2 | 14.8 | 15.5 |" in text
    ours = next(line for line in text.splitlines() if line.startswith("| random (ours)"))
    assert ours.count("*") == 4  # two steps complete nothing
    doc = json.loads(report.read_text())
    assert len(doc["planners"]["random"]) == 4
    assert set(doc["planners"]["random"][0]["episodes"][0]) >= EPISODE_KEYS
    assert "frontier_weights" not in doc


def test_frontier_weights_reach_the_planner_and_bad_ones_are_one_line() -> None:
    from rlslam.apps.eval import make_planner
    from rlslam.domain.frontier import FrontierPlanner

    planner = make_planner("frontier", np.random.default_rng(0), (1.0, 2.5))
    assert isinstance(planner, FrontierPlanner)
    assert (planner.config.distance_scale, planner.config.gain_scale) == (1.0, 2.5)
    for bad in ("3", "a,b", "-1,1", "0,0"):
        done = run_eval("--planner", "frontier", "--world", "env1", "--frontier-weights", bad)
        assert_one_line_error(done, "rlslam-eval", "--frontier-weights")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--planner", "random", "--world", "env1", "--frontier-weights", "1,2"),
         "--frontier-weights: only with the frontier planner"),
        (("table", "--planners", "random", "--frontier-weights", "1,2"),
         "--frontier-weights: only with the frontier planner"),
        (("--planner", "random", "--world", "env1", "--frontier-weights", "3,1"),
         "--frontier-weights: only with the frontier planner"),  # the default, but given
        (("table", "--planners", "frontier", "random", "frontier"),
         "--planners: 'frontier' is named twice"),
        (("table", "--planners", str(SHIPPED), f"{SHIPPED.parent}/../policies/{SHIPPED.name}"),
         f"is named twice (as '{SHIPPED}')"),
    ],
)  # fmt: skip
def test_flags_the_run_would_ignore_are_refused(args: tuple[str, ...], fragment: str) -> None:
    assert_one_line_error(run_eval(*args), "rlslam-eval", fragment)


def test_a_planner_that_is_a_picture_a_folder_or_missing_says_which(tmp_path: Path) -> None:
    picture = tmp_path / "map.png"
    picture.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    for planner, fragment in [
        (picture, f"{picture}: not a torch file"),
        (tmp_path, "it is a folder"),
        (tmp_path / "gone.pt", "gone.pt': no such file"),
    ]:
        done = run_eval("--planner", str(planner), "--world", "env1", "--max-steps", "1")
        assert_one_line_error(done, "rlslam-eval", fragment)
