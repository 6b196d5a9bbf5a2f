"""Messages: validation with clear errors, and bit-exact round trips."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlslam.domain.messages import (
    LaserScan,
    MessageError,
    Odometry,
    RobotStatus,
    VelocityCommand,
    _ranges_valid,
    decode,
    encode,
)


def scan(ranges: list[float], **kw: float) -> LaserScan:
    args: dict[str, float] = dict(angle_min=-math.pi / 2, angle_increment=math.pi / 180,
                                  range_min=0.2, range_max=4.0)  # fmt: skip
    args.update(kw)
    return LaserScan.from_ranges(ranges, **args)


def test_scan_exposes_ranges_and_angles() -> None:
    s = scan([1.0, math.inf, 2.5])
    assert s.beam_count == 3
    np.testing.assert_array_equal(s.ranges_array(), np.array([1.0, np.inf, 2.5], np.float32))
    np.testing.assert_allclose(s.angles(), -math.pi / 2 + np.arange(3) * math.pi / 180)


@pytest.mark.parametrize(
    ("ranges", "kw", "fragment"),
    [
        ([math.nan], {}, "NaN at beam 0"),
        ([1.0, 5.0], {}, "ranges[1] = 5.0 m is outside"),
        ([0.1], {}, "ranges[0]"),
        ([1.0], {"angle_increment": 0.0}, "angle_increment must be > 0"),
        ([1.0], {"range_min": 5.0}, "range_min < range_max"),
        ([1.0] * 400, {"angle_increment": math.pi / 180}, "more than a full turn"),
        ([1.0], {"angle_min": math.inf}, "angle_min must be finite"),
    ],
)
def test_bad_scans_are_rejected_with_the_field_named(
    ranges: list[float], kw: dict[str, float], fragment: str
) -> None:
    with pytest.raises(MessageError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        scan(ranges, **kw)


def test_no_return_and_too_close_are_allowed() -> None:
    s = scan([math.inf, -math.inf, 3.0])
    assert np.isposinf(s.ranges_array()[0]) and np.isneginf(s.ranges_array()[1])


def test_truncated_bytes_are_rejected_on_decode() -> None:
    good = encode(scan([1.0, 2.0]))
    with pytest.raises(MessageError, match="bad LaserScan message"):
        decode(good[:-3], LaserScan)


def test_wrong_type_on_the_wire_names_the_field() -> None:
    raw = msgspec.msgpack.encode({"stamp_ns": "now", "frame_id": "r", "x": 0.0, "y": 0.0,
                                  "theta": 0.0})  # fmt: skip
    with pytest.raises(MessageError, match="stamp_ns"):
        decode(raw, Odometry)


def test_odometry_and_commands_validate() -> None:
    with pytest.raises(MessageError, match=r"Odometry.theta must be finite"):
        Odometry(stamp_ns=0, frame_id="r", x=0.0, y=0.0, theta=math.nan)
    with pytest.raises(MessageError, match="duration_ns must be > 0"):
        VelocityCommand(stamp_ns=0, frame_id="r", linear=0.1, angular=0.0, duration_ns=0)
    with pytest.raises(MessageError, match="linear must be finite"):
        VelocityCommand(stamp_ns=0, frame_id="r", linear=math.inf, angular=0.0, duration_ns=1)


finite_range = st.floats(min_value=0.25, max_value=3.75, width=32)
beam = st.one_of(finite_range, st.just(math.inf), st.just(-math.inf))


@given(st.lists(beam, min_size=1, max_size=360), st.integers(0, 2**62))
def test_scan_round_trip_is_bit_exact(ranges: list[float], stamp: int) -> None:
    s = LaserScan.from_ranges(ranges, angle_min=-math.pi, angle_increment=2 * math.pi / 360,
                              range_min=0.2, range_max=4.0, stamp_ns=stamp)  # fmt: skip
    data = encode(s)
    back = decode(data, LaserScan)
    assert back == s
    assert encode(back) == data


@given(
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(-10, 10),
)
def test_odometry_round_trip(x: float, y: float, theta: float) -> None:
    o = Odometry(stamp_ns=1, frame_id="robot", x=x, y=y, theta=theta, linear=0.1, angular=-0.2)
    assert decode(encode(o), Odometry) == o


@given(st.floats(-2, 2), st.floats(-3, 3), st.integers(1, 10**10), st.integers(0, 2**31))
def test_command_round_trip(linear: float, angular: float, duration: int, seq: int) -> None:
    c = VelocityCommand(stamp_ns=5, frame_id="robot", linear=linear, angular=angular,
                        duration_ns=duration, seq=seq)  # fmt: skip
    assert decode(encode(c), VelocityCommand) == c


class RobotStatusV1(msgspec.Struct, frozen=True, kw_only=True):
    """`RobotStatus` as recorded in the logs of tests/replay/, before its `world` field."""

    stamp_ns: int
    frame_id: str
    last_seq: int
    collided: bool = False
    state: str = "running"
    detail: str = ""


def test_status_world_is_optional_both_ways_so_schema_v1_stands() -> None:
    """Old logs decode (world empty) and an older reader skips the world: both read both,
    so the MCAP schema version stays 1 (rlslam/adapters/mcap/channels.py)."""
    old = msgspec.msgpack.encode(RobotStatusV1(stamp_ns=3, frame_id="r", last_seq=2))
    assert decode(old, RobotStatus) == RobotStatus(stamp_ns=3, frame_id="r", last_seq=2)
    assert decode(old, RobotStatus).world == ""
    new = RobotStatus(stamp_ns=3, frame_id="r", last_seq=2, collided=True, world="env1 sha256:ab")
    assert decode(encode(new), RobotStatus) == new
    assert msgspec.msgpack.decode(encode(new), type=RobotStatusV1) == RobotStatusV1(
        stamp_ns=3, frame_id="r", last_seq=2, collided=True
    )


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.floats(0.0, 5.0, width=32), st.just(0.7), st.just(4.0),
            st.sampled_from([math.inf, -math.inf, math.nan]),
        ),
        min_size=1, max_size=8,
    )
)  # fmt: skip
def test_range_check_agrees_with_numpy_at_the_bounds(ranges: list[float]) -> None:
    """The one-pass range check and the numpy one that names the beam accept the same scans."""
    r = np.array(ranges, np.float32)
    numpy_ok = not np.isnan(r).any() and not (np.isfinite(r) & ((r < 0.7) | (r > 4.0))).any()
    assert _ranges_valid(r, 0.7, 4.0) == numpy_ok
    if not numpy_ok:
        with pytest.raises(MessageError, match=r"LaserScan\.ranges"):
            LaserScan.from_ranges(
                r, angle_min=0.0, angle_increment=0.01, range_min=0.7, range_max=4.0
            )
