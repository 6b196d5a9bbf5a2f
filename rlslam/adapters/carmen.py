"""CARMEN log reader: real 2-D LiDAR data as `LaserScan` messages and reference poses.

Reads the front laser of a CARMEN log (plain text or gzip, told apart by the
file's first bytes): its `FLASER` lines (the old format)::

    FLASER n r_1 … r_n x y theta odom_x odom_y odom_theta timestamp host logger_timestamp

or, in a log that has none, its `ROBOTLASER1` lines (the newer format, which states
its beams' angles; CARMEN's `carmen_robot_laser_message`)::

    ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode
        n r_1 … r_n m e_1 … e_m x y theta odom_x odom_y odom_theta tv rv
        forward_safety side_safety turn_axis timestamp host logger_timestamp

All other lines are skipped. FLASER's n beams span 180° from −90°, `π/n` apart for
even n and `π/(n − 1)` apart for odd n; ROBOTLASER1's start at `start_angle`,
`resolution` apart. In both, x y theta is the laser's pose.

The scanner writes its maximum reading for a beam with no return; that value
differs between logs (81.83, 50.0, 32.76 m …), so unless given it is detected as the
log's largest reading when that value repeats exactly as a spike or stands far above
every other reading. Such beams become `+inf` (REP 117), readings below `RANGE_MIN`
become `-inf`, and `range_max` is the largest real return of the log. Timestamps
may be zero or rounded: scans keep the file's order.

Odometry for a SLAM test is derived from the reference poses (the `x y theta` laser
poses) by `noisy_odometry`, with the four-parameter motion noise of
`rlslam.domain.motion`.
"""

from __future__ import annotations

import gzip
import io
import math
import os
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rlslam.adapters.files import write_atomic
from rlslam.domain import libm
from rlslam.domain.messages import LaserScan, MessageError, Odometry
from rlslam.domain.motion import MotionNoise, decompose, sample_step, wrap_angle

RANGE_MIN = 0.01
"""[m] readings below this are dropouts of the scanner and become -inf (too close)."""

_TRAILER = 9  # fields after the ranges: x y theta odom_x odom_y odom_theta ts host logger_ts
_ROBOT_HEADER = 9  # fields before the ranges: ROBOTLASER1 type start fov resolution max acc mode n
_ROBOT_TRAILER = 14  # after the remissions: the two poses, tv rv, 3 safety fields, ts host ts
_GZIP_MAGIC = b"\x1f\x8b"
_NO_RETURN_REPEATS = 5  # the maximum reading at least this often in a log, and
_NO_RETURN_SPIKE = 2.0  # ... this many times as often as all readings within 5 % below it,
_NO_RETURN_GAP = 1.5  # ... or the maximum this many times the next largest reading
_NO_RETURN_TOLERANCE = 1e-6  # relative: float32 storage moves a reading by up to 6e-8


class CarmenFormatError(ValueError):
    """A CARMEN log cannot be read; the message is one line naming the file (and line)."""


@dataclass(frozen=True)
class CarmenLog:
    """The laser data of one CARMEN log.

    Attributes:
        path: the file it was read from.
        scans: one scan per FLASER line, in file order; K scans.
        reference_poses: laser pose (x [m], y [m], theta [rad]) of each scan, shape (K, 3).
        no_return: the reading [m] taken as "no return" (mapped to +inf), or None.
    """

    path: str
    scans: list[LaserScan]
    reference_poses: npt.NDArray[np.float64]
    no_return: float | None


@dataclass(frozen=True)
class _Line:
    number: int
    ranges: npt.NDArray[np.float32]
    pose: tuple[float, float, float]
    stamp_ns: int
    angles: tuple[float, float]
    """(angle_min, angle_increment) [rad] of the beams."""


