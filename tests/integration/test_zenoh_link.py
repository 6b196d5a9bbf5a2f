"""The Zenoh link with two real processes on loopback: rlslam-robot and rlslam-agent."""

from __future__ import annotations

import importlib.resources
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from link_procs import agent, endpoint, free_port, report, robot_process, session, stop_robot

from rlslam.adapters.exploration import make_sim, world_and_start
from rlslam.adapters.sim import RobotConfig
from rlslam.adapters.worlds import load_world, world_digest
from rlslam.adapters.zenoh.keys import MESSAGE_TYPES, keys
from rlslam.adapters.zenoh.server import RobotServer
from rlslam.apps.agent import main as agent_main
from rlslam.apps.robot import main as robot_main
from rlslam.domain.messages import decode

STEPS = "12"
OVER_ZENOH = ["--planner", "frontier", "--world", "env1", "--transport", "zenoh"]
BINARY = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"  # no UTF-8 text
SINGLE = ("scan", "odom", "status", "truth")


@pytest.mark.parametrize(
    "sim,slam,serve",
    [("raster", "rbpf", []), ("pybullet", "ground-truth", []), ("raster", "rbpf", ["--no-frame"])],
    ids=["raster-frames", "pybullet-frames", "raster-single-keys"],
)
def test_lockstep_over_zenoh_equals_in_process_bit_for_bit(
    tmp_path: Path, sim: str, slam: str, serve: list[str]
) -> None:
    common = ["--world", "env1", "--planner", "frontier", "--seed", "3", "--slam", slam,
              "--max-steps", STEPS]  # fmt: skip
    local = ["--transport", "sim", "--sim", sim, *common, "--json", str(tmp_path / "sim.json")]
    assert agent_main(local) == 0
    port = free_port()
    k = keys("r1")
    seen: dict[str, list[Any]] = {name: [] for name in ("frame", *SINGLE)}
    with (
        robot_process("--world", "env1", "--sim", sim, "--seed", "3", "--listen",
                      endpoint(port), *serve) as robot,
        session(connect=[endpoint(port)]) as s,
    ):  # fmt: skip
        subs = [s.declare_subscriber(getattr(k, name), lambda x, n=name: seen[n].append(
                    decode(x.payload.to_bytes(), MESSAGE_TYPES[n]))) for name in seen]  # fmt: skip
        remote = agent("--transport", "zenoh", "--connect", endpoint(port), *common,
                       "--json", str(tmp_path / "zenoh.json"))  # fmt: skip
        for sub in subs:
            sub.undeclare()
        summary = stop_robot(robot)
    assert remote.returncode == 0, remote.stderr
    if serve:  # a robot without frames (a third-party driver): the agent paired the single keys
        assert seen["frame"] == [] and all(seen[name] for name in SINGLE)
    for name in SINGLE if not serve else ():  # the agent read frames; single keys the same
        parts = [getattr(frame, name) for frame in seen["frame"]]
        assert seen[name] and all(m in parts for m in seen[name]), name
    assert {m.last_seq for m in seen["status"]} >= set(range(int(STEPS)))
    a, b = report(tmp_path / "sim.json"), report(tmp_path / "zenoh.json")
    assert len(a["actions"]) == int(STEPS)
    assert b["actions"] == a["actions"]
    assert b["trajectory"] == a["trajectory"]  # JSON floats round-trip exactly
    assert b["map_sha256"] == a["map_sha256"]
    same = ("path_length_m", "completeness", "steps", "collisions", "end")
    assert {k: b["episodes"][0][k] for k in same} == {k: a["episodes"][0][k] for k in same}
    assert f"executed {STEPS} command(s)" in summary
    assert b["dropped_payloads"] == {}


