"""Walking the records of an MCAP file by their framing, past torn and garbled parts.

An MCAP file is 8 magic bytes, then records, each framed as an opcode byte, a uint64
(little-endian) content length and the content, then the magic again. A chunk record
is self-contained: a header (message time span, uncompressed size, CRC-32 of the
uncompressed records, compression), then the compressed schema, channel and message
records; the writer follows each chunk with its message-index records.

`walk` follows that framing from the header to the footer and checks every record: it
must fit in the file, have a known opcode and parse, and a chunk must decompress to
its stated size and match its CRC. Where a record fails it notes a `Damage` and goes on
after it: past a chunk whose own length fields agree (only its contents are garbled),
else at the next offset where a record validates on its own (a chunk whose CRC checks
out, a message index or summary record whose length fields agree, the data end, the
footer), so a garbled chunk costs that chunk and nothing after it. The scan tries only
offsets whose length field fits in the file; no length read from the file is trusted
to size a read or an allocation beyond the file's end (a chunk's uncompressed size must
agree with its zstd frame header before anything is decompressed).
"""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from io import BytesIO
from typing import NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 4 * 2**30
"""The largest uncompressed chunk [bytes] a walk decompresses (the mcap library's limit)."""

_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end time, uncompressed size, CRC, name length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_INDEX_HEAD = struct.Struct("<HI")  # channel id, byte length of the (time, offset) pairs
_FOOTER_BYTES = 20
# opcodes a scan may resynchronise on: not a message (any 22 bytes parse as one), not a header
_RESYNC_OPCODES = rb"[\x02-\x04\x06-\x0f]"

_Parser = Callable[[ReadDataStream, int], McapRecord]
_PARSERS: dict[int, _Parser] = {
    Opcode.ATTACHMENT: lambda s, n: Attachment.read(s),
    Opcode.ATTACHMENT_INDEX: lambda s, n: AttachmentIndex.read(s),
    Opcode.CHANNEL: lambda s, n: Channel.read(s),
    Opcode.CHUNK_INDEX: lambda s, n: ChunkIndex.read(s),
    Opcode.DATA_END: lambda s, n: DataEnd.read(s),
    Opcode.FOOTER: lambda s, n: Footer.read(s),
    Opcode.HEADER: lambda s, n: Header.read(s),
    Opcode.MESSAGE_INDEX: lambda s, n: MessageIndex.read(s),
    Opcode.METADATA: lambda s, n: Metadata.read(s),
    Opcode.METADATA_INDEX: lambda s, n: MetadataIndex.read(s),
    Opcode.SCHEMA: lambda s, n: Schema.read(s),
    Opcode.STATISTICS: lambda s, n: Statistics.read(s),
    Opcode.SUMMARY_OFFSET: lambda s, n: SummaryOffset.read(s),
}


class NotMcap(ValueError):
    """The file does not start with the MCAP magic bytes."""


@dataclass
class Damage:
    """A byte range of the file that held no usable record, and what it cost.

    Attributes:
        start, end: the range [start, end) [bytes from the file's start].
        reason: what the walk found at `start`, e.g. "a chunk whose CRC does not match".
        cut: the record at `start` ran past the end of the file (truncated, or a
            garbage length field).
        chunks: chunks lost in the range (`chunks_exact`: the count is exact, else a
            lower bound).
        messages: messages those chunks held, by their message indexes
            (`messages_exact`: exact, else a lower bound).
        metadata: the names of the metadata records lost in the range (the run's
            config among them), by the summary's metadata indexes (a torn log has
            none: empty).
    """

    start: int
    end: int
    reason: str
    cut: bool = False
    chunks: int = 0
    messages: int = 0
    chunks_exact: bool = False
    messages_exact: bool = False
    metadata: list[str] = field(default_factory=list)


@dataclass
class Walk:
    """What `walk` found.

    Attributes:
        records: every usable record in file order, a chunk's schema, channel and
            message records in place of the chunk.
        damages: the ranges skipped, in file order (empty for an intact file).
        chunks: chunks kept.
        complete: the file ends with its footer and magic.
        data_crc_ok: False when the data section's CRC does not match although no
            damage was found (a record outside the chunks, e.g. metadata, changed).
        data_end: the offset of the data end record (0: none was read).
    """

    records: list[McapRecord] = field(default_factory=list)
    damages: list[Damage] = field(default_factory=list)
    chunks: int = 0
    complete: bool = False
    data_crc_ok: bool = True
    data_end: int = 0