def read_carmen(
    path: str | os.PathLike[str], *, no_return: float | None = None, frame_id: str = "laser"
) -> CarmenLog:
    """Read the front laser's scans of a CARMEN log (`.log` or gzip-compressed): its
    FLASER lines, or its ROBOTLASER1 lines where it has no FLASER line.

    Args:
        path: the log file.
        no_return: the reading [m] that means "no return"; readings at or above it
            become +inf. None detects it (see the module docstring); `math.inf`
            takes every reading as a real return.
        frame_id: frame id of the scans.

    Returns:
        The scans and reference poses.

    Raises:
        CarmenFormatError: the file is missing, unreadable, not gzip when it says
            so, has a malformed laser line, or has no FLASER or ROBOTLASER1 line; the
            message names the file as `path` gives it (`runs/a.log:12: ...`).
    """
    name = os.fspath(path)
    lines = _parse(name)
    if not lines:
        raise CarmenFormatError(f"{name}: no FLASER or ROBOTLASER1 lines (is this a CARMEN log?)")
    readings = np.concatenate([line.ranges for line in lines])
    if no_return is None:
        no_return = detect_no_return(readings)
    if not no_return > RANGE_MIN:
        raise CarmenFormatError(
            f"{name}: no-return value must exceed {RANGE_MIN} m, got {no_return}"
        )
    real = readings[(readings >= RANGE_MIN) & ~_is_no_return(readings, no_return)]
    if real.size and real.max() > RANGE_MIN:
        range_max = float(real.max())
    elif math.isfinite(no_return):
        range_max = no_return * (1.0 - _NO_RETURN_TOLERANCE)
    else:
        raise CarmenFormatError(f"{name}: no range reading above {RANGE_MIN} m")
    scans = [_scan(name, line, no_return, range_max, frame_id) for line in lines]
    poses = np.array([line.pose for line in lines], dtype=np.float64)
    poses[:, 2] = wrap_angle(poses[:, 2])
    # the shortest decimal of the float32 reading: 81.83, not 81.83000183
    detected = float(str(np.float32(no_return))) if math.isfinite(no_return) else None
    return CarmenLog(path=name, scans=scans, reference_poses=poses, no_return=detected)


def detect_no_return(readings: npt.NDArray[np.floating]) -> float:
    """The "no return" reading of a log, or `math.inf` when it has none.

    It is the largest reading when that exact value occurs in at least
    `_NO_RETURN_REPEATS` beams and stands out as a spike (more than
    `_NO_RETURN_SPIKE` times as many as the readings within 5 % below it, where
    real returns thin out gradually), or when it stands at least `_NO_RETURN_GAP`
    times above the next largest reading (a real return that long would be a lone
    outlier).

    Args:
        readings: all range readings [m] of the log, any shape.
    """
    values = readings[readings >= RANGE_MIN]
    if not values.size:
        return math.inf
    top = float(values.max())
    count = int(np.count_nonzero(values == top))
    below = values[values < top]
    runner_up = float(below.max()) if below.size else 0.0
    near = int(np.count_nonzero(below >= 0.95 * top))
    spike = count >= _NO_RETURN_REPEATS and count > _NO_RETURN_SPIKE * near
    if spike or top >= _NO_RETURN_GAP * runner_up:
        return top
    return math.inf


def write_carmen(
    path: str | os.PathLike[str],
    scans: Sequence[LaserScan],
    poses: npt.ArrayLike,
    *,
    no_return: float,
    host: str = "rlslam",
) -> None:
    """Write scans with their poses (K, 3) as the FLASER lines of a CARMEN log.

    The reverse of `read_carmen`, as a scanner's driver would write it: beams with
    no return (+inf) get the reading `no_return` [m], too-close beams (-inf) 0, the
    pose is both the laser and the odometry pose, and the timestamps are the scans'
    stamps in seconds. A name ending in `.gz` is gzipped; the file appears whole or
    not at all.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (len(scans), 3):
        raise ValueError(f"poses must have shape ({len(scans)}, 3), got {poses.shape}")
    lines = []
    for scan, (x, y, theta) in zip(scans, poses, strict=True):
        r = scan.ranges_array()
        readings = np.where(np.isposinf(r), no_return, np.where(np.isneginf(r), 0.0, r))
        stamp = f"{scan.stamp_ns / 1e9:.6f}"
        pose = f"{x:.6f} {y:.6f} {theta:.6f}"
        ranges = " ".join(f"{v:.3f}" for v in readings)
        lines.append(f"FLASER {r.size} {ranges} {pose} {pose} {stamp} {host} {stamp}\n")
    data = "".join(lines).encode()
    target = Path(path)
    write_atomic(target, gzip.compress(data, mtime=0) if target.name.endswith(".gz") else data)


def beam_angles(n: int) -> tuple[float, float]:
    """(angle_min, angle_increment) [rad] of an n-beam CARMEN scan over 180°."""
    return -math.pi / 2, math.pi / (n if n % 2 == 0 else n - 1)


def noisy_odometry(
    reference_poses: npt.ArrayLike,
    noise: tuple[float, float, float, float] = (0.05, 0.05, 0.05, 0.05),
    *,
    rng: np.random.Generator,
) -> npt.NDArray[np.float64]:
    """Odometry derived from reference poses with seeded motion noise.

    Each step between consecutive poses is split into rot1, trans, rot2 in the
    robot frame (`decompose`), each component gets zero-mean Gaussian noise with the
    four-parameter deviations (`sample_step`), and the noisy steps are chained from
    the first reference pose.

    Args:
        reference_poses: poses (x [m], y [m], theta [rad]), shape (K, 3), K >= 1.
        noise: (srr [m/m], srt [m/rad], str [rad/m], stt [rad/rad]).
        rng: source of randomness.

    Returns:
        Odometry poses, shape (K, 3); row 0 equals the first reference pose.
    """
    ref = np.asarray(reference_poses, dtype=np.float64)
    if ref.ndim != 2 or ref.shape[1] != 3 or len(ref) == 0:
        raise ValueError(f"reference_poses must have shape (K, 3), K >= 1, got {ref.shape}")
    step = sample_step(decompose(ref[:-1], ref[1:]), MotionNoise(*noise), rng)
    # theta_{i+1} = theta_i + rot1_i + rot2_i and the drive heads at theta_i + rot1_i
    theta = ref[0, 2] + np.concatenate([[0.0], np.cumsum(step.rot1 + step.rot2)])
    heading = theta[:-1] + step.rot1
    out = np.empty_like(ref)
    out[:, 0] = ref[0, 0] + np.concatenate([[0.0], np.cumsum(step.trans * libm.cos(heading))])
    out[:, 1] = ref[0, 1] + np.concatenate([[0.0], np.cumsum(step.trans * libm.sin(heading))])
    out[:, 2] = wrap_angle(theta)
    return out


def odometry_messages(
    poses: npt.ArrayLike, scans: Sequence[LaserScan], frame_id: str = "base_link"
) -> list[Odometry]:
    """One `Odometry` message per pose, stamped like the scan at the same index.

    Args:
        poses: odometry poses (x [m], y [m], theta [rad]), shape (K, 3).
        scans: the K scans the poses belong to.
        frame_id: robot id of the messages.
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.shape != (len(scans), 3):
        raise ValueError(f"need one pose per scan: {p.shape} poses for {len(scans)} scans")
    return [
        Odometry(stamp_ns=s.stamp_ns, frame_id=frame_id, x=float(x), y=float(y), theta=float(t))
        for s, (x, y, t) in zip(scans, p, strict=True)
    ]