def test_without_a_floor_plan_or_with_an_area_and_a_second_agent_after_the_first(
    tmp_path: Path,
) -> None:
    port = free_port()
    with robot_process("--world", "env1", "--sim", "raster", "--listen", endpoint(port)) as robot:
        bare = agent("--transport", "zenoh", "--connect", endpoint(port), "--planner", "random",
                     "--max-steps", "5", "--json", str(tmp_path / "r.json"),
                     "--ros-map", str(tmp_path / "map"))  # fmt: skip
        area = agent("--transport", "zenoh", "--connect", endpoint(port), "--planner",
                     "frontier", "--area", "1000", "--max-steps", "3",
                     "--json", str(tmp_path / "a.json"))  # fmt: skip
        summary = stop_robot(robot)
    assert bare.returncode == 0, bare.stderr
    doc = report(tmp_path / "r.json")
    assert doc["episodes"][0]["completeness"] == 0.0 and doc["episodes"][0]["steps"] == 5
    assert doc["episodes"][0]["end"] == "step-limit" and doc["path_source"] == "truth"
    assert (tmp_path / "map.pgm").stat().st_size > 0
    # the second agent's commands carry seqs above the first one's, so the robot runs them
    assert area.returncode == 0, area.stderr
    assert "executed 8 command(s)" in summary
    c = report(tmp_path / "a.json")["episodes"][0]["completeness"]
    assert 0 < c < 0.05  # env1's 22 m² seen from near its start, over 1000 m²


@pytest.mark.parametrize("serve", [[], ["--no-frame"]], ids=["frames", "single-keys"])
def test_the_agent_drives_a_realtime_robot(tmp_path: Path, serve: list[str]) -> None:
    port = free_port()
    with robot_process("--world", "env1", "--sim", "raster", "--mode", "realtime",
                       "--listen", endpoint(port), *serve) as robot:  # fmt: skip
        run = agent("--transport", "zenoh", "--connect", endpoint(port), "--world", "env1",
                    "--planner", "frontier", "--max-steps", "3",
                    "--json", str(tmp_path / "rt.json"))  # fmt: skip
        summary = stop_robot(robot)
    assert run.returncode == 0, run.stderr
    doc = report(tmp_path / "rt.json")
    assert doc["episodes"][0]["steps"] == 3 and doc["episodes"][0]["wall_s"] > 3.0  # 1 s each
    assert doc["trajectory"][-1] != doc["trajectory"][0]  # it moved: the commands were held
    assert "executed 3 command(s)" in summary


def test_an_agent_given_another_world_than_the_robots_is_refused_in_one_line_and_exit_2(
    tmp_path: Path,
) -> None:
    """The robot serves env2: `--world env1` is refused before any command, in one line
    naming both worlds; env2 from another file runs; no `--world` runs with a note."""
    port = free_port()
    copy = tmp_path / "plan.toml"  # env2 from another file: the same floor plan
    copy.write_bytes((importlib.resources.files("rlslam.adapters.worlds") / "env2.toml")
                     .read_bytes())  # fmt: skip
    over = ["--transport", "zenoh", "--connect", endpoint(port), "--planner", "frontier"]
    with robot_process("--world", "env2", "--sim", "raster", "--listen", endpoint(port)) as robot:
        began = time.monotonic()
        wrong = agent(*over, "--world", "env1", "--max-steps", "3",
                      "--json", str(tmp_path / "wrong.json"))  # fmt: skip
        took = time.monotonic() - began
        right = agent(*over, "--world", str(copy), "--max-steps", "3",
                      "--json", str(tmp_path / "right.json"))  # fmt: skip
        bare = agent(*over, "--max-steps", "1")
        summary = stop_robot(robot)
    assert wrong.returncode == 2, wrong.stderr
    lines = wrong.stderr.strip().splitlines()
    assert len(lines) == 1, wrong.stderr
    env1, env2 = (world_digest(load_world(name))[:12] for name in ("env1", "env2"))
    assert lines[0] == (
        f"rlslam-agent: error: robot 'r1' at {endpoint(port)} serves world 'env2'"
        f" (sha256 {env2}), this agent was given 'env1' (sha256 {env1});"
        " pass the robot's world with --world"
    )
    assert wrong.stdout == "" and not (tmp_path / "wrong.json").exists()
    assert took < 30  # no hang
    assert right.returncode == 0, right.stderr
    assert "note" not in right.stderr and "error" not in right.stderr
    assert report(tmp_path / "right.json")["episodes"][0]["steps"] == 3
    assert bare.returncode == 0, bare.stderr
    assert f"serves world 'env2' (sha256 {env2}); without --world" in bare.stderr
    assert ", completeness not measured, " in bare.stdout  # not "completeness 0.000"
    assert "executed 4 command(s)" in summary  # the refused agent sent none


