"""Export a run log in Foxglove's well-known schemas, for Foxglove's 3-D panel.

Each step becomes JSON-encoded messages on these topics, all in the `map` frame:

    /scan            foxglove.LaserScan     the scan, placed at the pose estimate
    /pose            foxglove.PoseInFrame   the pose estimate
    /true_pose       foxglove.PoseInFrame   the true or reference pose, where recorded
    /trajectory      foxglove.PosesInFrame  the estimated trajectory so far (every
                                            `trajectory_every` steps and at the end)
    /true_trajectory foxglove.PosesInFrame  the same for the true poses
    /map             foxglove.Grid          each recorded map snapshot

Foxglove recognises a message by its schema name (`foxglove.LaserScan`, ...) and
reads JSON messages against the schema's JSON schema. The structs below carry the
fields of Foxglove's schemas (foxglove/foxglove-sdk, schemas/jsonschema); their
msgspec JSON schemas, with references inlined, are the schemas written.

Conventions: beams with no return (+inf) and too-close beams (-inf) get range 0
(JSON has no infinity; Foxglove draws them at the sensor). A map cell holds 0
(free), 100 (occupied) or -1 (unknown), INT8, as `nav_msgs/OccupancyGrid` does, by
the default occupancy thresholds (`GridConfig`).
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType, Writer

from rlslam.adapters.files import write_atomic
from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.reader import RecordedLog
from rlslam.adapters.mcap.replay import RecordedEpisode, split_episodes
from rlslam.domain.grid import GridConfig, OccupancyGrid

FRAME = "map"
INT8 = 2
"""foxglove.NumericType of a signed 8-bit integer."""


class Time(msgspec.Struct, frozen=True):
    sec: int
    nsec: int


class Vector3(msgspec.Struct, frozen=True):
    x: float
    y: float
    z: float


class Vector2(msgspec.Struct, frozen=True):
    x: float
    y: float


class Quaternion(msgspec.Struct, frozen=True):
    x: float
    y: float
    z: float
    w: float


class Pose(msgspec.Struct, frozen=True):
    position: Vector3
    orientation: Quaternion


class LaserScanMessage(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    pose: Pose
    start_angle: float
    end_angle: float
    ranges: list[float]
    intensities: list[float]


class PoseInFrame(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    pose: Pose


class PosesInFrame(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    poses: list[Pose]


class PackedElementField(msgspec.Struct, frozen=True):
    name: str
    offset: int
    type: int


class Grid(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    pose: Pose
    column_count: int
    cell_size: Vector2
    row_stride: int
    cell_stride: int
    fields: list[PackedElementField]
    data: bytes


SCHEMAS: dict[str, type[msgspec.Struct]] = {
    "foxglove.LaserScan": LaserScanMessage,
    "foxglove.PoseInFrame": PoseInFrame,
    "foxglove.PosesInFrame": PosesInFrame,
    "foxglove.Grid": Grid,
}
TOPICS: dict[str, str] = {
    "/scan": "foxglove.LaserScan",
    "/pose": "foxglove.PoseInFrame",
    "/true_pose": "foxglove.PoseInFrame",
    "/trajectory": "foxglove.PosesInFrame",
    "/true_trajectory": "foxglove.PosesInFrame",
    "/map": "foxglove.Grid",
}


def json_schema(name: str) -> dict[str, Any]:
    """The JSON schema of a Foxglove schema `name`, with every `$ref` inlined."""
    raw = msgspec.json.schema(SCHEMAS[name])
    defs = raw.get("$defs", {})

    def inline(node: Any) -> Any:
        if isinstance(node, dict):
            if "$ref" in node:
                return inline(defs[node["$ref"].rsplit("/", 1)[-1]])
            return {k: inline(v) for k, v in node.items()}
        if isinstance(node, list):
            return [inline(v) for v in node]
        return node

    schema = inline(raw)
    schema["title"] = name
    return schema


def _time(ns: int) -> Time:
    return Time(ns // 1_000_000_000, ns % 1_000_000_000)


def _pose(x: float, y: float, theta: float) -> Pose:
    half = theta / 2.0
    return Pose(Vector3(x, y, 0.0), Quaternion(0.0, 0.0, math.sin(half), math.cos(half)))


def _grid(snapshot: ch.MapSnapshot, time: Time) -> Grid:
    cells = np.frombuffer(snapshot.cells, np.int8).reshape(snapshot.height, snapshot.width)
    grid = OccupancyGrid(GridConfig(resolution=snapshot.resolution), cells.copy())
    return Grid(
        timestamp=time, frame_id=FRAME, pose=_pose(snapshot.origin_x, snapshot.origin_y, 0.0),
        column_count=snapshot.width, cell_size=Vector2(snapshot.resolution, snapshot.resolution),
        row_stride=snapshot.width, cell_stride=1,
        fields=[PackedElementField("occupancy", 0, INT8)], data=grid.trinary().tobytes(),
    )  # fmt: skip


class _Out:
    """A JSON MCAP writer of the Foxglove topics."""

    def __init__(self) -> None:
        self.buffer = io.BytesIO()
        self.writer = Writer(self.buffer, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="rlslam export")
        schema_ids = {
            name: self.writer.register_schema(
                name=name, encoding="jsonschema", data=msgspec.json.encode(json_schema(name))
            )
            for name in SCHEMAS
        }
        self.channels = {
            topic: self.writer.register_channel(topic, "json", schema_ids[name])
            for topic, name in TOPICS.items()
        }
        self.counts = dict.fromkeys(TOPICS, 0)

    def write(self, topic: str, time_ns: int, message: msgspec.Struct) -> None:
        self.writer.add_message(
            self.channels[topic], log_time=time_ns, data=msgspec.json.encode(message),
            publish_time=time_ns,
        )  # fmt: skip
        self.counts[topic] += 1


def _strip(out: _Out, topic: str, time_ns: int, poses: list[npt.NDArray[np.float64]]) -> None:
    if poses:
        strip = [_pose(*map(float, p)) for p in poses]
        out.write(topic, time_ns, PosesInFrame(_time(time_ns), FRAME, strip))


def _export_episode(out: _Out, ep: RecordedEpisode, trajectory_every: int, start_ns: int) -> int:
    """Write one episode; returns the last log time used [ns]."""
    estimated: list[npt.NDArray[np.float64]] = []
    true: list[npt.NDArray[np.float64]] = []
    t = start_ns
    for step, scan in enumerate(ep.scans):
        t = max(ep.scan_times_ns[step], t + 1)
        stamp = _time(t)
        pose = ep.poses.get(step)
        if pose is not None:
            estimated.append(pose)
            out.write("/pose", t, PoseInFrame(stamp, FRAME, _pose(*map(float, pose))))
            ranges = scan.ranges_array().astype(np.float64)
            ranges[~np.isfinite(ranges)] = 0.0
            end = scan.angle_min + scan.angle_increment * (scan.beam_count - 1)
            out.write("/scan", t, LaserScanMessage(
                stamp, FRAME, _pose(*map(float, pose)), scan.angle_min, end,
                ranges.tolist(), [],
            ))  # fmt: skip
        if step in ep.true_poses:
            true.append(ep.true_poses[step])
            out.write("/true_pose", t, PoseInFrame(stamp, FRAME, _pose(*map(float, true[-1]))))
        if step in ep.maps:
            out.write("/map", t, _grid(ep.maps[step], stamp))
        if step % trajectory_every == 0 or step == len(ep.scans) - 1:
            _strip(out, "/trajectory", t, estimated)
            _strip(out, "/true_trajectory", t, true)
    return t


def export_foxglove(log: RecordedLog, target: Path, trajectory_every: int = 10) -> dict[str, int]:
    """Write `log`'s scans, poses, trajectories and maps to `target` (see the module).

    Returns the number of messages per topic. The file appears whole or not at all.

    Raises:
        LogError: a channel of the log has the wrong schema or is garbled.
    """
    out = _Out()
    t = 0
    for ep in split_episodes(log):
        t = _export_episode(out, ep, trajectory_every, t)
    out.writer.finish()
    write_atomic(target, out.buffer.getvalue())
    return out.counts
