"""Bad payloads on every key, sent while a run goes on: dropped, counted, run unchanged.

This process is the agent (a `ZenohRobot` under an `Explorer`); `rlslam-robot` is the
other. Hypothesis sends >= 10,000 garbage, truncated, wrong-schema and bad-value
payloads on the robot's and the agent's keys between the steps of a fixed action
sequence; the trajectory and map must equal those of the same actions in-process.
The robot reads cmd_vel and counts what came there. The agent counts what came on
the keys it reads: against a robot that serves frames, the frame key only (it
switched to frames before the fuzzing began and undeclared the single keys, so
what is put there reaches neither side); against a `--no-frame` robot, the single
scan, odom, status and truth keys and the frame key (it keeps listening for one).
"""

from __future__ import annotations

import math
import re
import time

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from link_procs import endpoint, free_port, robot_process, session, stop_robot

from rlslam.adapters.exploration import TrueOdometry, sim_seeds, slam_config
from rlslam.adapters.sim import RasterSim, RobotConfig
from rlslam.adapters.worlds import load_world
from rlslam.adapters.zenoh.frame import encode_frame
from rlslam.adapters.zenoh.keys import MESSAGE_TYPES, keys
from rlslam.adapters.zenoh.link import ZenohRobot
from rlslam.apps.agent import map_digest
from rlslam.domain.explorer import EpisodeConfig, Explorer
from rlslam.domain.messages import (
    GroundTruth,
    LaserScan,
    MessageError,
    Odometry,
    RobotStatus,
    VelocityCommand,
    decode,
    encode,
)
from rlslam.domain.ports import Robot
from rlslam.domain.rewards import SparseReward
from rlslam.domain.slam import GroundTruthMapper

ACTIONS = [0, 0, 2, 0, 3, 3, 0, 1, 2, 0] * 2
PAYLOADS = 10_000
PER_STEP = PAYLOADS // len(ACTIONS) + 1
VALID = {
    "scan": encode(LaserScan.from_ranges([1.0] * 8, angle_min=-math.pi, angle_increment=0.7,
                                         range_min=0.1, range_max=4.0)),
    "odom": encode(Odometry(stamp_ns=1, frame_id="x", x=0.0, y=0.0, theta=0.0)),
    "status": encode(RobotStatus(stamp_ns=1, frame_id="x", last_seq=99)),
    "truth": encode(GroundTruth(stamp_ns=1, frame_id="x", x=0, y=0, theta=0, path_length_m=0)),
    "cmd_vel": encode(VelocityCommand(stamp_ns=0, frame_id="x", linear=0.1, angular=0.0,
                                      duration_ns=10**9, seq=10**6)),
}  # fmt: skip
VALID["frame"] = encode_frame(VALID["scan"], VALID["odom"], VALID["status"], VALID["truth"])
_raw = msgspec.msgpack.encode
BAD_VALUES = {
    "scan": _raw({**msgspec.to_builtins(decode(VALID["scan"], LaserScan)),
                  "ranges": np.full(8, np.nan, "<f4").tobytes()}),
    "odom": _raw({"stamp_ns": 1, "frame_id": "x", "x": math.nan, "y": 0.0, "theta": 0.0}),
    "status": _raw({"stamp_ns": 1, "frame_id": "x", "last_seq": 1, "state": "flying"}),
    "truth": _raw({"stamp_ns": 1, "frame_id": "x", "x": 0, "y": math.inf, "theta": 0,
                   "path_length_m": 0}),
    "cmd_vel": _raw({"stamp_ns": 0, "frame_id": "x", "linear": 0.1, "angular": 0.0,
                     "duration_ns": -5, "seq": 10**6}),
}  # fmt: skip
BAD_VALUES["frame"] = encode_frame(VALID["scan"], VALID["odom"], BAD_VALUES["status"], None)


def rejected(topic: str, payload: bytes) -> bool:
    try:
        decode(payload, MESSAGE_TYPES[topic])
    except MessageError:
        return True
    return False