class _Bad(Exception):
    """No valid record at an offset: why, whether it ran past the end, where to go on."""

    def __init__(self, reason: str, *, cut: bool = False, resume: int | None = None) -> None:
        super().__init__(reason)
        self.reason, self.cut, self.resume = reason, cut, resume


class _Chunk(NamedTuple):
    records: list[McapRecord]


class _Stream(ReadDataStream):
    """A record's content, read in place: a read copies only what it returns and never
    goes past the content's end (a garbage length inside a record costs nothing)."""

    def __init__(self, content: memoryview) -> None:
        super().__init__(BytesIO())
        self._content = content

    def read(self, length: int) -> bytes:
        start = self._count
        if start + length > len(self._content):
            raise _Bad("cut short")
        self._count = start + length
        return bytes(self._content[start : start + length])


def _name(opcode: int) -> str:
    return Opcode(opcode).name.lower().replace("_", " ")


def _parse(opcode: int, content: memoryview, *, exact: bool) -> McapRecord:
    """One record of `content`; `exact`: it must use every byte (no padding)."""
    stream = _Stream(content)
    try:
        record = _PARSERS[opcode](stream, len(content))
    except (_Bad, EndOfFile, UnicodeDecodeError, struct.error, ValueError):
        raise _Bad(f"an unparsable {_name(opcode)} record") from None
    if exact and stream.count != len(content):
        raise _Bad(f"a {_name(opcode)} record longer than its fields")
    return record


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    """A chunk's records: `data` decompressed to exactly `size` bytes, or _Bad."""
    if size > MAX_CHUNK_BYTES:
        raise _Bad(f"a chunk claiming {size} uncompressed bytes")
    try:
        if compression == "":
            out = bytes(data)
        elif compression == "zstd":
            declared = zstandard.frame_content_size(data)
            if declared not in (-1, size):  # -1: the frame does not say
                raise _Bad("a chunk whose zstd frame disagrees with its size")
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame  # the mcap library's optional dependency

            out = lz4.frame.decompress(bytes(data))
        else:
            raise _Bad(f"a chunk with unknown compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError):  # lz4 raises RuntimeError
        raise _Bad(f"a chunk that does not decompress ({compression})") from None
    if len(out) != size:
        raise _Bad("a chunk whose records are not its stated size")
    return out


def _message(data: bytes | memoryview, start: int, end: int) -> Message:
    """The message record whose content is data[start:end] (at least its fixed fields)."""
    channel, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, start)
    payload = bytes(data[start + _MESSAGE_HEAD.size : end])
    return Message(channel_id=channel, log_time=log_time, data=payload,
                   publish_time=publish_time, sequence=sequence)  # fmt: skip


def _chunk_records(data: bytes, checked: bool) -> list[McapRecord]:
    """The schema, channel and message records of a chunk's uncompressed `data`."""
    records: list[McapRecord] = []
    p, size = 0, len(data)
    while p < size:
        if p + _HEAD.size > size:
            raise _Bad("a chunk whose records do not parse")
        opcode, length = _HEAD.unpack_from(data, p)
        start, end = p + _HEAD.size, p + _HEAD.size + length
        if end > size:
            raise _Bad("a chunk whose records do not parse")
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEAD.size:
                raise _Bad("a chunk holding an unparsable message")
            records.append(_message(data, start, end))
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            records.append(_parse(opcode, memoryview(data)[start:end], exact=False))
        elif not checked:  # with a CRC the chunk is as written: skip what we do not read
            raise _Bad("a chunk without CRC holding an unknown record")
        p = end
    return records


