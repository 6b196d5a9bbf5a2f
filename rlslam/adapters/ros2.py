"""ROS 2 bags (MCAP, CDR) in and out: `sensor_msgs/msg/LaserScan` and `nav_msgs/msg/Odometry`.

Users' own LiDAR data lives in ROS 2 bags; `read_bag` turns one into what the filter
takes, with no ROS install (mcap-ros2-support decodes CDR from the schemas the bag
carries). Each scan is paired with the odometry message nearest to it in time (the
messages' header stamps); a reference topic (another `nav_msgs/msg/Odometry`, e.g.
a motion-capture or corrected pose) is paired the same way and is optional.

Scan conventions become REP 117's: NaN and readings above `range_max` mean no return
(+inf), readings below `range_min` too close (-inf); a scan with a negative angle
increment is reversed. `write_bag` writes the same two message types (tests, and
for turning a CARMEN log into a bag).
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rlslam.adapters.files import write_atomic
from rlslam.domain.messages import LaserScan, MessageError

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
_SEPARATOR = "=" * 80

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_SCAN = (
    "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
    "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
    "float32[] ranges\nfloat32[] intensities\n"
)
_ODOMETRY = (
    "std_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
)
_DEPENDENCIES = {
    "std_msgs/Header": _HEADER,
    "builtin_interfaces/Time": _TIME,
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
}
_USES = {
    SCAN_TYPE: ("std_msgs/Header", "builtin_interfaces/Time"),
    ODOMETRY_TYPE: tuple(_DEPENDENCIES),
}


class BagError(ValueError):
    """A ROS 2 bag cannot be used; the message is one line naming the file and topic."""


@dataclass(frozen=True)
class Bag:
    """What the filter takes from a bag.

    Attributes:
        scans: K scans, in time order.
        odometry: the odometry pose (x [m], y [m], theta [rad]) paired with each, (K, 3).
        reference: the reference pose paired with each, (K, 3), or None.
    """

    scans: list[LaserScan]
    odometry: npt.NDArray[np.float64]
    reference: npt.NDArray[np.float64] | None


def msgdef(datatype: str) -> str:
    """The .msg text of `datatype` with its dependencies appended, as a bag stores it."""
    own = _SCAN if datatype == SCAN_TYPE else _ODOMETRY
    parts = [own] + [
        f"{_SEPARATOR}\nMSG: {name}\n{_DEPENDENCIES[name]}" for name in _USES[datatype]
    ]
    return "".join(parts)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def scan_from_ros(msg: Any, stamp_ns: int | None = None) -> LaserScan:
    """A `sensor_msgs/msg/LaserScan` as a LaserScan (REP 117 ranges, see the module),
    stamped `stamp_ns` if given, else with its header's stamp."""
    r = np.asarray(msg.ranges, dtype=np.float32)
    lo, hi = float(msg.range_min), float(msg.range_max)
    out = np.where(np.isnan(r) | (r > hi), np.float32(np.inf), r)
    out = np.where(out < lo, np.float32(-np.inf), out)
    angle_min, increment = float(msg.angle_min), float(msg.angle_increment)
    if increment < 0:
        angle_min, increment, out = angle_min + increment * (len(out) - 1), -increment, out[::-1]
    return LaserScan.from_ranges(
        out, angle_min=angle_min, angle_increment=increment, range_min=lo, range_max=hi,
        stamp_ns=_stamp_ns(msg.header) if stamp_ns is None else stamp_ns,
        frame_id=str(msg.header.frame_id),
    )  # fmt: skip


def _messages(path: str, topic: str, datatype: str) -> list[tuple[int, Any]]:
    """(stamp [ns], decoded message) of every message on `topic`, checked for `datatype`:
    the header's stamp, or where that is zero (hand-made and converted bags) the time
    the message was logged."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: list[tuple[int, Any]] = []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise BagError(f"{path}: no summary section (a torn bag: rlslam-replay repair)")
            schemas = summary.schemas
            found = {
                c.topic: schemas[c.schema_id].name
                for c in summary.channels.values()
                if c.schema_id in schemas
            }
            if topic not in found:
                listed = ", ".join(sorted(found)) or "none"
                raise BagError(f"{path}: no topic {topic} (topics in the bag: {listed})")
            if found[topic] != datatype:
                raise BagError(f"{path}: {topic} holds {found[topic]}, expected {datatype}")
            for _, _, message, ros in reader.iter_decoded_messages(topics=[topic]):
                stamp = _stamp_ns(ros.header) or message.log_time
                out.append((stamp, ros))
    except FileNotFoundError:
        raise BagError(f"{path}: no such file") from None
    except BagError:
        raise
    except (McapError, OSError, ValueError, KeyError, EOFError, IndexError, struct.error) as exc:
        # a payload that does not decode by its schema raises struct.error or IndexError
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise BagError(f"{path}: not a readable ROS 2 MCAP bag ({reason})") from None
    if not out:
        raise BagError(f"{path}: no messages on {topic}")
    return out


def _paired(stamps: npt.NDArray[np.int64], at: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Index into sorted `stamps` of the one nearest to each time in `at`."""
    right = np.clip(np.searchsorted(stamps, at), 1, len(stamps) - 1) if len(stamps) > 1 else None
    if right is None:
        return np.zeros(len(at), np.int64)
    left = right - 1
    return np.where(np.abs(at - stamps[left]) <= np.abs(stamps[right] - at), left, right)


