"""What a log holds, as text that diffs well, and the repair of a torn log.

`describe` lists the channels (schema, version, message count and a hash of the
payloads), the log-time span and the run's config, one fact per line and nothing
that depends on when the run was made: the diff of two recordings' descriptions
shows exactly which outputs changed. `repair` rewrites every complete chunk of a
torn log (a killed recorder) as a valid, indexed MCAP file.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from rlslam.adapters.files import write_atomic
from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.reader import RecordedLog, read_log


def describe(log: RecordedLog) -> list[str]:
    """Lines that describe `log` (see the module docstring)."""
    counts = log.counts()
    hashes = {topic: hashlib.sha256() for topic in log.channels}
    for message in log.messages:
        hashes[message.topic].update(message.data)
    times = [m.log_time_ns for m in log.messages]
    span = (max(times) - min(times)) / 1e9 if times else 0.0
    lines = [
        f"file: {Path(log.path).name}",
        f"status: {'complete' if log.complete else 'torn (no footer)'}",
        f"profile: {log.profile or '-'}",
        f"messages: {len(log.messages)}",
        f"duration: {span:.3f} s (log time)",
        "channels (topic, schema, version, messages, sha256 of payloads):",
    ]
    for topic, channel in sorted(log.channels.items()):
        version = "-" if channel.version is None else str(channel.version)
        digest = hashes[topic].hexdigest()[:16]
        lines.append(
            f"  {topic:<22} {channel.schema:<22} v{version:<3} {counts[topic]:>7}  {digest}"
        )
    for name, record in sorted(log.metadata.items()):
        lines.append(f"metadata {name}:")
        lines.extend(f"  {key} = {value}" for key, value in sorted(record.items()))
    return lines


def repair(source: str | os.PathLike[str], target: Path) -> RecordedLog:
    """Write every complete chunk of `source` (torn or whole) to `target` as a valid MCAP.

    Returns the log as read (what the new file holds). The target appears whole or
    not at all.

    Raises:
        LogError: `source` is not an MCAP file at all.
    """
    log = read_log(source, allow_torn=True)
    buffer = io.BytesIO()
    writer = Writer(buffer, compression=CompressionType.ZSTD)
    writer.start(profile=log.profile or ch.PROFILE, library="rlslam repair")
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    channel_ids: dict[str, int] = {}
    for topic, channel in log.channels.items():
        key = (channel.schema, channel.schema_encoding, channel.schema_data)
        if channel.schema and key not in schema_ids:
            schema_ids[key] = writer.register_schema(
                name=channel.schema, encoding=channel.schema_encoding, data=channel.schema_data
            )
        metadata = {} if channel.version is None else {ch.VERSION_KEY: str(channel.version)}
        channel_ids[topic] = writer.register_channel(
            topic=topic, message_encoding=channel.encoding,
            schema_id=schema_ids.get(key, 0), metadata=metadata,
        )  # fmt: skip
    for name, record in log.metadata.items():
        writer.add_metadata(name, record)
    for sequence, message in enumerate(log.messages):
        writer.add_message(
            channel_ids[message.topic], log_time=message.log_time_ns, data=message.data,
            publish_time=message.publish_time_ns, sequence=sequence,
        )  # fmt: skip
    writer.finish()
    write_atomic(target, buffer.getvalue())
    return log