def _text_lines(name: str) -> Iterator[str]:
    """Lines of a plain or gzip text file; a read or decompression error as
    CarmenFormatError.

    The file is opened once and its first bytes are peeked at, not read, so that a
    pipe (`rlslam-slam <(zcat big.log.gz | head -300)`) loses none of its lines."""
    try:
        with open(name, "rb") as raw:
            compressed = raw.peek(2)[:2] == _GZIP_MAGIC
            binary = gzip.GzipFile(fileobj=raw) if compressed else raw
            with io.TextIOWrapper(binary, encoding="ascii", errors="replace") as f:
                yield from f
    except FileNotFoundError:
        raise CarmenFormatError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise CarmenFormatError(f"{name}: is a directory, not a log file") from None
    except (OSError, EOFError, zlib.error) as exc:
        raise CarmenFormatError(f"{name}: cannot read: {exc}") from None


def _parse(name: str) -> list[_Line]:
    """The FLASER lines of a log, else its ROBOTLASER1 lines, parsed and checked;
    CarmenFormatError on the first bad one (of either kind: a log may write both for
    the same scans)."""
    lines: dict[str, list[_Line]] = {"FLASER": [], "ROBOTLASER1": []}
    for number, text in enumerate(_text_lines(name), start=1):
        fields = text.split()
        if fields and fields[0] in lines:
            try:
                lines[fields[0]].append(_PARSERS[fields[0]](number, fields))
            except ValueError as exc:
                raise CarmenFormatError(f"{name}:{number}: {exc}") from None
    return lines["FLASER"] or lines["ROBOTLASER1"]


def _parse_flaser(number: int, fields: list[str]) -> _Line:
    """FLASER line `number` split into fields; ValueError saying what is wrong."""
    n = _beam_count(fields, 1)
    if len(fields) != n + 2 + _TRAILER:
        got = len(fields) - 2 - _TRAILER
        if got < 0:
            raise ValueError(f"FLASER line is truncated: {len(fields)} fields for {n} ranges")
        raise ValueError(f"FLASER line has {got} ranges, header says {n}")
    return _line(number, fields, 2, n, 2 + n, beam_angles(n))


