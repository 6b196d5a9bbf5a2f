"""`rlslam-train --policy map` end to end, Ctrl-C, and its policy file through `rlslam-eval`."""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import pytest
from runtools import assert_same_learning, metrics_rows, wait_for_training

from rlslam.adapters.checkpoints import load_policy_file, read_document
from rlslam.adapters.worlds import load_world
from rlslam.apps import eval as eval_app
from rlslam.apps import train
from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.policy.documents import CHECKPOINT_FORMAT, POLICY_FORMAT
from rlslam.domain.policy.map_chooser import CandidateChooser

WORLD = Path(__file__).resolve().parents[1] / "data" / "worlds" / "three-rooms.toml"
TINY = f"""
policy = "map"
[env]
worlds = ["{WORLD}"]
slam = "ground-truth"
[learn]
algo = "ddqn"
steps = 100
batch_size = 8
buffer_size = 500
learning_starts = 8
target_sync = 10
weight_decay = 0.0
loss = "huber"
[run]
eval_every = 0
[map]
width = 8
distance_scale = 1.0
gain_scale = 1.0
[map.crop]
candidates = 4
robot_cells = 8
robot_cell_m = 0.5
candidate_cells = 4
candidate_cell_m = 0.5
"""


def test_a_map_policy_trains_and_runs_through_rlslam_eval(tmp_path: Path) -> None:
    config = tmp_path / "map.toml"
    config.write_text(TINY)
    run = tmp_path / "run"
    assert train.main(["--config", str(config), "--out", str(run), "--no-progress"]) == 0
    rows = (run / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("kind,env_steps") and any(r.startswith("eval,") for r in rows)
    doc = read_document(run / "policy.pt", POLICY_FORMAT)
    assert doc["variant"] == "map-candidates" and doc["config"]["policy"] == "map"
    assert doc["metrics"]["decisions"] > 0
    planner = load_policy_file(run / "policy.pt")  # the file rebuilds the right planner
    assert isinstance(planner, FrontierPlanner) and isinstance(planner.chooser, CandidateChooser)
    assert planner.chooser.config.robot_cells == 8 and planner.config.distance_scale == 1.0
    out = tmp_path / "eval.json"
    args = ["--planner", str(run / "policy.pt"), "--world", str(WORLD), "--slam", "ground-truth"]
    assert eval_app.main([*args, "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["summary"]["completed"] == 1 and report["summary"]["collisions_total"] == 0
    world = load_world(str(WORLD))
    config_eval = eval_app.EvalConfig(planner="p", world=str(WORLD), slam="ground-truth")
    again, _ = eval_app.run_episode(world, world.start(None), planner, config_eval, 0)
    assert again.path_length_m == report["episodes"][0]["path_length_m"]  # deterministic
    assert planner.chooser.decisions > 0  # the learned chooser did choose the targets


def test_a_resumed_map_run_equals_an_uninterrupted_one(tmp_path: Path) -> None:
    """Checkpoints at episode ends: 80 steps, --resume to 160 → the same decisions,
    replay, weights and metrics as 160 steps in one go (with n-step, mixed Monte-Carlo
    targets, whose sums read the replay restored from the checkpoint)."""
    config = tmp_path / "map.toml"
    config.write_text(TINY.replace("steps = 100", "steps = 160\nn_step = 3\nmc_mix = 0.5").replace(
        "eval_every = 0", "eval_every = 0\ncheckpoint_every = 40"))  # fmt: skip
    whole, split = tmp_path / "whole", tmp_path / "split"

    def train_run(*args: str | Path) -> int:
        return train.main([*map(str, args), "--no-progress"])

    assert train_run("--config", config, "--out", whole) == 0
    assert train_run("--config", config, "--steps", "80", "--out", split) == 0
    first = read_document(split / "checkpoint.pt", CHECKPOINT_FORMAT)  # what --resume reads
    assert train_run("--resume", "--steps", "160", "--out", split) == 0

    rows = metrics_rows(whole)
    assert rows == metrics_rows(split) and sum(r.startswith("train,") for r in rows) > 2
    a, _ = assert_same_learning(whole, split)
    assert a["env_steps"] >= 160 and a["learner"]["updates"] > 0
    record = json.loads((split / "run.json").read_text())
    assert record["env_steps"] == a["env_steps"] and record["wall_s"] > 0
    lines = (split / "metrics.csv").read_text().splitlines()[1:]
    walls = [float(r.rsplit(",", 1)[1]) for r in lines]  # the run's time, not a session's
    resumed = walls[first["rows"] :]
    assert resumed and min(resumed) >= first["wall_s"] - 0.05 and walls[-1] <= record["wall_s"]


def test_ctrl_c_ends_a_map_run_at_an_episode_end_that_resumes_as_the_uninterrupted_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGINT to this process once the run steps, before its first periodic checkpoint:
    the checkpoint of the episode's end, one line, exit 130; resumed, the run equals one
    that ran through."""
    config = tmp_path / "map.toml"
    config.write_text(TINY.replace("steps = 100", "steps = 2000").replace(
        "eval_every = 0", "eval_every = 0\ncheckpoint_every = 100000"))  # fmt: skip
    split, whole = tmp_path / "split", tmp_path / "whole"

    def train_run(*args: str | Path) -> int:
        return train.main([*map(str, args), "--no-progress"])

    done = threading.Event()

    def ctrl_c() -> None:
        wait_for_training(split, lambda: not done.is_set())
        assert not (split / "checkpoint.pt").exists()
        os.kill(os.getpid(), signal.SIGINT)

    late: list[int] = []  # a signal that came after the run (the test fails) ends here
    before = signal.signal(signal.SIGINT, lambda n, _: late.append(n))
    thread = threading.Thread(target=ctrl_c, daemon=True)
    try:
        thread.start()
        status = train_run("--config", config, "--out", split)
        done.set()
        thread.join()
    finally:
        signal.signal(signal.SIGINT, before)
    err = capsys.readouterr().err
    assert status == 130 and late == [], err
    doc = read_document(split / "checkpoint.pt", CHECKPOINT_FORMAT)
    k = doc["env_steps"]
    assert err == (f"rlslam-train: interrupted (SIGINT) at step {k} of 2000; checkpoint "
                   f"{split / 'checkpoint.pt'}; continue with rlslam-train --resume --out "
                   f"{split}\n")  # fmt: skip
    rows = (split / "metrics.csv").read_text().splitlines()
    assert len(rows) == doc["rows"] + 1 and rows[-1].startswith(f"train,{k},")  # an episode's end
    assert train_run("--resume", "--steps", str(k + 80), "--out", split) == 0
    assert train_run("--config", config, "--steps", str(k + 80), "--out", whole) == 0
    assert metrics_rows(whole) == metrics_rows(split)
    a, _ = assert_same_learning(whole, split)
    assert a["env_steps"] >= k + 80 and a["learner"]["updates"] > 0