def test_a_robot_that_does_not_say_its_world_is_driven_with_a_note(tmp_path: Path) -> None:
    """A robot whose statuses carry no world (a real robot's driver; here the server
    in this process, single keys only) cannot be checked: the agent says so and runs."""
    port = free_port()
    world, start = world_and_start("env1", None)
    sim = make_sim("raster", world, start, RobotConfig())
    with session(listen=[endpoint(port)]) as s:
        server = RobotServer(s, sim, "r1", frames=False)  # world="": it says nothing
        serving = threading.Thread(target=server.serve, daemon=True)
        serving.start()
        try:
            run = agent("--transport", "zenoh", "--connect", endpoint(port), "--planner",
                        "frontier", "--world", "env2", "--max-steps", "2")  # fmt: skip
        finally:
            server.stop()
            serving.join(timeout=5)
            server.close()
    assert run.returncode == 0, run.stderr
    notes = [line for line in run.stderr.splitlines() if "note:" in line]
    assert notes == [
        f"rlslam-agent: note: robot 'r1' at {endpoint(port)} does not say which world it"
        f" serves; --world 'env2' (sha256 {world_digest(load_world('env2'))[:12]}) is taken"
        " unchecked"
    ], run.stderr
    assert server.executed == 2


def test_no_robot_at_the_endpoint_is_one_line_and_exit_3(tmp_path: Path) -> None:
    began = time.monotonic()
    run = agent("--transport", "zenoh", "--connect", endpoint(free_port()), "--planner",
                "frontier", "--wait", "1")  # fmt: skip
    assert run.returncode == 3
    assert time.monotonic() - began < 20
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "no robot 'r1' seen within 1 s" in lines[0], run.stderr


@pytest.mark.parametrize(
    "args,message",
    [
        (["--transport", "sim", "--planner", "frontier"], "needs --world"),
        (["--planner", "frontier", "--world", "env1", "--area", "3"], "not allowed with"),
        (["--planner", "nowhere.pt", "--world", "env1"], "no planner 'nowhere.pt'"),
        (["--planner", "frontier", "--world", "mars"], "mars"),
        (["--planner", "frontier", "--transport", "zenoh", "--robot-id", "a/b"], "robot id"),
        (["--planner", "frontier", "--max-steps", "0"], "--max-steps must be >= 1"),
        (
            ["--planner", "frontier", "--transport", "zenoh", "--sim", "raster"],
            "rlslam-robot --sim",
        ),
        (
            ["--planner", "frontier", "--transport", "replay", "--log", "a.mcap", "--seed", "1"],
            "--seed: not with --transport replay",
        ),
        (
            ["--planner", "frontier", "--world", "env1", "--connect", "tcp/127.0.0.1:1"],
            "--connect: not with --transport sim (it applies to --transport zenoh)",
        ),
        (["--planner", "frontier", "--world", "env1", "--log", "a.mcap"], "--log: not with"),
        (
            [*OVER_ZENOH, "--connect", "garbage"],
            "--connect garbage: Endpoints must be of the form",
        ),
        (
            [*OVER_ZENOH, "--connect", "tcp/127.0.0.1:99999"],
            "--connect tcp/127.0.0.1:99999: the port must be a number from 1 to 65535",
        ),
        (
            [*OVER_ZENOH, "--connect", "tcp/127.0.0.1:abc"],
            "--connect tcp/127.0.0.1:abc: the port must be a number from 1 to 65535",
        ),
        (
            [*OVER_ZENOH, "--config", str(BINARY)],
            f"{BINARY}: not a zenoh JSON5 configuration",
        ),
    ],
)
def test_bad_agent_input_is_one_line_and_exit_2(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert agent_main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_bad_robot_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert robot_main(["--world", "env1", "--start", "1,2,x"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "bad start pose '1,2,x'" in err, err
