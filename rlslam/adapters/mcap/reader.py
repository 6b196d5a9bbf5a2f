"""Reading rlslam MCAP logs, whole, torn or damaged, with one-line errors.

Logs are read record by record in file order (`framing.walk`), not through the
summary index: a log whose recorder was killed has no index or footer, yet every
chunk it flushed is complete and comes back. `read_log(..., allow_torn=False)`
refuses a torn or damaged log (the caller should repair it first); `allow_torn=True`
returns every intact chunk it holds, also those after a garbled one, and says what
was lost (`RecordedLog.damages`, `RecordedLog.orphans`): that is how `rlslam-replay
repair` works.

Every problem is a `LogError` whose message is one line naming the file and what is
wrong: not MCAP, truncated or garbled (bad CRC, bad record; with the byte offset), a
channel without its schema, a schema version this code does not know, or a message
that does not decode.
"""

from __future__ import annotations

import json
import mmap
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import TypeVar

import msgspec
from mcap.records import Channel, Header, McapRecord, Message, Metadata, Schema

from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.framing import Damage, NotMcap, Walk, walk

T = TypeVar("T", bound=msgspec.Struct)
RUN_KINDS = ("explore", "slam")
"""The kinds of run a log's config names: an exploration (eval, agent, train) or SLAM."""


class LogError(ValueError):
    """An MCAP log cannot be used; the message is one line naming the file."""


@dataclass(frozen=True)
class LogChannel:
    """One channel of a log: topic, schema name and version, message encoding."""

    id: int
    topic: str
    schema: str
    version: int | None
    encoding: str
    schema_data: bytes
    schema_encoding: str