@st.composite
def bad_payloads(draw: st.DrawFn) -> tuple[str, bytes]:
    topic = draw(st.sampled_from(sorted(MESSAGE_TYPES)))
    kind = draw(st.sampled_from(["garbage", "truncated", "schema", "value"]))
    if kind == "garbage":
        payload = draw(st.binary(max_size=120))
    elif kind == "truncated":
        valid = VALID[topic]
        payload = valid[: draw(st.integers(0, len(valid) - 1))]
    elif kind == "schema":
        payload = VALID[draw(st.sampled_from(sorted(set(VALID) - {topic})))]
    else:
        payload = BAD_VALUES[topic]
    assume(rejected(topic, payload))  # e.g. a truth message is a valid odometry: not bad
    return topic, payload


def run(robot: Robot, on_step) -> tuple[list[bytes], str]:  # type: ignore[no-untyped-def]
    """The fixed actions with ground-truth mapping; (pose and observation bytes, map digest)."""
    explorer = Explorer(
        robot, SparseReward(), EpisodeConfig(step_limit=len(ACTIONS) + 1),
        odometry=TrueOdometry(robot),  # type: ignore[arg-type]
    )  # fmt: skip
    explorer.reset(GroundTruthMapper(slam_config(RobotConfig())))
    out = []
    for action in ACTIONS:
        on_step()
        result = explorer.step(action)
        out.append(result.pose_estimate.tobytes() + result.observation.tobytes())
    return out, map_digest(explorer.mapper.grid)


@pytest.mark.parametrize("serve", [[], ["--no-frame"]], ids=["frames", "single-keys"])
def test_bad_payloads_on_every_key_are_dropped_counted_and_change_nothing(
    serve: list[str],
) -> None:
    world = load_world("env1")
    start = world.start()
    sim = RasterSim(world, start.as_tuple(), RobotConfig())
    sim.reseed(sim_seeds(0)[0])
    sim.reset(start.as_tuple())
    expected = run(sim, lambda: None)

    port = free_port()
    k = keys("r1")
    sent = dict.fromkeys(MESSAGE_TYPES, 0)
    with (
        robot_process("--world", "env1", "--sim", "raster", "--seed", "0",
                      "--listen", endpoint(port), *serve) as robot,
        session(connect=[endpoint(port)]) as s,
    ):  # fmt: skip
        link = ZenohRobot(s, "r1")
        link.wait_for_robot(30)
        link.read_status(timeout_s=5)  # the first good message has come, and set the mode
        assert link.frames == (not serve)
        pubs = {t: s.declare_publisher(getattr(k, t)) for t in sent}
        batch: list[tuple[str, bytes]] = []

        # lists of 20: hypothesis's cost is mostly per example, not per payload
        @settings(max_examples=PAYLOADS // 20, database=None, deadline=None,
                  phases=[Phase.generate], suppress_health_check=list(HealthCheck))  # fmt: skip
        @given(st.lists(bad_payloads(), min_size=20, max_size=20))
        def collect(items: list[tuple[str, bytes]]) -> None:
            batch.extend(items)

        collect()
        assert len(batch) >= PAYLOADS
        chunks = iter([batch[i : i + PER_STEP] for i in range(0, len(batch), PER_STEP)])

        def fuzz() -> None:  # a chunk of bad payloads before each step, the run goes on
            for topic, payload in next(chunks, []):
                pubs[topic].put(payload)
                sent[topic] += 1

        got = run(link, fuzz)
        for topic, payload in (b for c in chunks for b in c):  # whatever is left, too
            pubs[topic].put(payload)
            sent[topic] += 1
        deadline = time.monotonic() + 10
        read = ["frame"] if link.frames else ["frame", "scan", "odom", "status", "truth"]
        want = {getattr(k, t): sent[t] for t in read}
        while link.rejects.summary() != want and time.monotonic() < deadline:
            time.sleep(0.05)
        agent_counts = link.rejects.summary()
        link.close()
        time.sleep(0.5)  # the robot drains its cmd_vel queue
        summary = stop_robot(robot)
    assert sum(sent.values()) >= PAYLOADS and all(sent.values())
    assert got == expected  # poses, observations and map: the run is unchanged
    assert agent_counts == want
    dropped = int(re.search(r"dropped payloads: (\d+)", summary).group(1))  # type: ignore[union-attr]
    assert dropped == sent["cmd_vel"], summary
    assert f"executed {len(ACTIONS)} command(s)" in summary
    assert "dropped payload 1 on rlslam/r1/cmd_vel:" in summary  # logged with the reason
