"""`rlslam-agent --record` then `rlslam-agent --transport replay`: the same planner agrees."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rlslam.adapters.mcap.reader import read_log
from rlslam.apps import agent

STEPS = 10


def test_an_agent_run_replays_identically_and_a_different_planner_diverges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "agent.mcap"
    run = ["--transport", "sim", "--sim", "raster", "--world", "env1", "--planner", "frontier"]
    assert agent.main([*run, "--max-steps", str(STEPS), "--record", str(log)]) == 0
    recorded = read_log(log)
    assert recorded.config["tool"] == "rlslam-agent"
    assert recorded.counts()["/robot/status"] == STEPS + 1
    assert recorded.counts()["/run/action"] == STEPS

    out = tmp_path / "replay.json"
    replay = ["--transport", "replay", "--log", str(log), "--json", str(out)]
    assert agent.main([*replay, "--planner", "frontier"]) == 0
    doc = json.loads(out.read_text())
    assert doc["identical"] and doc["compared"]["action"] == STEPS
    assert agent.main([*replay, "--planner", "random"]) == 1
    assert "action diverged" in capsys.readouterr().out


def test_replay_without_a_log_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert agent.main(["--transport", "replay", "--planner", "frontier"]) == 2
    assert "--log" in capsys.readouterr().err