@dataclass(frozen=True)
class LogMessage:
    """One message: its channel's topic, log time [ns] and payload bytes."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class RecordedLog:
    """Everything a log holds, in file order.

    Attributes:
        path: the file.
        channels: by topic.
        messages: all messages in file order.
        metadata: metadata records by name (the run's config is `channels.CONFIG_METADATA`).
        complete: the file ends with its footer (False: torn, e.g. a killed recorder).
        profile: the header's profile ("rlslam" for our logs).
        chunks: chunks read.
        damages: the byte ranges skipped as torn or garbled (only with `allow_torn`).
        orphans: messages dropped because the definition of their channel (or of its
            schema) lay in a damaged range, by topic ("channel N" if the topic is lost
            too); only with `allow_torn`.
        data_crc_ok: False when the data section's CRC does not match although every
            chunk's does (a record outside the chunks, e.g. the config, changed).
    """

    path: str
    channels: dict[str, LogChannel] = field(default_factory=dict)
    messages: list[LogMessage] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    profile: str = ""
    chunks: int = 0
    damages: list[Damage] = field(default_factory=list)
    orphans: Counter[str] = field(default_factory=Counter)
    data_crc_ok: bool = True

    @property
    def config(self) -> dict[str, str]:
        """The run's configuration record (empty if the log has none)."""
        return self.metadata.get(ch.CONFIG_METADATA, {})

    def config_json(self, key: str) -> object:
        """A JSON value of the config record; LogError if missing or not JSON."""
        text = self.config.get(key)
        if text is None:
            raise LogError(f"{self.path}: the config record has no {key!r} entry")
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            raise LogError(f"{self.path}: config entry {key!r} is not JSON") from None

    @property
    def lost_config(self) -> bool:
        """An rlslam log (by its header's profile) without its run's config, e.g. one
        whose config record a repair dropped with a damaged range."""
        return self.profile == ch.PROFILE and not self.config.get("kind")

    def run_kind(self) -> str:
        """The recorded run's kind ("explore" or "slam"); LogError for a log that is no
        rlslam run's (another tool's MCAP, or a Foxglove export of ours)."""
        kind = self.config.get("kind", "")
        if self.lost_config:
            raise LogError(
                f"{self.path}: an rlslam log without its run's config (metadata "
                f"{ch.CONFIG_METADATA!r} has no kind; dropped by `rlslam-replay repair` with "
                "a damaged range?)"
            )
        if kind not in RUN_KINDS:
            raise LogError(f"{self.path}: not an rlslam run log (config kind {kind!r})")
        return kind

    def counts(self) -> Counter[str]:
        """Messages per topic."""
        return Counter(m.topic for m in self.messages)

    def decoded(self, topic: str, kind: type[T]) -> list[T]:
        """The messages of `topic` decoded as `kind`; LogError naming the first bad one."""
        channel = self.channels.get(topic)
        if channel is None:
            return []
        check_channel(self.path, channel, kind)
        decoder = msgspec.msgpack.Decoder(kind)
        out = []
        for i, message in enumerate(m for m in self.messages if m.topic == topic):
            try:
                out.append(decoder.decode(message.data))
            except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as exc:
                reason = " ".join(str(exc).split())
                raise LogError(
                    f"{self.path}: message {i} on {topic} is garbled: {reason}"
                ) from None
        return out


def check_channel(path: str, channel: LogChannel, kind: type[msgspec.Struct]) -> None:
    """LogError unless `channel` holds `kind` in the schema version this code reads."""
    want = ch.schema_name(kind)
    if channel.schema != want:
        raise LogError(
            f"{path}: channel {channel.topic} has schema {channel.schema!r}, expected {want!r}"
        )
    if channel.encoding != ch.MESSAGE_ENCODING:
        raise LogError(
            f"{path}: channel {channel.topic} is {channel.encoding!r}-encoded, expected msgpack"
        )
    version = ch.SCHEMA_VERSIONS[kind.__name__]
    if channel.version != version:
        raise LogError(
            f"{path}: channel {channel.topic} has {channel.schema} schema version "
            f"{channel.version}, this rlslam reads version {version}"
        )


def read_log(path: str | os.PathLike[str], *, allow_torn: bool = False) -> RecordedLog:
    """Read every record of an MCAP log in file order.

    Args:
        path: the log.
        allow_torn: return what a torn or damaged log holds (every intact chunk, also
            those after a garbled one) instead of raising; `damages` and `orphans`
            say what was dropped.

    Raises:
        LogError: see the module docstring.
    """
    name = os.fspath(path)
    repair = f"`rlslam-replay repair {name} FIXED.mcap` keeps every intact chunk"
    found = _walk_file(name, stop_at_damage=not allow_torn)
    log = RecordedLog(path=name, chunks=found.chunks, complete=found.complete,
                      data_crc_ok=found.data_crc_ok)  # fmt: skip
    _take_all(log, found.records, strict=not allow_torn)
    if allow_torn:
        log.damages = found.damages
        return log
    if found.damages:
        first = found.damages[0]
        what = "truncated or garbled" if first.cut else "garbled"
        raise LogError(
            f"{name}: {what} at byte {first.start}: {first.reason} (after "
            f"{len(log.messages)} messages); {repair}"
        )
    if not found.data_crc_ok:
        raise LogError(
            f"{name}: garbled before byte {found.data_end}: the data section's CRC does not "
            "match though every chunk's does (a record outside the chunks, such as the "
            f"config, changed); {repair}"
        )
    if not log.complete:
        raise LogError(
            f"{name}: truncated after {len(log.messages)} messages (no footer: a killed "
            f"recorder?); {repair}"
        )
    return log


def _walk_file(name: str, *, stop_at_damage: bool) -> Walk:
    """`framing.walk` of the file `name`, memory-mapped read-only; LogError if unreadable."""
    try:
        with open(name, "rb") as f:
            if not os.fstat(f.fileno()).st_size:
                raise LogError(f"{name}: empty file, not an MCAP log")
            with (
                mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mapped,
                memoryview(mapped) as view,
            ):
                return walk(view, stop_at_damage=stop_at_damage)
    except FileNotFoundError:
        raise LogError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{name}: is a folder, not an MCAP log") from None
    except NotMcap:
        raise LogError(f"{name}: not an MCAP file (bad magic bytes)") from None
    except OSError as exc:
        raise LogError(f"{name}: cannot read: {exc.strerror or exc}") from None


def _take_all(log: RecordedLog, records: list[McapRecord], *, strict: bool) -> None:
    """Add `records` to `log`.

    `strict`: every channel and schema must be declared before its first use. Else
    (a salvaged log) every declaration kept anywhere counts, e.g. one repeated in the
    summary, and a message whose channel has none is dropped into `log.orphans`.
    """
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    if not strict:
        for record in records:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
        for record in records:
            if isinstance(record, Channel):
                _take(log, record, schemas, topics, strict=False)
    for record in records:
        _take(log, record, schemas, topics, strict=strict)


def _take(
    log: RecordedLog, record: object, schemas: dict[int, Schema], topics: dict[int, str],
    *, strict: bool = True,
) -> None:  # fmt: skip
    """Add one record to `log`."""
    if isinstance(record, Message):
        topic = topics.get(record.channel_id)
        if topic is None:
            if strict:
                raise LogError(
                    f"{log.path}: message on channel {record.channel_id}, never declared"
                )
            log.orphans[f"channel {record.channel_id}"] += 1
        elif topic not in log.channels:  # declared, but its schema was lost
            log.orphans[topic] += 1
        else:
            log.messages.append(
                LogMessage(topic, record.log_time, record.publish_time, record.data)
            )
    elif isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        if record.topic in log.channels or record.id in topics:
            return  # a repeated declaration (e.g. in a chunk and in the summary)
        schema = schemas.get(record.schema_id)
        if record.schema_id and schema is None:
            if strict:
                raise LogError(
                    f"{log.path}: channel {record.topic} names undeclared schema {record.schema_id}"
                )
            topics[record.id] = record.topic  # its messages become orphans
            return
        version_text = record.metadata.get(ch.VERSION_KEY)
        version = int(version_text) if version_text and version_text.isdigit() else None
        topics[record.id] = record.topic
        log.channels[record.topic] = LogChannel(
            id=record.id, topic=record.topic, schema=schema.name if schema else "",
            version=version, encoding=record.message_encoding,
            schema_data=schema.data if schema else b"",
            schema_encoding=schema.encoding if schema else "",
        )  # fmt: skip
    elif isinstance(record, Metadata):
        log.metadata.setdefault(record.name, {}).update(record.metadata)
    elif isinstance(record, Header) and not log.profile:
        log.profile = record.profile
