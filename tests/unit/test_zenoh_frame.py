"""The link's frame: the single keys' bytes embedded as they are, every part validated."""

from __future__ import annotations

import math

import msgspec
import pytest

from rlslam.adapters.zenoh.frame import Frame, encode_frame
from rlslam.domain.messages import (
    GroundTruth,
    LaserScan,
    MessageError,
    Odometry,
    RobotStatus,
    decode,
    encode,
)

SCAN = LaserScan.from_ranges([1.0, math.inf, 2.0], angle_min=-1.0, angle_increment=0.5,
                             range_min=0.1, range_max=4.0, stamp_ns=7)  # fmt: skip
ODOM = Odometry(stamp_ns=7, frame_id="r", x=1.5, y=-2.0, theta=0.25)
STATUS = RobotStatus(stamp_ns=7, frame_id="r", last_seq=3, collided=True)
TRUTH = GroundTruth(stamp_ns=7, frame_id="r", x=1.0, y=2.0, theta=3.0, path_length_m=4.0)


@pytest.mark.parametrize("truth", [TRUTH, None])
def test_a_frame_is_the_msgpack_of_the_struct_and_decodes_to_its_parts(
    truth: GroundTruth | None,
) -> None:
    wire = encode_frame(encode(SCAN), encode(ODOM), encode(STATUS),
                        None if truth is None else encode(truth))  # fmt: skip
    frame = Frame(scan=SCAN, odom=ODOM, status=STATUS, truth=truth)
    assert wire == msgspec.msgpack.encode(frame)
    assert decode(wire, Frame) == frame


def test_a_bad_part_rejects_the_whole_frame_naming_it() -> None:
    bad_odom = msgspec.msgpack.encode({**msgspec.to_builtins(ODOM), "theta": math.nan})
    with pytest.raises(MessageError, match=r"bad Frame message: Odometry.theta must be finite"):
        decode(encode_frame(encode(SCAN), bad_odom, encode(STATUS), None), Frame)
    with pytest.raises(MessageError, match=r"bad Frame message: .*`\$.status`"):
        decode(encode_frame(encode(SCAN), encode(ODOM), encode(SCAN), None), Frame)
