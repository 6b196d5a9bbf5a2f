"""Messages that cross the ports: LiDAR scans, odometry, velocity commands, robot status.

They are `msgspec.Struct`s so that the same bytes (msgpack) travel through the
simulator, a Zenoh link and an MCAP log. Validation runs in `__post_init__`, which
msgspec also calls on decode, so a malformed message is rejected where it enters
and never reaches the filter. Range conventions follow ROS REP 117: `+inf` marks a
beam with no return within `range_max`, `-inf` a target closer than `range_min`;
NaN is never allowed.
"""

from __future__ import annotations

import math
from typing import Literal, TypeVar

import msgspec
import numba as nb
import numpy as np
import numpy.typing as npt

_ANGLE_TOLERANCE = 1e-6  # [rad] slack when checking beam count against the angles


class MessageError(ValueError):
    """A message failed validation; the text names the message and field at fault."""


class LaserScan(msgspec.Struct, frozen=True, kw_only=True):
    """One planar LiDAR sweep.

    Attributes:
        stamp_ns: acquisition time [ns]; may be 0 when a log has no timestamps.
        frame_id: sensor frame or robot id.
        angle_min: angle of the first beam in the robot frame [rad].
        angle_increment: angle between consecutive beams [rad], > 0.
        range_min: smallest valid range [m].
        range_max: largest valid range [m].
        ranges: little-endian float32 ranges [m], one per beam (see `ranges_array`).
    """

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: bytes

    def __post_init__(self) -> None:
        _check_scan(self)

    @classmethod
    def from_ranges(
        cls,
        ranges: npt.ArrayLike,
        *,
        angle_min: float,
        angle_increment: float,
        range_min: float,
        range_max: float,
        stamp_ns: int = 0,
        frame_id: str = "laser",
    ) -> LaserScan:
        """Build a scan from an array of ranges [m] (converted to float32)."""
        data = np.ascontiguousarray(ranges, dtype="<f4").tobytes()
        return cls(
            stamp_ns=stamp_ns,
            frame_id=frame_id,
            angle_min=angle_min,
            angle_increment=angle_increment,
            range_min=range_min,
            range_max=range_max,
            ranges=data,
        )

    @property
    def beam_count(self) -> int:
        return len(self.ranges) // 4

    def ranges_array(self) -> npt.NDArray[np.float32]:
        """Ranges [m] as a read-only float32 view of the message bytes, shape (n,)."""
        return np.frombuffer(self.ranges, dtype="<f4")

    def angles(self) -> npt.NDArray[np.float64]:
        """Beam angles in the robot frame [rad], shape (n,)."""
        return self.angle_min + self.angle_increment * np.arange(self.beam_count, dtype=np.float64)

    @property
    def geometry(self) -> tuple[float, float, int]:
        """(angle_min, angle_increment, beam_count): what `angles` depends on, so scans
        with equal geometry share whatever is computed from their angles."""
        return self.angle_min, self.angle_increment, self.beam_count


class Odometry(msgspec.Struct, frozen=True, kw_only=True):
    """Wheel-odometry pose in the odometry frame, and the current velocities.

    Attributes:
        stamp_ns: time [ns].
        frame_id: robot id.
        x, y: position [m]. theta: heading [rad].
        linear: forward velocity [m/s]. angular: yaw rate [rad/s].
    """

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    theta: float
    linear: float = 0.0
    angular: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "linear", "angular"):
            if not math.isfinite(getattr(self, name)):
                raise MessageError(f"Odometry.{name} must be finite, got {getattr(self, name)}")

    def pose(self) -> npt.NDArray[np.float64]:
        """(x [m], y [m], theta [rad]) as an array of shape (3,)."""
        return np.array([self.x, self.y, self.theta])


class VelocityCommand(msgspec.Struct, frozen=True, kw_only=True):
    """A velocity held for `duration_ns`, then the robot stops.

    Attributes:
        stamp_ns: time the command was issued [ns].
        frame_id: robot id.
        linear: forward velocity [m/s]. angular: yaw rate [rad/s].
        duration_ns: how long to hold the command [ns], > 0.
        seq: sequence number, increasing per sender, so stale commands can be dropped.
        ttl_ns: time-to-live [ns], > 0. A lockstep robot drops a command stamped more
            than ttl before its clock; a real-time robot holds a command only while
            the last copy of it arrived less than ttl ago (a sender repeats it), and
            stops on its watchdog otherwise.
    """

    stamp_ns: int
    frame_id: str
    linear: float
    angular: float
    duration_ns: int
    seq: int = 0
    ttl_ns: int = 500_000_000

    def __post_init__(self) -> None:
        for name in ("linear", "angular"):
            if not math.isfinite(getattr(self, name)):
                raise MessageError(
                    f"VelocityCommand.{name} must be finite, got {getattr(self, name)}"
                )
        if self.duration_ns <= 0:
            raise MessageError(f"VelocityCommand.duration_ns must be > 0, got {self.duration_ns}")
        if self.ttl_ns <= 0:
            raise MessageError(f"VelocityCommand.ttl_ns must be > 0, got {self.ttl_ns}")


