"""Faults of the Zenoh link, each with real processes on loopback: watchdog, lost robot."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from link_procs import agent_process, endpoint, free_port, report, robot_process, session

from rlslam.adapters.zenoh.keys import keys
from rlslam.adapters.zenoh.link import ZenohRobot
from rlslam.domain.messages import VelocityCommand, decode, encode
from rlslam.domain.ports import PortTimeout


def turn(seq: int, duration_s: float, ttl_s: float = 0.5) -> VelocityCommand:
    return VelocityCommand(
        stamp_ns=0, frame_id="test", linear=0.0, angular=0.5,
        duration_ns=round(duration_s * 1e9), seq=seq, ttl_ns=round(ttl_s * 1e9),
    )  # fmt: skip


@pytest.fixture
def observer() -> Iterator[tuple[str, ZenohRobot]]:
    """A realtime robot process and a link to it from this process."""
    port = free_port()
    with (
        robot_process("--world", "env1", "--sim", "raster", "--mode", "realtime", "--scan-hz",
                      "50", "--listen", endpoint(port)),
        session(connect=[endpoint(port)]) as s,
    ):  # fmt: skip
        link = ZenohRobot(s, "r1")
        link.wait_for_robot(30)
        yield endpoint(port), link
        link.close()


def test_a_realtime_robot_without_fresh_commands_stops_on_its_watchdog(
    observer: tuple[str, ZenohRobot],
) -> None:
    _, link = observer
    before = link.read_odometry(5)
    pub = link._pub  # one copy only: nothing repeats it
    sent = time.monotonic()
    pub.put(encode(turn(seq=0, duration_s=5.0)))
    status = link.read_status(5, min_seq=0)
    stopped_after = time.monotonic() - sent
    assert status.state == "stopped-by-watchdog"
    assert 0.4 < stopped_after < 1.5  # TTL 0.5 s, scans at 50 Hz (slack for a busy machine)
    at_stop = link.read_odometry(1, at_ns=status.stamp_ns)
    assert 0.15 < at_stop.theta - before.theta < 0.45  # turned ~0.5 s at 0.5 rad/s
    time.sleep(0.3)
    later = link.read_odometry(1)
    assert (later.theta, later.angular) == (at_stop.theta, 0.0)  # it stands still
    assert link.read_status(1).state == "stopped-by-watchdog"  # and keeps saying so


def test_a_command_repeated_within_its_ttl_runs_for_its_whole_duration(
    observer: tuple[str, ZenohRobot],
) -> None:
    _, link = observer
    sent = time.monotonic()
    link.send(turn(seq=5, duration_s=1.2))  # the link repeats it every 0.1 s
    status = link.read_status(5, min_seq=5)
    assert status.state == "running"
    assert 1.1 < time.monotonic() - sent < 2.5


class Lines:
    """Reads a process's stderr in a thread, with the time each line came."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[tuple[float, str]] = []
        assert proc.stderr is not None
        stream = proc.stderr
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:  # type: ignore[no-untyped-def]
        for line in stream:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def first(self, text: str, timeout: float) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for when, line in self.lines:
                if text in line:
                    return when
            time.sleep(0.01)
        raise AssertionError(f"no line with {text!r} in {timeout} s: {self.lines}")


