"""Recording a run into an MCAP file that survives a kill.

`LogWriter` registers each channel with its schema (msgspec's JSON schema) and
version on first use and closes a chunk every `flush_messages` messages or
`flush_seconds` seconds (`Writer.flush`), so a kill -9 loses at most the open
chunk; `rlslam-replay repair` recovers the rest. A closed log carries the CRC of
its whole data section as well, so a garbled config record is found too. Log times
are the robot's own stamps (simulated or sensor time), never decreasing, so
recording the same run twice gives the same file and `rlslam-replay info` of two
recordings diffs cleanly.

`Recorder` is the `RunSink` that apps hand their runs to (see `rlslam.adapters.sinks`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import msgspec
from mcap.writer import CompressionType, Writer

from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.sinks import StepView
from rlslam.domain.grid import OccupancyGrid

_ENCODER = msgspec.msgpack.Encoder()
_SCHEMAS: dict[type[msgspec.Struct], bytes] = {}


def schema_of(kind: type[msgspec.Struct]) -> bytes:
    """msgspec's JSON schema of a record type, as MCAP schema data (cached)."""
    if kind not in _SCHEMAS:
        _SCHEMAS[kind] = msgspec.json.encode(msgspec.json.schema(kind))
    return _SCHEMAS[kind]


class LogWriter:
    """An MCAP writer of rlslam channels, flushed as it goes.

    Args:
        path: the file to write (replaced if it exists).
        config: the run's configuration (values are strings, e.g. JSON), stored as
            the `rlslam.config` metadata record.
        flush_messages: close the chunk after this many messages ...
        flush_seconds: ... or once this many seconds [s] passed since the last flush.
        compression: "zstd" or "none".
    """

    def __init__(
        self,
        path: Path,
        config: Mapping[str, str],
        *,
        flush_messages: int = 200,
        flush_seconds: float = 1.0,
        compression: str = "zstd",
    ) -> None:
        self.path = path
        self._file: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()
        kind = CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE
        # the data section's CRC also covers what lies outside the chunks, whose own CRCs
        # cover only their messages: the config metadata a replay takes its settings from
        self._writer = Writer(self._file, compression=kind, enable_data_crcs=True)
        self._writer.start(profile=ch.PROFILE, library="rlslam")
        self._writer.add_metadata(ch.CONFIG_METADATA, dict(config))
        self._schemas: dict[type[msgspec.Struct], int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self._flush_messages = flush_messages
        self._flush_seconds = flush_seconds
        self._pending = 0
        self._flushed_at = time.monotonic()
        self.time_ns = 0
        self.messages = 0
        self._offset_ns = 0  # added to stamps: a new episode's clock may start again at 0
        self._rebase = False
        # run records written before the robot's first message, which sets the clock
        self._early: list[tuple[str, type[msgspec.Struct], bytes]] | None = []
        self._writer.flush()

    def write(self, topic: str, kind: type[msgspec.Struct], data: bytes, stamp_ns: int = 0) -> None:
        """Add one message of type `kind` (its msgpack bytes) on `topic`.

        The log time is `stamp_ns` [ns] (shifted after `rebase`), or the latest log
        time so far if that is later: log times never decrease.
        """
        if self._rebase and stamp_ns:
            self._offset_ns = max(self.time_ns - stamp_ns, 0)
            self._rebase = False
        self.time_ns = max(self.time_ns, stamp_ns + self._offset_ns)
        self._write_early()
        self._add(topic, kind, data)

    def record(self, topic: str, record: msgspec.Struct) -> None:
        """Add a run record (see `channels.RUN_TYPES`) at the current log time.

        Records that come before the robot's first message wait for its stamp: a
        robot on wall-clock time stamps in nanoseconds since 1970, and a first
        record at log time 0 made the log span 57 years (in `rlslam-replay info`
        and on Foxglove's timeline). They wait no longer than a chunk stays open,
        so a kill loses no more than it would have.
        """
        data = _ENCODER.encode(record)
        if self._early is None:
            self._add(topic, type(record), data)
            return
        self._early.append((topic, type(record), data))
        if len(self._early) >= self._flush_messages or (
            time.monotonic() - self._flushed_at >= self._flush_seconds
        ):
            self._write_early()

    def _write_early(self) -> None:
        """Write the records that waited for the robot's clock, at the current log time."""
        early, self._early = self._early or [], None
        for record in early:
            self._add(*record)

    def _add(self, topic: str, kind: type[msgspec.Struct], data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._register(topic, kind)
        self._writer.add_message(
            channel, log_time=self.time_ns, data=data, publish_time=self.time_ns,
            sequence=self._sequence,
        )  # fmt: skip
        self._sequence += 1
        self.messages += 1
        self._pending += 1
        if self._pending >= self._flush_messages or (
            time.monotonic() - self._flushed_at >= self._flush_seconds
        ):
            self.flush()

    def add_config(self, config: Mapping[str, str]) -> None:
        """Add entries to the run's configuration (a further `rlslam.config` record)."""
        self._writer.add_metadata(ch.CONFIG_METADATA, dict(config))

    def rebase(self) -> None:
        """The next stamp continues from the current log time (a new episode's clock)."""
        self._rebase = True

    def flush(self) -> None:
        """Close the open chunk and push it to the file: a kill after this loses nothing."""
        self._writer.flush()
        self._file.flush()
        self._pending = 0
        self._flushed_at = time.monotonic()

    def close(self) -> None:
        """Write the index and footer: the file becomes a complete, indexed MCAP."""
        if self._file.closed:
            return
        self._write_early()
        self._writer.finish()
        self._file.close()

    def _register(self, topic: str, kind: type[msgspec.Struct]) -> int:
        schema = self._schemas.get(kind)
        if schema is None:
            schema = self._writer.register_schema(
                name=ch.schema_name(kind), encoding=ch.SCHEMA_ENCODING, data=schema_of(kind)
            )
            self._schemas[kind] = schema
        version = str(ch.SCHEMA_VERSIONS[kind.__name__])
        channel = self._writer.register_channel(
            topic=topic,
            message_encoding=ch.MESSAGE_ENCODING,
            schema_id=schema,
            metadata={ch.VERSION_KEY: version},
        )
        self._channels[topic] = channel
        return channel


def map_snapshot(step: int, grid: OccupancyGrid) -> ch.MapSnapshot:
    """The map record of `grid` at `step` (the log-odds bytes, exact)."""
    h, w = grid.shape
    return ch.MapSnapshot(
        step=step, resolution=grid.resolution, origin_x=float(grid.origin[0]),
        origin_y=float(grid.origin[1]), width=w, height=h, cells=grid.cells.tobytes(),
    )  # fmt: skip


def _pose(step: int, pose: Any) -> ch.StepPose:
    x, y, theta = (float(v) for v in pose)
    return ch.StepPose(step=step, x=x, y=y, theta=theta)


class Recorder:
    """A `RunSink` that writes a run's port traffic and outputs to an MCAP log.

    Args:
        path: the log to write.
        config: the run's configuration (see `LogWriter`).
        map_every: write a map snapshot every this many steps (and at each episode's end).
        flush_messages, flush_seconds: see `LogWriter`.
    """

    def __init__(
        self,
        path: Path,
        config: Mapping[str, str],
        *,
        map_every: int = 50,
        flush_messages: int = 200,
        flush_seconds: float = 1.0,
    ) -> None:
        self.log = LogWriter(
            path, config, flush_messages=flush_messages, flush_seconds=flush_seconds
        )
        self.map_every = map_every
        self._last: StepView | None = None
        self._mapped_step = -1

    def configure(self, config: Mapping[str, str]) -> None:
        self.log.add_config(config)

    def begin(
        self,
        episode: int,
        seed: int,
        rng_state: dict[str, Any] | None,
        settings: Mapping[str, str] | None = None,
    ) -> None:
        state = "" if rng_state is None else json.dumps(rng_state)
        own = json.dumps(dict(settings)) if settings else ""
        if episode:
            self.log.rebase()
        self.log.record(
            ch.EPISODE, ch.EpisodeStart(episode=episode, seed=seed, rng_state=state, settings=own)
        )
        self._last, self._mapped_step = None, -1

    def port(self, message: msgspec.Struct) -> None:
        kind = type(message)
        topic = ch.PORT_TYPES.get(kind.__name__)
        if topic is None:
            raise TypeError(f"no MCAP channel for port messages of type {kind.__name__}")
        self.log.write(topic, kind, _ENCODER.encode(message), getattr(message, "stamp_ns", 0))

    def step(self, view: StepView) -> None:
        s, log = view.step, self.log
        if view.action is not None:
            log.record(ch.ACTION, ch.StepAction(step=s, action=int(view.action)))
        log.record(ch.POSE, _pose(s, view.pose))
        if view.true_pose is not None:
            log.record(ch.TRUE_POSE, _pose(s, view.true_pose))
        if view.completeness is not None:
            log.record(ch.COMPLETENESS, ch.StepScalar(step=s, value=float(view.completeness)))
        if view.reward is not None:
            log.record(ch.REWARD, ch.StepScalar(step=s, value=float(view.reward)))
        if s % self.map_every == 0:
            self._snapshot(view)
        self._last = view

    def end(self, episode: int, steps: int, reason: str) -> None:
        if self._last is not None and self._mapped_step != self._last.step:
            self._snapshot(self._last)
        self.log.record(ch.EPISODE_END, ch.EpisodeEnd(episode=episode, steps=steps, end=reason))
        self.log.flush()

    def metrics(self, env_steps: int, values: Mapping[str, float]) -> None:
        """Not recorded: the log holds episodes; a training curve is in metrics.csv."""

    def close(self) -> None:
        self.log.close()

    def _snapshot(self, view: StepView) -> None:
        self.log.record(ch.MAP, map_snapshot(view.step, view.mapper.grid))
        self._mapped_step = view.step
