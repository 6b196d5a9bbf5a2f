"""Reading rlslam MCAP logs, whole or torn, with one-line errors.

Logs are read as a stream of records in file order (`StreamReader`), not through the
summary index: a log whose recorder was killed has no index or footer, yet every
chunk it flushed is complete and comes back. `read_log(..., allow_torn=False)`
refuses such a log (the caller should repair it first); `allow_torn=True` returns
what it holds, which is how `rlslam-replay repair` works.

Every problem is a `LogError` whose message is one line naming the file and what is
wrong: not MCAP, truncated, garbled (bad CRC, bad record), a channel without its
schema, a schema version this code does not know, or a message that does not decode.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import msgspec
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from rlslam.adapters.mcap import channels as ch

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
    """

    path: str
    channels: dict[str, LogChannel] = field(default_factory=dict)
    messages: list[LogMessage] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    profile: str = ""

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

    def run_kind(self) -> str:
        """The recorded run's kind ("explore" or "slam"); LogError for a log that is no
        rlslam run's (another tool's MCAP, or a Foxglove export of ours)."""
        kind = self.config.get("kind", "")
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
        allow_torn: return what a log without its footer holds (every complete chunk)
            instead of raising.

    Raises:
        LogError: see the module docstring.
    """
    name = os.fspath(path)
    log = RecordedLog(path=name)
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    try:
        with open(name, "rb") as f:
            for record in StreamReader(f, skip_magic=False, validate_crcs=True).records:
                _take(log, record, schemas, topics)
    except FileNotFoundError:
        raise LogError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{name}: is a folder, not an MCAP log") from None
    except OSError as exc:
        raise LogError(f"{name}: cannot read: {exc.strerror or exc}") from None
    except LogError:
        raise
    except Exception as exc:  # McapError, EndOfFile, struct and zstd errors on a torn file
        if not log.profile and not log.messages and not log.channels:
            if not Path(name).stat().st_size:
                raise LogError(f"{name}: empty file, not an MCAP log") from None
            if isinstance(exc, McapError) and "magic" in str(exc).lower():
                raise LogError(f"{name}: not an MCAP file (bad magic bytes)") from None
        if not allow_torn:
            what = " ".join(str(exc).split()) or type(exc).__name__
            raise LogError(
                f"{name}: truncated or garbled after {len(log.messages)} messages ({what}); "
                f"`rlslam-replay repair {name} FIXED.mcap` keeps every complete chunk"
            ) from None
    if not log.complete and not allow_torn:
        raise LogError(
            f"{name}: truncated after {len(log.messages)} messages (no footer: a killed "
            f"recorder?); `rlslam-replay repair {name} FIXED.mcap` keeps every complete chunk"
        )
    return log


def _take(
    log: RecordedLog, record: object, schemas: dict[int, Schema], topics: dict[int, str]
) -> None:
    """Add one record to `log`."""
    if isinstance(record, Message):
        topic = topics.get(record.channel_id)
        if topic is None:
            raise LogError(f"{log.path}: message on channel {record.channel_id}, never declared")
        log.messages.append(LogMessage(topic, record.log_time, record.publish_time, record.data))
    elif isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        if record.topic in log.channels or record.id in topics:
            return  # a repeated declaration (e.g. in a chunk and in the summary)
        schema = schemas.get(record.schema_id)
        if record.schema_id and schema is None:
            raise LogError(
                f"{log.path}: channel {record.topic} names undeclared schema {record.schema_id}"
            )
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
    elif isinstance(record, DataEnd):
        pass
    elif isinstance(record, Footer):
        log.complete = True
    elif type(record).__name__ == "Header":
        log.profile = getattr(record, "profile", "")