def _drive_then(
    sig: signal.Signals, tmp_path: Path, steps: int, *extra: str, thaw: bool = True
) -> tuple[float, Lines, int, float]:
    """Start a robot and an agent, send `sig` to the robot once the agent is driving
    (a SIGSTOP is undone half a second after the agent says it lost the robot, unless
    not `thaw`).

    Returns (time of the signal, the agent's stderr lines, its exit status, the time
    it exited).
    """
    port = free_port()
    with (
        robot_process("--world", "env2", "--sim", "raster", "--listen", endpoint(port)) as robot,
        session(connect=[endpoint(port)]) as s,
    ):  # fmt: skip
        watch = ZenohRobot(s, "r1")
        watch.wait_for_robot(30)
        proc = agent_process(
            "--transport", "zenoh", "--connect", endpoint(port), "--world", "env2",
            "--planner", "frontier", "--max-steps", str(steps),
            "--map", str(tmp_path / "map.png"), "--json", str(tmp_path / "run.json"), *extra,
        )  # fmt: skip
        try:
            lines = Lines(proc)
            try:
                watch.read_status(90, min_seq=3)  # the agent is driving
            except PortTimeout:
                raise AssertionError(f"the agent did not drive: {lines.lines}") from None
            watch.close()
            when = time.monotonic()
            os.kill(robot.pid, sig)
            if sig == signal.SIGSTOP and thaw:
                lines.first("lost", 10)
                time.sleep(0.5)
                os.kill(robot.pid, signal.SIGCONT)
            rc = proc.wait(timeout=60)
            exited = time.monotonic()
        finally:
            proc.kill()
            proc.wait(timeout=10)
            if sig == signal.SIGSTOP:
                os.kill(robot.pid, signal.SIGCONT)  # a frozen robot cannot be asked to stop
    return when, lines, rc, exited


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_a_lost_robot_stops_the_agent_within_a_second_saving_the_map(
    tmp_path: Path, sig: signal.Signals
) -> None:
    # SIGSTOP: seen when the 0.6 s lease runs out; the robot stays frozen
    when, lines, rc, exited = _drive_then(sig, tmp_path, 500, thaw=False)
    assert rc == 3
    seen = lines.first("stopped after", 5) - when
    assert seen < 1.5, f"the agent took {seen:.2f} s to stop"
    # the map saved, it leaves: dropping a session towards a frozen peer took 10 s
    assert exited - when < 4, f"the agent took {exited - when:.2f} s to exit"
    assert len(lines.lines) == 1 and "lost" in lines.lines[0][1], lines.lines
    doc = report(tmp_path / "run.json")
    assert doc["episodes"][0]["end"] == "robot-lost" and doc["episodes"][0]["steps"] >= 3
    assert doc["episodes"][0]["steps"] == len(doc["actions"]), "the failed step has no result"
    assert (tmp_path / "map.png").stat().st_size > 0


def test_with_reconnect_the_agent_waits_for_a_frozen_robot_and_goes_on(tmp_path: Path) -> None:
    _, lines, rc, _ = _drive_then(signal.SIGSTOP, tmp_path, 40, "--reconnect", "20")
    assert rc == 0, lines.lines
    lines.first("is back", 1)
    said = [line for _, line in lines.lines]
    assert any(
        "lost" in line and line.endswith("waiting up to 20 s (--reconnect)") for line in said
    )
    assert "rlslam-agent: robot 'r1' is back" in said, said  # no more waiting once it is back
    doc = report(tmp_path / "run.json")
    assert doc["episodes"][0]["end"] in ("step-limit", "completed")
    assert doc["episodes"][0]["steps"] == len(doc["actions"]) > 3


def test_a_robot_back_before_its_subscriber_is_routed_still_gets_the_last_command() -> None:
    """Its token can come back before its cmd_vel subscriber: one copy would go nowhere."""
    port = free_port()
    robot_keys = keys("r1")
    with session(listen=[endpoint(port)]) as robot, session(connect=[endpoint(port)]) as agent:
        token = robot.liveliness().declare_token(robot_keys.alive)
        link = ZenohRobot(agent, "r1", reconnect_s=5.0)
        link.wait_for_robot(30)
        link.send(turn(seq=7, duration_s=1.5))  # nobody subscribes: it goes nowhere
        time.sleep(1.7)  # its duration is up: the link no longer repeats it
        token.undeclare()
        deadline = time.monotonic() + 10
        while link.alive and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.alive
        token = robot.liveliness().declare_token(robot_keys.alive)
        while not link.alive and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)  # back, and the link's first copy has gone nowhere
        came: list[int] = []
        sub = robot.declare_subscriber(
            robot_keys.cmd_vel,
            lambda s: came.append(decode(s.payload.to_bytes(), VelocityCommand).seq),
        )
        while not came and time.monotonic() < deadline:  # copies for 1.5 s from its return
            time.sleep(0.01)
        sub.undeclare()
        token.undeclare()
        link.close()
    assert came and set(came) == {7}
