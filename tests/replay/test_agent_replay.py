"""`rlslam-agent --record` then `rlslam-agent --transport replay`: the same planner agrees."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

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


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_ends_the_run_saving_what_it_has(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
    sig: signal.Signals,
) -> None:  # fmt: skip
    """`systemctl stop` (SIGTERM) or Ctrl-C: the episode ends at the next step, as a lost
    robot's does. Map, report and log are written, one line says so, and the exit
    status is 130."""
    make = agent.make_planner

    class Stopped:
        """The frontier planner, with the signal coming during its sixth choice."""

        def __init__(self, inner: Any) -> None:
            self.inner, self.calls = inner, 0

        def act(self, *args: Any) -> Any:
            self.calls += 1
            if self.calls == 6:
                signal.raise_signal(sig)
            return self.inner.act(*args)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

    monkeypatch.setattr(agent, "make_planner", lambda *a: Stopped(make(*a)))
    log, report, png = tmp_path / "run.mcap", tmp_path / "run.json", tmp_path / "run.png"
    run = ["--transport", "sim", "--sim", "raster", "--world", "env1", "--planner", "frontier"]
    outputs = ["--record", str(log), "--json", str(report), "--map", str(png)]
    assert agent.main([*run, "--max-steps", "100", *outputs]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"rlslam-agent: stopped after 6 step(s): interrupted ({sig.name}); "
                   f"saving {png}, {report}"]  # fmt: skip
    doc = json.loads(report.read_text())
    assert doc["error"] == f"interrupted ({sig.name})" and len(doc["actions"]) == 6
    assert read_log(log).counts()["/run/action"] == 6 and png.stat().st_size > 0