def _chunk(data: memoryview, start: int, end: int) -> _Chunk:
    """The chunk whose content is data[start:end]."""
    if end - start < _CHUNK_HEAD.size + 8:
        raise _Bad("a chunk too short for its header")
    _, _, size, crc, name_length = _CHUNK_HEAD.unpack_from(data, start)
    at = start + _CHUNK_HEAD.size
    if name_length > 16 or at + name_length + 8 > end:
        raise _Bad("a chunk whose header does not parse")
    compression = bytes(data[at : at + name_length]).decode("utf-8", "replace")
    (compressed,) = struct.unpack_from("<Q", data, at + name_length)
    body = at + name_length + 8
    if body + compressed != end:
        raise _Bad("a chunk whose length fields disagree")
    # the framing holds: whatever is wrong inside, the next record starts at `end`
    try:
        records = _decompress(compression, data[body:end], size)
        if crc and zlib.crc32(records) != crc:
            raise _Bad("a chunk whose CRC does not match")
        return _Chunk(_chunk_records(records, checked=crc != 0))
    except _Bad as bad:
        raise _Bad(bad.reason, resume=end) from None


def _record_at(data: memoryview, p: int, *, scanning: bool) -> tuple[McapRecord | _Chunk, int]:
    """The record at offset `p` and the offset after it, or _Bad.

    `scanning`: `p` is a guess (resynchronising), so the record must prove itself:
    no padding, fixed-size records of their size, a footer right before the file's
    closing magic, no message or header records.
    """
    size = len(data)
    if p + _HEAD.size > size:
        raise _Bad(f"{size - p} bytes too short for a record", cut=True)
    opcode, length = _HEAD.unpack_from(data, p)
    start, end = p + _HEAD.size, p + _HEAD.size + length
    if end > size:
        raise _Bad(f"a record of {length} bytes that runs past the end of the file", cut=True)
    if opcode == Opcode.CHUNK:
        return _chunk(data, start, end), end
    if opcode == Opcode.MESSAGE and not scanning:
        if length < _MESSAGE_HEAD.size:
            raise _Bad("an unparsable message record")
        return _message(data, start, end), end
    if opcode not in _PARSERS or (scanning and opcode == Opcode.HEADER):
        raise _Bad(f"a record with unknown opcode 0x{opcode:02x}")
    if scanning:
        if opcode == Opcode.MESSAGE_INDEX:
            if length < _INDEX_HEAD.size:
                raise _Bad("a short message index")
            _, pairs = _INDEX_HEAD.unpack_from(data, start)
            if pairs % 16 or _INDEX_HEAD.size + pairs != length:
                raise _Bad("a message index whose length fields disagree")
        fixed = {Opcode.DATA_END: 4, Opcode.FOOTER: _FOOTER_BYTES, Opcode.SUMMARY_OFFSET: 17}
        if opcode in fixed and length != fixed[opcode]:
            raise _Bad(f"a {_name(opcode)} record of the wrong size")
        if opcode == Opcode.FOOTER and not _closes(data, end):
            raise _Bad("a footer that is not at the end of the file")
    return _parse(opcode, data[start:end], exact=scanning), end


def _closes(data: memoryview, p: int) -> bool:
    """The file ends at `p` with the closing magic."""
    return len(data) == p + len(MAGIC) and bytes(data[p:]) == MAGIC