def _parse_robotlaser(number: int, fields: list[str]) -> _Line:
    """ROBOTLASER1 line `number` split into fields; ValueError saying what is wrong."""
    if len(fields) < _ROBOT_HEADER:
        raise ValueError(f"ROBOTLASER1 line is truncated: {len(fields)} fields")
    start, fov, resolution, _ = _floats(fields[2:6], "beam geometry", "ROBOTLASER1")
    n = _beam_count(fields, _ROBOT_HEADER - 1)
    remissions = _ROBOT_HEADER + n
    if len(fields) <= remissions:
        raise ValueError(f"ROBOTLASER1 line is truncated: {len(fields)} fields for {n} ranges")
    try:
        m = int(fields[remissions])
    except ValueError:
        raise ValueError(
            f"ROBOTLASER1 remission count {fields[remissions]!r} is not an integer"
        ) from None
    if m < 0:
        raise ValueError(f"ROBOTLASER1 remission count must be >= 0, got {m}")
    pose = remissions + 1 + m
    if len(fields) != pose + _ROBOT_TRAILER:
        raise ValueError(
            f"ROBOTLASER1 line has {len(fields)} fields, its counts ({n} ranges, "
            f"{m} remissions) say {pose + _ROBOT_TRAILER}"
        )
    if not 0 < resolution <= fov:
        raise ValueError(f"ROBOTLASER1 resolution {fields[4]} is not in (0, fov {fields[3]}]")
    return _line(number, fields, _ROBOT_HEADER, n, pose, (float(start), float(resolution)),
                 stamp=pose + 11)  # fmt: skip


def _beam_count(fields: list[str], at: int) -> int:
    """The beam count in field `at` of a laser line, at least 2."""
    kind = fields[0]
    if len(fields) <= at:
        raise ValueError(f"{kind} line has no beam count")
    try:
        n = int(fields[at])
    except ValueError:
        raise ValueError(f"{kind} beam count {fields[at]!r} is not an integer") from None
    if n < 2:
        raise ValueError(f"{kind} beam count must be at least 2, got {n}")
    return n


def _line(number: int, fields: list[str], first: int, n: int, pose: int,
          angles: tuple[float, float], stamp: int | None = None) -> _Line:  # fmt: skip
    """The `_Line` of a laser line whose n ranges start at field `first`, its laser
    pose and then its odometry at `pose`, and its timestamp at `stamp` (default:
    right after the odometry)."""
    kind = fields[0]
    ranges = _floats(fields[first : first + n], "range", kind)
    if (ranges < 0).any():
        i = int(np.flatnonzero(ranges < 0)[0])
        raise ValueError(f"{kind} range {i} is negative: {fields[first + i]}")
    x, y, theta = _floats(fields[pose : pose + 3], "pose", kind)
    _floats(fields[pose + 3 : pose + 6], "odometry", kind)
    at = pose + 6 if stamp is None else stamp
    (seconds,) = _floats(fields[at : at + 1], "timestamp", kind)
    if seconds < 0:
        raise ValueError(f"{kind} timestamp is negative: {fields[at]}")
    xyt = (float(x), float(y), float(theta))
    return _Line(number, ranges.astype(np.float32), xyt, round(seconds * 1e9), angles)


_PARSERS = {"FLASER": _parse_flaser, "ROBOTLASER1": _parse_robotlaser}


def _floats(fields: list[str], what: str, kind: str) -> npt.NDArray[np.float64]:
    """Fields of a `kind` line as finite floats; ValueError naming the first bad one."""
    try:
        values = np.array([float(f) for f in fields], dtype=np.float64)
    except ValueError:
        bad = next(f for f in fields if not _is_float(f))
        raise ValueError(f"{kind} {what} {bad!r} is not a number") from None
    if not np.isfinite(values).all():
        bad = fields[int(np.flatnonzero(~np.isfinite(values))[0])]
        raise ValueError(f"{kind} {what} {bad!r} is not finite")
    return values


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_no_return(readings: npt.NDArray[np.float32], no_return: float) -> npt.NDArray[np.bool_]:
    """Readings [m] at or above the no-return value, allowing for float32 rounding."""
    return readings >= no_return * (1.0 - _NO_RETURN_TOLERANCE)


def _scan(name: str, line: _Line, no_return: float, range_max: float, frame_id: str) -> LaserScan:
    """The LaserScan of a parsed line: no-return readings +inf, dropouts -inf."""
    r = np.where(_is_no_return(line.ranges, no_return), np.float32(np.inf), line.ranges)
    r = np.where(r < RANGE_MIN, np.float32(-np.inf), r)
    angle_min, increment = line.angles
    try:
        return LaserScan.from_ranges(
            r,
            angle_min=angle_min,
            angle_increment=increment,
            range_min=RANGE_MIN,
            range_max=range_max,
            stamp_ns=line.stamp_ns,
            frame_id=frame_id,
        )
    except MessageError as exc:
        raise CarmenFormatError(f"{name}:{line.number}: {exc}") from None
