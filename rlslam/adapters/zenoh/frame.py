"""One robot frame: the scan, odometry, status (and truth) of one instant, in one message.

The agent's step waits for the status that acknowledges its command, then reads the
scan and odometry after it. As four messages on four keys that was four Python
callback threads, four decodes and four wake-ups in the agent per step, much of the
Zenoh link's added latency (benchmarks/link.py). The robot therefore also publishes
them together on `rlslam/<robot_id>/frame`, first, and that is what `ZenohRobot`
reads when it comes (it is optional: see `link`); the single keys carry the same
bytes for every other consumer (recorders, monitors, a bridge).

On the wire a frame is the msgpack map of `Frame`, whose values are the very bytes
published on the individual keys (embedded as they are, not encoded twice).
"""

from __future__ import annotations

import msgspec

from rlslam.domain.messages import GroundTruth, LaserScan, Odometry, RobotStatus


class Frame(msgspec.Struct, frozen=True, kw_only=True):
    """What a robot senses and reports at one stamp; decoding validates every part.

    Attributes:
        scan, odom, status: the messages of the `scan`, `odom` and `status` keys, all
            stamped alike.
        truth: a simulator's true pose (the `truth` key); None on a real robot.
    """

    scan: LaserScan
    odom: Odometry
    status: RobotStatus
    truth: GroundTruth | None = None


def encode_frame(scan: bytes, odom: bytes, status: bytes, truth: bytes | None) -> bytes:
    """The wire bytes of a `Frame` from its parts' wire bytes (those of `encode`)."""
    raw = msgspec.Raw
    parts = {"scan": raw(scan), "odom": raw(odom), "status": raw(status)}
    return msgspec.msgpack.encode({**parts, "truth": None if truth is None else raw(truth)})