def _resync(data: memoryview, p: int) -> tuple[int, tuple[McapRecord | _Chunk, int] | None]:
    """The first offset from `p` on where a record validates, and that record.

    Returns (len(data), None) when there is none. Only offsets with a resync opcode
    and a length field whose high bytes are zero (a length that could fit in the file)
    are tried.
    """
    size = len(data)
    low = max(1, (size.bit_length() + 7) // 8)  # bytes a length within the file can use
    candidate = re.compile(_RESYNC_OPCODES + b"[\\x00-\\xff]{%d}\\x00{%d}" % (low, 8 - low))
    while (match := candidate.search(data, p)) is not None:
        q = match.start()
        try:
            return q, _record_at(data, q, scanning=True)
        except _Bad:
            p = q + 1
    return size, None


def walk(data: memoryview, *, stop_at_damage: bool = False) -> Walk:
    """Every usable record of the MCAP file `data`, and the damaged ranges in between.

    Args:
        data: the whole file (a memory-mapped file or bytes, as a memoryview).
        stop_at_damage: stop at the first damage (noted with `end == start`), for a
            reader that refuses damaged files and needs only where the damage starts.

    Raises:
        NotMcap: `data` does not start with the MCAP magic.
    """
    size = len(data)
    if bytes(data[: len(MAGIC)]) != MAGIC:
        raise NotMcap("bad magic bytes")
    out = Walk()
    kept: set[int] = set()  # offsets of the chunks and metadata records kept
    metadata_indexes: list[MetadataIndex] = []
    index_counts: dict[int, int] = {}  # offset of a message index -> messages it lists
    chunk_indexes: list[ChunkIndex] = []
    statistics: Statistics | None = None
    lost: Damage | None = None  # the damage since the last intact chunk, owner of indexes
    found: tuple[McapRecord | _Chunk, int] | None = None  # what a resync already parsed
    p = len(MAGIC)
    while p < size:
        try:
            record, end = found or _record_at(data, p, scanning=False)
        except _Bad as bad:
            framed = bad.resume is not None
            damage = Damage(p, p, bad.reason, bad.cut, int(data[p] == Opcode.CHUNK), 0,
                            framed, framed)  # fmt: skip
            if stop_at_damage:
                out.damages.append(damage)
                return out
            p, found = (bad.resume, None) if bad.resume is not None else _resync(data, p + 1)
            damage.end = p
            previous = out.damages[-1] if out.damages else None
            if previous is not None and previous.end == damage.start:  # one range
                previous.end, previous.chunks = damage.end, previous.chunks + damage.chunks
                previous.chunks_exact = previous.messages_exact = False
                lost = previous
            else:
                out.damages.append(damage)
                lost = damage
            continue
        found = None
        if isinstance(record, _Chunk):
            out.records.extend(record.records)
            out.chunks += 1
            kept.add(p)
            lost = None
        elif isinstance(record, MessageIndex):
            index_counts[p] = len(record.records)
            if lost is not None and lost.chunks:  # the indexes of the chunk just lost
                lost.messages += len(record.records)
        elif isinstance(record, ChunkIndex):
            chunk_indexes.append(record)
        elif isinstance(record, MetadataIndex):
            metadata_indexes.append(record)
            out.records.append(record)
        elif isinstance(record, DataEnd):
            out.data_end, crc = p, record.data_section_crc
            if crc and not out.damages and zlib.crc32(data[:p]) != crc:
                out.data_crc_ok = False
        elif isinstance(record, Footer):
            out.records.append(record)
            out.complete = _closes(data, end)
            if not out.complete:
                out.damages.append(Damage(end, size, "no closing magic after the footer"))
            break
        else:
            if isinstance(record, Statistics):
                statistics = record
            elif isinstance(record, Metadata):
                kept.add(p)
            out.records.append(record)
        p = end
    if chunk_indexes and (statistics is None or statistics.chunk_count == len(chunk_indexes)):
        _count_from_summary(out.damages, chunk_indexes, kept, index_counts)
    for meta in metadata_indexes:
        where = _damage_at(out.damages, meta.offset)
        if where is not None and meta.offset not in kept:
            where.metadata.append(meta.name)
    return out


def _damage_at(damages: list[Damage], offset: int) -> Damage | None:
    """The damaged range that holds byte `offset`, if any."""
    return next((d for d in damages if d.start <= offset < d.end), None)


def _count_from_summary(
    damages: list[Damage], chunk_indexes: list[ChunkIndex], kept: set[int],
    index_counts: dict[int, int],
) -> None:  # fmt: skip
    """Exact losses from the summary's chunk indexes: where each chunk was, which indexes."""
    for damage in damages:
        damage.chunks, damage.messages = 0, 0
        damage.chunks_exact = damage.messages_exact = True
    for index in chunk_indexes:
        if index.chunk_start_offset in kept:
            continue
        where = _damage_at(damages, index.chunk_start_offset)
        if where is None:
            continue
        where.chunks += 1
        counts = [index_counts.get(o) for o in index.message_index_offsets.values()]
        where.messages += sum(n for n in counts if n is not None)
        where.messages_exact = where.messages_exact and None not in counts