RobotState = Literal["running", "stopped-by-watchdog", "fault"]
ROBOT_STATES: tuple[RobotState, ...] = ("running", "stopped-by-watchdog", "fault")


class RobotStatus(msgspec.Struct, frozen=True, kw_only=True):
    """What the robot reports it did: a real robot's acknowledgement of the commands.

    A robot publishes one after each executed command (lockstep) or at a fixed rate
    (real time). The explorer waits for the status whose `last_seq` reaches its
    command's seq, then reads the scan and odometry stamped at or after its stamp.

    Attributes:
        stamp_ns: time of the status [ns], in the robot's time base.
        frame_id: robot id.
        last_seq: seq of the last command the robot finished executing (held for its
            duration, or cut short by a collision or the watchdog); -1 before any.
        collided: the bumper or safety stop fired during that command.
        state: "running" (accepting commands), "stopped-by-watchdog" (no fresh command
            within the commands' time-to-live: the robot stands still) or "fault".
        detail: why, for "fault" (one line); else empty.
        world: the world a simulated robot serves, `NAME sha256:HEX` (its name and
            the sha256 of its raster, see `rlslam.adapters.worlds.identity`), so an
            agent given another floor plan can refuse; empty from a robot that does
            not say (a real robot's driver), and in logs recorded before it existed.
    """

    stamp_ns: int
    frame_id: str
    last_seq: int
    collided: bool = False
    state: RobotState = "running"
    detail: str = ""
    world: str = ""


class GroundTruth(msgspec.Struct, frozen=True, kw_only=True):
    """A simulator's true pose and driven path: an optional extra no real robot has.

    Only ground-truth mapping and path-length reports read it; the explorer never needs it.

    Attributes:
        stamp_ns: time [ns], the stamp of the scan and odometry taken at this pose.
        frame_id: robot id.
        x, y: true position [m] in the world frame. theta: true heading [rad].
        path_length_m: length of the true path driven since the robot was reset [m].
    """

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    theta: float
    path_length_m: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "path_length_m"):
            if not math.isfinite(getattr(self, name)):
                raise MessageError(f"GroundTruth.{name} must be finite, got {getattr(self, name)}")


Message = LaserScan | Odometry | VelocityCommand | RobotStatus | GroundTruth


@nb.njit(cache=True, nogil=True)
def _ranges_valid(ranges: npt.NDArray[np.float32], range_min: float, range_max: float) -> bool:
    """No NaN and every finite range within [range_min, range_max]: one pass, no temporaries.

    Every scan is checked where it is built or decoded; the numpy form of this check
    took a tenth of a simulator step. A failing scan is then checked again in numpy
    to name the beam at fault.
    """
    lo, hi = np.float32(range_min), np.float32(range_max)  # as numpy compares float32
    for r in ranges:  # noqa: SIM110 - numba compiles no all() over a generator
        if math.isnan(r) or (math.isfinite(r) and not lo <= r <= hi):
            return False
    return True


def _check_scan(scan: LaserScan) -> None:
    """Raise MessageError unless `scan` is internally consistent (see LaserScan)."""
    for name in ("angle_min", "angle_increment", "range_min", "range_max"):
        if not math.isfinite(getattr(scan, name)):
            raise MessageError(f"LaserScan.{name} must be finite, got {getattr(scan, name)}")
    if scan.angle_increment <= 0:
        raise MessageError(f"LaserScan.angle_increment must be > 0, got {scan.angle_increment}")
    if not 0 <= scan.range_min < scan.range_max:
        raise MessageError(
            f"LaserScan needs 0 <= range_min < range_max, got {scan.range_min}, {scan.range_max}"
        )
    if len(scan.ranges) % 4 or not scan.ranges:
        raise MessageError(
            f"LaserScan.ranges must hold float32 values, got {len(scan.ranges)} bytes"
        )
    n = scan.beam_count
    if (n - 1) * scan.angle_increment > 2 * math.pi + _ANGLE_TOLERANCE:
        raise MessageError(
            f"LaserScan has {n} beams {scan.angle_increment} rad apart: more than a full turn"
        )
    r = scan.ranges_array()
    if _ranges_valid(r, scan.range_min, scan.range_max):
        return
    if np.isnan(r).any():
        beam = int(np.flatnonzero(np.isnan(r))[0])
        raise MessageError(f"LaserScan.ranges has NaN at beam {beam}")
    finite = np.isfinite(r)
    bad = finite & ((r < scan.range_min) | (r > scan.range_max))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MessageError(
            f"LaserScan.ranges[{i}] = {r[i]} m is outside [{scan.range_min}, {scan.range_max}];"
            " use +inf for no return, -inf for too close"
        )


_ENCODER = msgspec.msgpack.Encoder()
T = TypeVar("T", bound=msgspec.Struct)


def encode(msg: Message) -> bytes:
    """Wire bytes of a message (msgpack)."""
    return _ENCODER.encode(msg)


def decode(data: bytes, kind: type[T]) -> T:
    """Decode and validate wire bytes as `kind`; raise MessageError naming the message."""
    try:
        return msgspec.msgpack.decode(data, type=kind)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise MessageError(f"bad {kind.__name__} message: {exc}") from exc
