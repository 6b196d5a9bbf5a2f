"""What a log holds, as text that diffs well, and the repair of a torn log.

`describe` lists the channels (schema, version, message count and a hash of the
payloads), the log-time span and the run's config, one fact per line and nothing
that depends on when the run was made: the diff of two recordings' descriptions
shows exactly which outputs changed. `repair` rewrites every intact chunk of a torn
log (a killed recorder) or a damaged one (a garbled chunk: bad CRC, unparsable
records, a garbage length) as a valid, indexed MCAP file, messages in log-time order,
and `repair_report` says what was dropped: each damaged byte range with the chunks
and messages it cost, and the messages whose channel's definition was lost with it.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from rlslam.adapters.files import write_atomic
from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.framing import Damage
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
    """Write every intact chunk of `source` (whole, torn or damaged) to `target` as a
    valid MCAP, messages in log-time order (stable: ties keep file order).

    Returns the log as read, its messages as written: what the new file holds, with
    `damages` and `orphans` saying what was dropped (see `repair_report`). `source`
    is only read; the target appears whole or not at all.

    Raises:
        LogError: `source` is not an MCAP file at all.
    """
    log = read_log(source, allow_torn=True)
    log.messages.sort(key=lambda m: m.log_time_ns)
    buffer = io.BytesIO()
    writer = Writer(buffer, compression=CompressionType.ZSTD, enable_data_crcs=True)  # as recorded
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


def repair_report(log: RecordedLog) -> list[str]:
    """What `repair` dropped from `log`, one line per damaged range or lost channel."""
    lines = []
    for d in log.damages:
        lines.append(
            f"{log.path}: dropped bytes {d.start}-{d.end} ({d.end - d.start} bytes): "
            f"{d.reason}; lost {_losses(d)}"
        )
    for topic, count in sorted(log.orphans.items()):
        lines.append(
            f"{log.path}: dropped {count} messages on {topic}: the definition of its "
            "channel or schema lay in a dropped range"
        )
    if log.damages and log.lost_config:
        lines.append(
            f"{log.path}: the run's config (metadata {ch.CONFIG_METADATA!r}) lay in a dropped "
            "range: the new file has none, so `rlslam-replay replay` cannot replay it"
        )
    if not log.data_crc_ok:
        lines.append(
            f"{log.path}: the data section's CRC does not match though every chunk's does: "
            "a record outside the chunks (e.g. the config metadata) may be garbled; kept as read"
        )
    return lines


def _losses(damage: Damage) -> str:
    """'1 chunk, 200 messages', 'at least 1 chunk, an unknown number of messages', ..."""
    n = damage.chunks
    if damage.metadata:
        names = ", ".join(repr(name) for name in damage.metadata)
        records = f"metadata record{'s' if len(damage.metadata) > 1 else ''} {names}"
        if not n and damage.chunks_exact:
            return f"no chunk, but the {records}"
        return f"{_chunk_losses(damage)}, and the {records}"
    if not n and damage.chunks_exact:
        return "no chunk (only index records, which the new file rebuilds)"
    return _chunk_losses(damage)


def _chunk_losses(damage: Damage) -> str:
    """What `damage` cost in chunks and messages."""
    n, m = damage.chunks, damage.messages
    if not n:
        return "no chunk start seen in it"
    chunks = f"{'' if damage.chunks_exact else 'at least '}{n} chunk{'s' if n > 1 else ''}"
    if damage.messages_exact:
        return f"{chunks}, {m} message{'s' if m != 1 else ''}"
    return f"{chunks}, " + (f"at least {m} messages" if m else "an unknown number of messages")