def _poses(path: str, topic: str, at: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """The poses on odometry `topic` nearest in time to each of `at` [ns], (len(at), 3)."""
    messages = sorted(_messages(path, topic, ODOMETRY_TYPE), key=lambda m: m[0])
    stamps = np.array([s for s, _ in messages], np.int64)
    poses = np.array([
        (m.pose.pose.position.x, m.pose.pose.position.y, _yaw(m.pose.pose.orientation))
        for _, m in messages
    ])  # fmt: skip
    bad = np.flatnonzero(~np.isfinite(poses).all(axis=1))
    if bad.size:
        x, y, theta = poses[bad[0]]
        raise BagError(
            f"{path}: {topic} message {bad[0]} (in time order): pose ({x}, {y}, {theta}) "
            "is not finite"
        )
    return poses[_paired(stamps, at)]


def read_bag(
    path: str | os.PathLike[str], scan_topic: str, odom_topic: str, reference_topic: str | None
) -> Bag:
    """Scans with their odometry (and reference) poses from a ROS 2 MCAP bag.

    Raises:
        BagError: the file is missing or not a ROS 2 MCAP bag, a topic is missing or of
            the wrong type, or a scan does not make a valid LaserScan.
    """
    name = os.fspath(path)
    scans: list[LaserScan] = []
    for i, (stamp, msg) in enumerate(
        sorted(_messages(name, scan_topic, SCAN_TYPE), key=lambda m: m[0])
    ):
        try:
            scans.append(scan_from_ros(msg, stamp))
        except MessageError as exc:
            raise BagError(f"{name}: scan {i} on {scan_topic}: {exc}") from None
    at = np.array([s.stamp_ns for s in scans], np.int64)
    reference = _poses(name, reference_topic, at) if reference_topic else None
    return Bag(scans, _poses(name, odom_topic, at), reference)


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _odometry(stamp_ns: int, pose: npt.NDArray[np.float64]) -> dict[str, Any]:
    x, y, theta = (float(v) for v in pose)
    zero3 = {"x": 0.0, "y": 0.0, "z": 0.0}
    return {
        "header": {"stamp": _time(stamp_ns), "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {
            "x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}},
            "covariance": [0.0] * 36},
        "twist": {"twist": {"linear": zero3, "angular": zero3}, "covariance": [0.0] * 36},
    }  # fmt: skip


def _scan(scan: LaserScan) -> dict[str, Any]:
    n = scan.beam_count
    return {
        "header": {"stamp": _time(scan.stamp_ns), "frame_id": scan.frame_id},
        "angle_min": scan.angle_min, "angle_max": scan.angle_min + scan.angle_increment * (n - 1),
        "angle_increment": scan.angle_increment, "time_increment": 0.0, "scan_time": 0.0,
        "range_min": scan.range_min, "range_max": scan.range_max,
        "ranges": scan.ranges_array().tolist(), "intensities": [],
    }  # fmt: skip


def write_bag(
    path: Path,
    scans: Sequence[LaserScan],
    odometry: npt.ArrayLike,
    *,
    reference: npt.ArrayLike | None = None,
    topics: tuple[str, str, str] = ("/scan", "/odom", "/ground_truth"),
) -> None:
    """Write scans with odometry poses (K, 3) (and reference poses) as a ROS 2 MCAP bag.

    Each message is stamped with its scan's stamp. The file appears whole or not at all.
    """
    import io

    from mcap_ros2.writer import Writer

    buffer = io.BytesIO()
    writer = Writer(buffer)
    scan_schema = writer.register_msgdef(SCAN_TYPE, msgdef(SCAN_TYPE))
    odom_schema = writer.register_msgdef(ODOMETRY_TYPE, msgdef(ODOMETRY_TYPE))
    scan_topic, odom_topic, reference_topic = topics
    odom = np.asarray(odometry, dtype=np.float64)
    ref = None if reference is None else np.asarray(reference, dtype=np.float64)
    for i, scan in enumerate(scans):
        t = scan.stamp_ns
        writer.write_message(scan_topic, scan_schema, _scan(scan), log_time=t, publish_time=t)
        writer.write_message(odom_topic, odom_schema, _odometry(t, odom[i]), log_time=t)
        if ref is not None:
            writer.write_message(reference_topic, odom_schema, _odometry(t, ref[i]), log_time=t)
    writer.finish()
    write_atomic(path, buffer.getvalue())
