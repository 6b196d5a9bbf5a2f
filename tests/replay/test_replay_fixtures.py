"""Replay-driven regression tests: the committed MCAP fixtures must replay bit for bit.

Each fixture is a recorded run (see `rlslam.apps.replay.FIXTURES`). Replaying it
feeds the recorded scans and odometry to a fresh mapper with the recorded settings
and generator state, and (for an exploration run) asks the recorded planner at every
step: any change of SLAM or planner output shows up as a divergence. After an
intended change, `make fixtures` re-records them and `git diff tests/replay` shows
in the `.info.txt` files which channels changed.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from rlslam.adapters.mcap.reader import read_log
from rlslam.adapters.mcap.replay import replay
from rlslam.adapters.mcap.summary import describe
from rlslam.apps.replay import FIXTURES, main, planner_factory

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
ENV1 = HERE / "env1-frontier.mcap"
INTEL = HERE / "intel-first200.mcap"


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_committed_info_describes_the_fixture(name: str) -> None:
    """The `.info.txt` beside each fixture is what `rlslam-replay info` says of it."""
    info = (HERE / (name + ".info.txt")).read_text()
    assert info == "\n".join(describe(read_log(HERE / name))) + "\n"


@pytest.mark.parametrize("name", ["env1-frontier.mcap", "env1-dqn-completeness.mcap"])
def test_env1_exploration_replays_identically_with_its_planner(name: str) -> None:
    """The frontier planner's episode, and a shipped DQN policy's (policies/)."""
    log = read_log(HERE / name)
    planner = log.config["planner"]
    spec = planner if planner in ("frontier", "random") else str(ROOT / planner)
    result = replay(log, planner_factory(log.config, spec))
    assert result.divergences == []
    steps = log.counts()["/run/action"]
    assert steps == 30 and result.steps == steps
    assert result.compared["action"] == steps
    assert result.compared["pose"] == steps + 1
    assert result.compared["reward"] == steps
    assert result.compared["map"] >= 2


def test_intel_slam_replays_identically() -> None:
    log = read_log(INTEL)
    result = replay(log)
    assert result.divergences == []
    assert result.compared["pose"] == 200
    assert result.compared["map"] >= 2


def test_another_planner_diverges_and_the_first_divergence_is_reported() -> None:
    log = read_log(ENV1)
    result = replay(log, planner_factory(log.config, "random"))
    actions = [d for d in result.divergences if d.what == "action"]
    assert len(actions) == 1
    # the SLAM outputs follow the recorded actions, so they still agree
    assert {d.what for d in result.divergences} == {"action"}
    assert actions[0].recorded != actions[0].now


def test_changed_slam_settings_diverge_at_the_first_changed_pose() -> None:
    log = read_log(INTEL)
    changed = copy.deepcopy(log)
    slam = json.loads(changed.config["slam"])
    slam["particles"] = 9
    changed.metadata["rlslam.config"]["slam"] = json.dumps(slam)
    result = replay(changed)
    kinds = {d.what for d in result.divergences}
    assert "pose" in kinds
    first = min(d.step for d in result.divergences)
    assert first >= 1  # scan 0 only initialises the particles at the odometry pose


def test_cli_replay_exit_status_and_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "replay.json"
    assert main(["replay", str(INTEL), "--json", str(out), "--map", str(tmp_path / "m.png")]) == 0
    doc = json.loads(out.read_text())
    assert doc["identical"] is True and doc["steps"] == 200
    assert (tmp_path / "m.png").stat().st_size > 0
    assert main(["replay", str(ENV1), "--planner", "random"]) == 1
    assert "action diverged: recorded" in capsys.readouterr().out
