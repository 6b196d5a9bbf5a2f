"""The Zenoh key expressions of one robot: the only place their names are spelled.

    rlslam/<robot_id>/scan      LaserScan       robot → agent
    rlslam/<robot_id>/odom      Odometry        robot → agent
    rlslam/<robot_id>/status    RobotStatus     robot → agent
    rlslam/<robot_id>/truth     GroundTruth     robot → agent (simulators only)
    rlslam/<robot_id>/frame     Frame           robot → agent: the four above in one message
    rlslam/<robot_id>/cmd_vel   VelocityCommand agent → robot
    rlslam/<robot_id>/alive     liveliness token held by the robot's session

Every payload is the msgpack bytes of `rlslam.domain.messages.encode`. The agent's
`ZenohRobot` reads the frame when the robot serves one (see `frame`); the four
single keys carry the same messages for any other consumer, and are all a
third-party robot must serve (scan, odom, status; truth is a simulator extra):
the agent then pairs them (see `link`).
"""

from __future__ import annotations

import re
from typing import NamedTuple

import msgspec

from rlslam.adapters.zenoh.frame import Frame
from rlslam.domain.messages import GroundTruth, LaserScan, Odometry, RobotStatus, VelocityCommand

PREFIX = "rlslam"
DEFAULT_ROBOT_ID = "r1"
_ROBOT_ID = re.compile(r"[A-Za-z0-9_-]+")


class Keys(NamedTuple):
    """The key expressions of one robot (see the module docstring)."""

    scan: str
    odom: str
    status: str
    truth: str
    frame: str
    cmd_vel: str
    alive: str


SINGLE_TOPICS: tuple[str, ...] = ("scan", "odom", "status", "truth")
"""The robot's single keys: what a robot without frames serves, and the agent then reads."""

ROBOT_TOPICS: tuple[str, ...] = ("frame", *SINGLE_TOPICS)
"""Keys the robot puts on (and only the robot may put on), in the order it puts them."""

MESSAGE_TYPES: dict[str, type[msgspec.Struct]] = {
    "scan": LaserScan,
    "odom": Odometry,
    "status": RobotStatus,
    "truth": GroundTruth,
    "frame": Frame,
    "cmd_vel": VelocityCommand,
}
"""The message type carried by each data key."""


def check_robot_id(robot_id: str) -> str:
    """`robot_id` if it is one key chunk of letters, digits, '_' or '-'; else ValueError."""
    if not _ROBOT_ID.fullmatch(robot_id):
        raise ValueError(
            f"robot id {robot_id!r} must be letters, digits, '_' or '-' (one key chunk)"
        )
    return robot_id


def keys(robot_id: str = DEFAULT_ROBOT_ID) -> Keys:
    """The key expressions of robot `robot_id`."""
    base = f"{PREFIX}/{check_robot_id(robot_id)}"
    return Keys(*(f"{base}/{name}" for name in Keys._fields))
