"""The channels of an rlslam MCAP log: topic names, record types, schema versions.

Port channels (`/robot/...`) hold the exact msgpack bytes of the domain messages
that crossed a robot port (`rlslam.domain.messages.encode`). Run channels
(`/run/...`) hold the run's own outputs as the small structs below, also msgpack.
Each channel's schema is msgspec's JSON schema of its type, named
`rlslam.<Type>`, and the channel's metadata says the schema's version: a reader
refuses a log whose version it does not know instead of misreading it.
"""

from __future__ import annotations

import msgspec

SCAN = "/robot/scan"
ODOMETRY = "/robot/odom"
COMMAND = "/robot/cmd_vel"
STATUS = "/robot/status"
EPISODE = "/run/episode"
EPISODE_END = "/run/episode_end"
ACTION = "/run/action"
POSE = "/run/pose_estimate"
TRUE_POSE = "/run/true_pose"
COMPLETENESS = "/run/completeness"
REWARD = "/run/reward"
MAP = "/run/map"

CONFIG_METADATA = "rlslam.config"
"""Name of the metadata record that holds the run's configuration (JSON strings)."""
PROFILE = "rlslam"
MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
VERSION_KEY = "schema_version"
SCHEMA_PREFIX = "rlslam."


class EpisodeStart(msgspec.Struct, frozen=True, kw_only=True):
    """An episode begins. `rng_state`: the SLAM filter's generator state (JSON), or "".

    `settings`: the run's settings that are this episode's own, as a JSON object of
    config entries in the form of the `rlslam.config` record (strings, most of them
    JSON), which replace the record's for this episode (a training run's evaluation
    on several worlds or starts: each has its own `episode` settings, the area and
    step limit); "": the record's entries hold (every log before the field).
    """

    episode: int
    seed: int
    rng_state: str = ""
    settings: str = ""


class EpisodeEnd(msgspec.Struct, frozen=True, kw_only=True):
    """An episode ended after `steps` steps; `end` says why ("completed", ...)."""

    episode: int
    steps: int
    end: str


class StepAction(msgspec.Struct, frozen=True, kw_only=True):
    """The action (0..3) taken before step `step`'s scan."""

    step: int
    action: int


class StepPose(msgspec.Struct, frozen=True, kw_only=True):
    """A pose (x [m], y [m], theta [rad]) at step `step`."""

    step: int
    x: float
    y: float
    theta: float


class StepScalar(msgspec.Struct, frozen=True, kw_only=True):
    """One number at step `step` (a reward, a completeness in [0, 1])."""

    step: int
    value: float


class MapSnapshot(msgspec.Struct, frozen=True, kw_only=True):
    """The SLAM map at step `step`: int8 log-odds units, row-major, row = y.

    Attributes:
        resolution: cell size [m].
        origin_x, origin_y: world position [m] of the lower-left corner of cell [0, 0].
        width, height: columns and rows.
        cells: width · height int8 values.
    """

    step: int
    resolution: float
    origin_x: float
    origin_y: float
    width: int
    height: int
    cells: bytes


PORT_TYPES: dict[str, str] = {
    "LaserScan": SCAN,
    "Odometry": ODOMETRY,
    "VelocityCommand": COMMAND,
    "RobotStatus": STATUS,
}
"""Port message type name → its channel."""

RUN_TYPES: dict[str, type[msgspec.Struct]] = {
    EPISODE: EpisodeStart,
    EPISODE_END: EpisodeEnd,
    ACTION: StepAction,
    POSE: StepPose,
    TRUE_POSE: StepPose,
    COMPLETENESS: StepScalar,
    REWARD: StepScalar,
    MAP: MapSnapshot,
}
"""Run channel → its record type."""

SCHEMA_VERSIONS: dict[str, int] = {
    "LaserScan": 1,
    "Odometry": 1,
    "VelocityCommand": 1,
    "RobotStatus": 1,
    "EpisodeStart": 1,
    "EpisodeEnd": 1,
    "StepAction": 1,
    "StepPose": 1,
    "StepScalar": 1,
    "MapSnapshot": 1,
}
"""Type name → the schema version this code writes and reads. Bump on any change of
fields or meaning that a reader of the other version would misread, so such logs are
refused with a clear message. A field added with a default is no such change: msgspec
fills the default where an older log lacks it and an older reader skips the field it
does not know, so both read both (`RobotStatus.world`, `EpisodeStart.settings`, v1
still; tests/unit/test_messages.py)."""


def schema_name(kind: type[msgspec.Struct]) -> str:
    """The MCAP schema name of a record type."""
    return SCHEMA_PREFIX + kind.__name__
