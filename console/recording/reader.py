"""The tolerant reader (DESIGN.md §13): never raises on damage, never holds the file.

``open_reader`` walks the records itself, reading each with ``pread`` (a file is never
read whole into memory: a chunk at a time, ≈1 MiB), checks every chunk's CRC, the
``teleop.*`` metadata checksums, attachment CRCs, the data-section CRC and the summary
CRC, compares the chunks and message counts with the summary's chunk index and
statistics (a chunk cut out of the file is named), resynchronises after damage, and lists
what it found in ``Recording.damage``. Bytes after the footer are damage too: a second
recording appended to the first is named with its offset (it is not read: split the file
to read it, docs/decisions.md).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import struct
import zlib
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from typing import Any

import numpy as np

from console.errors import RecordingError
from console.files import open_regular
from console.recording.schema import (
    _INPUT_SET,
    _TOPIC_IDS,
    CHANNELS,
    CHANNELS_RECORD,
    CRC_KEY,
    END_RECORD,
    SESSION_RECORD,
    _check_crc,
)
from console.types import GestureReading, ModeEvent, Sample

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x06, 0x09, 0x0C, 0x0F
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS = 0x07, 0x08, 0x0B
_PARSED = frozenset({_OP_FOOTER, _OP_CHUNK, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END,
                     _OP_CHUNK_INDEX, _OP_STATISTICS})
_KNOWN_OPS = frozenset(range(0x01, 0x10))
_U64 = struct.Struct("<Q")
_MAX_UNCOMPRESSED = 1 << 30
_KEEP_UNCOMPRESSED = 8 << 20
"""Uncompressed chunks kept in memory for ``messages`` (bytes in all); the others are read
and decompressed again on demand."""
_BLOCK = 1 << 20
"""Bytes read at a time when the reader scans (resynchronising, the data-section CRC)."""
_RESYNC = re.compile(bytes([_OP_CHUNK, _OP_METADATA, _OP_DATA_END, _OP_ATTACHMENT]).join(
    [b"[", b"]"]))


class _Bytes:
    """Random access to a recording's bytes: an open regular file (``pread``) or bytes."""

    def __init__(self, fd: int | None, data: bytes = b"") -> None:
        self.fd = fd
        self.data = data
        self.size = os.fstat(fd).st_size if fd is not None else len(data)

    def read(self, pos: int, n: int) -> bytes:
        """Up to ``n`` bytes at ``pos`` (fewer at the end)."""
        if self.fd is None:
            return self.data[pos:pos + n]
        return os.pread(self.fd, max(0, min(n, self.size - pos)), pos)

    def find_record(self, start: int) -> Iterator[int]:
        """Offsets > ``start`` holding an opcode a resynchronisation may stop at."""
        pos = start + 1
        while pos < self.size:
            block = self.read(pos, _BLOCK)
            for m in _RESYNC.finditer(block):
                yield pos + m.start()
            pos += len(block)

    def crc(self, end: int) -> int:
        """CRC-32 of bytes [0, end)."""
        crc, pos = 0, 0
        while pos < end:
            block = self.read(pos, min(_BLOCK, end - pos))
            if not block:
                break
            crc = zlib.crc32(block, crc)
            pos += len(block)
        return crc


@dataclass
class Message:
    """One decoded message: topic, log time (ns) and the JSON payload."""

    topic: str
    log_time_ns: int
    payload: dict


@dataclass
class Recording:
    """What could be read from one recording.

    Attributes:
        path: the file (or ``"<bytes>"``). size: bytes.
        session: the ``teleop.session`` record ({} when unreadable).
        end: the ``teleop.end`` record ({} when the file was not closed).
        metadata: every metadata record by name.
        attachments: name -> (media type, bytes), CRC-checked.
        channels: channel id -> (topic, schema name).
        counts: messages per topic in readable chunks.
        t_start_ns, t_end_ns: log-time range of readable messages (0 when none).
        damage: one line per problem (empty for a clean, complete file).
        closed: the file has its footer (it was finished).
        complete: closed, the writer said complete, and nothing is damaged.
        is_mcap: False when the leading magic is missing and no record could be read.
    """

    path: str
    size: int = 0
    session: dict[str, str] = field(default_factory=dict)
    end: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    t_start_ns: int = 0
    t_end_ns: int = 0
    damage: list[str] = field(default_factory=list)
    closed: bool = False
    complete: bool = False
    is_mcap: bool = True
    _data: bytes = field(default=b"", repr=False)
    """The bytes given to ``open_reader`` (empty when it read a file: ``path``)."""
    _chunks: list[tuple[int, int, bytes | None]] = field(default_factory=list, repr=False)
    """(start, end, uncompressed or None) of every readable chunk record's body: chunks
    are kept uncompressed up to ``_KEEP_UNCOMPRESSED`` bytes in all."""

    @property
    def duration_s(self) -> float:
        """Span of the readable messages (s)."""
        return (self.t_end_ns - self.t_start_ns) / 1e9 if self.t_end_ns else 0.0

    def messages(self, topics: Any = None) -> Iterator[Message]:
        """Decoded messages of the readable chunks, in file order (optionally by topic)."""
        want = None if topics is None else set(topics)
        ids = {cid: t for cid, (t, _) in self.channels.items() if want is None or t in want}
        for raw in self._chunk_bodies():
            for cid, log_time, data in _chunk_messages(raw):
                topic = ids.get(cid)
                if topic is None:
                    continue
                try:
                    payload = json.loads(data)
                except ValueError:
                    continue
                if isinstance(payload, dict):
                    yield Message(topic, log_time, payload)

    def log_times(self, topic: str) -> list[int]:
        """Log times (ns) of one topic's messages in the readable chunks, in file order,
        without decoding them (e.g. ``/command/raw``: one per engine tick)."""
        ids = {cid for cid, (t, _) in self.channels.items() if t == topic}
        return [t for raw in self._chunk_bodies() for cid, t, _ in _chunk_messages(raw)
                if cid in ids]

    def _chunk_bodies(self) -> Iterator[bytes]:
        """The uncompressed records of each readable chunk, in file order."""
        src: _Bytes | None = None
        try:
            for start, end, kept in self._chunks:
                raw = kept
                if raw is None:  # read and decompressed again on demand (large files)
                    if src is None:
                        src = _open(self.path) if not self._data else _Bytes(None, self._data)
                    try:
                        _, raw = _parse_chunk(src.read(start, end - start))
                    except Exception:  # noqa: BLE001 - checked at open; the bytes are ours
                        continue
                yield raw
        finally:
            if src is not None and src.fd is not None:
                os.close(src.fd)

    def samples(self, role: str | None = None) -> list[tuple[int, Sample]]:
        """Recorded input samples as (engine tick time ns, ``Sample``), in file order.

        The tick at which the engine received a sample is the log time of the next
        ``/command/raw`` message (the engine logs inputs first, then the tick's commands);
        without one (end of file) the sample's own log time is used.
        """
        out: list[tuple[int, Sample]] = []
        pending: list[tuple[int, Sample]] = []
        for m in self.messages(_INPUT_SET | {"/command/raw"}):
            if m.topic == "/command/raw":
                out.extend((max(m.log_time_ns, lt), s) for lt, s in pending)
                pending = []
                continue
            try:
                s = sample_from_json(m.payload)
            except (KeyError, TypeError, ValueError):
                continue
            if role is None or s.source == role:
                pending.append((m.log_time_ns, s))
        out.extend(pending)
        return out

    def feedback(self) -> dict[str, list[tuple[int, list[float]]]]:
        """Each feedback sink's output by role: (log time ns, [Hz x, y, z in B]) in file
        order. A message without ``sink`` is the first sink's (``console.engine.sinks``)."""
        first = self.session.get("feedback", "").split(",")[0].partition("=")[0]
        if not first:  # recordings before the feedback metadata
            with contextlib.suppress(ValueError, TypeError, AttributeError):
                first = next(iter(json.loads(self.session.get("effective_profile", "{}"))
                                  .get("feedback", {})), "")
        out: dict[str, list[tuple[int, Any]]] = {}
        for m in self.messages(["/feedback/vibration"]):
            role = m.payload.get("sink") or first or "feedback"
            out.setdefault(str(role), []).append((m.log_time_ns, m.payload.get("vibration_hz")))
        return out

    def results(self) -> list[dict]:
        """The ``/trial/result`` payloads in order."""
        return [m.payload for m in self.messages(["/trial/result"])]

    def summary(self) -> dict:
        """JSON-ready overview: status, damage, counts, time span, metadata keys."""
        return {
            "path": self.path, "size": self.size, "is_mcap": self.is_mcap,
            "closed": self.closed, "complete": self.complete, "damage": list(self.damage),
            "messages": dict(self.counts), "duration_s": round(self.duration_s, 6),
            "session": {k: v for k, v in self.session.items()
                        if k not in ("profile", "profile_text", "effective_profile")},
            "attachments": sorted(self.attachments),
        }


def _chunk_messages(raw: bytes) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, data) of the messages in an uncompressed chunk."""
    pos, n = 0, len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        (length,) = _U64.unpack_from(raw, pos + 1)
        body = pos + 9
        if body + length > n:
            return
        if op == _OP_MESSAGE and length >= 22:
            cid = raw[body] | (raw[body + 1] << 8)
            (log_time,) = _U64.unpack_from(raw, body + 6)
            yield cid, log_time, raw[body + 22: body + length]
        pos = body + length


def _chunk_records(raw: bytes) -> Iterator[tuple[int, bytes]]:
    pos, n = 0, len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        (length,) = _U64.unpack_from(raw, pos + 1)
        if pos + 9 + length > n:
            return
        yield op, raw[pos + 9: pos + 9 + length]
        pos += 9 + length


def _stream(body: bytes) -> Any:
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(BytesIO(body))


def _decompress(chunk: Any) -> bytes:
    if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
        raise ValueError(f"implausible uncompressed size {chunk.uncompressed_size}")
    if chunk.compression == "zstd":
        import zstandard

        raw = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        raw = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        raw = chunk.data
    else:
        raise ValueError(f"unknown compression {chunk.compression[:20]!r}")
    if len(raw) != chunk.uncompressed_size:
        raise ValueError("uncompressed size mismatch")
    if chunk.uncompressed_crc == 0:
        raise ValueError("chunk has no CRC")
    if zlib.crc32(raw) != chunk.uncompressed_crc:
        raise ValueError("CRC mismatch")
    return raw


def _parse_chunk(body: bytes) -> tuple[Any, bytes]:
    from mcap.records import Chunk

    chunk = Chunk.read(_stream(body))
    return chunk, _decompress(chunk)


def open_reader(source: str | os.PathLike | bytes) -> Recording:
    """Read a recording, tolerating truncation and corruption (never raises on damage).

    Args:
        source: a path (of a regular file) or the file's bytes.

    Returns:
        A ``Recording`` whose ``damage`` lists every problem found.

    Raises:
        RecordingError: the file cannot be opened at all (missing, unreadable, a symbolic
            link loop, not a regular file: a FIFO is refused, not waited on).
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        rec = Recording(path="<bytes>", size=len(data), _data=data)
        _scan(rec, _Bytes(None, data))
        return rec
    src = _open(str(source))
    try:
        rec = Recording(path=str(source), size=src.size)
        _scan(rec, src)
    finally:
        os.close(src.fd)  # type: ignore[arg-type]
    return rec


def _open(name: str) -> _Bytes:
    """Open a recording for reading; one clear error when it is not a readable file."""
    try:
        fd, kind = open_regular(name)
    except OSError as e:
        raise RecordingError(f"cannot read recording {name}: {e.strerror}") from None
    if kind:
        raise RecordingError(f"cannot read recording {name}: not a regular file ({kind})")
    return _Bytes(fd)


def _scan(rec: Recording, src: _Bytes) -> None:  # noqa: C901 - one linear walk
    from mcap.records import Attachment, Channel, ChunkIndex, Footer, Metadata, Statistics

    n = src.size
    dmg = rec.damage
    head = src.read(0, 8)
    if n < len(MAGIC) or head != MAGIC:
        if n == 0:
            dmg.append("empty file: not an MCAP recording")
            rec.is_mcap = False
            return
        dmg.append("bytes 0-7: leading MCAP magic damaged or missing")
    chunk_channels: dict[int, tuple[str, int]] = {}
    schemas: dict[int, str] = {}
    counts: dict[int, int] = {}
    seen: Counter = Counter()     # (first, last log time) of each chunk found
    indexed: Counter = Counter()  # ... of each chunk the summary lists
    stats: Any = None
    t0 = t1 = 0
    pos = 8
    footer_at = -1
    any_record = False
    kept_bytes = 0

    def resync(start: int) -> int:
        """Next offset > start where a checked chunk / teleop metadata / footer begins."""
        for j in src.find_record(start):
            if j + 9 > n:
                return -1
            if _valid_record_at(src, j):
                return j
        return -1

    while pos < n:
        if footer_at >= 0:
            break
        if pos + 9 > n:
            dmg.append(f"byte {pos}: file ends inside a record header (truncated)")
            break
        hdr = src.read(pos, 9)
        op = hdr[0]
        (length,) = _U64.unpack_from(hdr, 1)
        if op == _OP_CHUNK:
            own = _chunk_length(src, pos)
            if own is not None and own != length:
                dmg.append(f"byte {pos}: chunk length field damaged (says {length} bytes, "
                           f"the chunk's fields {own}): read by its fields")
                length = own
        end = pos + 9 + length
        if op not in _KNOWN_OPS or end > n:
            nxt = resync(pos)
            if nxt == -1:
                if op in _KNOWN_OPS and end > n:
                    kind = {_OP_CHUNK: "a chunk", _OP_METADATA: "a metadata record",
                            _OP_ATTACHMENT: "an attachment"}.get(op, "a record")
                    dmg.append(f"byte {pos}: file ends inside {kind} "
                               f"({n - pos} of {9 + length} bytes present): truncated")
                else:
                    dmg.append(f"bytes {pos}-{n - 1}: unreadable ({n - pos} bytes skipped)")
                break
            dmg.append(f"bytes {pos}-{nxt - 1}: unreadable ({nxt - pos} bytes skipped)")
            pos = nxt
            continue
        # (the bodies of records it does not look into, e.g. message indexes, stay unread)
        body = src.read(pos + 9, length) if op in _PARSED else b""
        try:
            _check_length(src, pos, op, length)
            if op == _OP_HEADER:
                any_record = True
            elif op == _OP_CHUNK:
                if len(body) >= 16:
                    seen[struct.unpack_from("<QQ", body)] += 1
                chunk, raw = _parse_chunk(body)
                any_record = True
                for rop, rbody in _chunk_records(raw):
                    if rop == _OP_SCHEMA:
                        st = _stream(rbody)
                        sid = st.read2()
                        schemas[sid] = st.read_prefixed_string()
                    elif rop == _OP_CHANNEL:
                        ch = Channel.read(_stream(rbody))
                        chunk_channels[ch.id] = (ch.topic, ch.schema_id)
                for cid, lt, _ in _chunk_messages(raw):
                    counts[cid] = counts.get(cid, 0) + 1
                    t0 = lt if not t0 or lt < t0 else t0
                    t1 = max(t1, lt)
                keep = kept_bytes + len(raw) <= _KEEP_UNCOMPRESSED
                kept_bytes += len(raw) if keep else 0
                rec._chunks.append((pos + 9, end, raw if keep else None))
            elif op == _OP_METADATA:
                md = Metadata.read(_stream(body))
                any_record = True
                if md.name.startswith("teleop.") and not _check_crc(md.metadata):
                    dmg.append(f"byte {pos}: metadata record {md.name!r} failed its "
                               "checksum (ignored)")
                else:
                    rec.metadata[md.name] = dict(md.metadata)
            elif op == _OP_ATTACHMENT:
                att = Attachment.read(_stream(body))
                any_record = True
                (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                if zlib.crc32(body[:-4]) != crc:
                    dmg.append(f"byte {pos}: attachment {att.name[:60]!r} failed its CRC "
                               "(ignored)")
                else:
                    rec.attachments[att.name] = (att.media_type, att.data)
            elif op == _OP_DATA_END:
                if length >= 4:
                    (dcrc,) = struct.unpack_from("<I", body)
                    if dcrc and src.crc(pos) != dcrc:
                        dmg.append("data section CRC mismatch: some byte before "
                                   f"byte {pos} was altered")
            elif op == _OP_CHUNK_INDEX:
                ci = ChunkIndex.read(_stream(body))
                indexed[(ci.message_start_time, ci.message_end_time)] += 1
            elif op == _OP_STATISTICS:
                stats = Statistics.read(_stream(body))
            elif op == _OP_FOOTER:
                footer = Footer.read(_stream(body))
                footer_at = pos
                if footer.summary_crc:
                    s0 = footer.summary_start or pos
                    crc = (zlib.crc32(src.read(s0, pos + 9 + 16 - s0)) if 0 < s0 <= pos
                           else -1)
                    if crc != footer.summary_crc:
                        dmg.append("summary section or footer failed its CRC "
                                   "(the messages are unaffected)")
                if src.read(end, 8) != MAGIC:
                    dmg.append(f"byte {end}: trailing MCAP magic damaged or missing")
                elif end + 8 < n:
                    dmg.append(_after_footer(src, end + 8))
        except Exception as e:  # noqa: BLE001 - every parse failure is reported, none raised
            what = {_OP_CHUNK: "chunk", _OP_METADATA: "metadata record",
                    _OP_ATTACHMENT: "attachment", _OP_FOOTER: "footer",
                    _OP_HEADER: "header"}.get(op, f"record (opcode 0x{op:02x})")
            extra = ""
            if op == _OP_CHUNK and len(body) >= 16:
                a, b = struct.unpack_from("<QQ", body)
                extra = f"; its messages (log time {a / 1e9:.3f}-{b / 1e9:.3f} s) are lost"
            # Go on at the next record that checks out (a wrong length must not hide the
            # good chunks after it), else after this record as its length says.
            nxt = resync(pos) if op != _OP_FOOTER else -1
            stop = nxt if nxt != -1 else end
            dmg.append(f"bytes {pos}-{stop - 1}: {what} unreadable ({type(e).__name__}: "
                       f"{str(e)[:80]}){extra}")
            pos = stop
            continue
        pos = end
    if not any_record and head != MAGIC:
        rec.is_mcap = False
    # Channel table: from the chunks; else the teleop.channels record; else our order.
    table = rec.metadata.get(CHANNELS_RECORD)
    if chunk_channels:
        for cid, (topic, sid) in chunk_channels.items():
            rec.channels[cid] = (topic, schemas.get(sid, CHANNELS.get(topic, ("?",))[0]))
    elif table:
        for topic, v in table.items():
            if topic == CRC_KEY:
                continue
            with contextlib.suppress(ValueError, TypeError, IndexError):
                cid, sname = json.loads(v)
                rec.channels[int(cid)] = (topic, str(sname))
        if rec.channels:
            dmg.append("channel records lost; topics taken from the teleop.channels record")
    elif counts:
        rec.channels = {i: (t, CHANNELS[t][0]) for t, i in _TOPIC_IDS.items()}
        dmg.append("channel records lost; topics assumed from this console's channel order")
    rec.counts = {rec.channels[c][0]: k for c, k in sorted(counts.items()) if c in rec.channels}
    unknown = sum(k for c, k in counts.items() if c not in rec.channels)
    if unknown:
        dmg.append(f"{unknown} messages on unknown channels (ignored)")
    dmg.extend(_missing(indexed - seen, stats, counts, rec.channels))
    rec.t_start_ns, rec.t_end_ns = t0, t1
    rec.session = rec.metadata.get(SESSION_RECORD, {})
    rec.end = rec.metadata.get(END_RECORD, {})
    if rec.is_mcap and not rec.session:
        dmg.append("no readable teleop.session metadata (profile, seed, versions unknown)")
    rec.closed = footer_at >= 0
    if rec.is_mcap and not rec.closed:
        dmg.append("no footer: the recording was not closed (killed, disk full, or still "
                   "being written); everything before the damage is reported")
    elif rec.closed and not rec.end:
        dmg.append("no teleop.end record: completeness unknown")
    elif rec.end.get("complete") == "false":
        dmg.append(f"incomplete session: {rec.end.get('reason', '?')}")
    rec.complete = rec.closed and rec.end.get("complete") == "true" and not rec.damage


def _after_footer(src: _Bytes, pos: int) -> str:
    """The damage line for bytes after the trailing magic (``pos``: the first)."""
    if src.read(pos, 8) == MAGIC:
        return (f"byte {pos}: a second recording starts here ({src.size - pos} bytes, not "
                "read: the file is two recordings joined; split it at this byte to read both)")
    return f"bytes {pos}-{src.size - 1}: data after the footer (ignored)"


def _missing(lost: Counter, stats: Any, counts: dict[int, int],
             channels: dict[int, tuple[str, str]]) -> list[str]:
    """Damage lines for chunks the summary lists but the file lacks (``lost``: their
    (first, last) log times) and for messages its statistics count that are not there."""
    out = [f"a chunk the summary lists is missing (log time {a / 1e9:.3f}-{b / 1e9:.3f} s)"
           f"{f' ×{k}' if k > 1 else ''}: its messages are lost"
           for (a, b), k in sorted(lost.items())]
    if stats is not None:
        short = {cid: k - counts.get(cid, 0) for cid, k in
                 sorted(stats.channel_message_counts.items()) if k > counts.get(cid, 0)}
        if short:
            names = ", ".join(f"{channels.get(c, (f'channel {c}',))[0]} {k}"
                              for c, k in short.items())
            out.append(f"{sum(short.values())} of the {stats.message_count} messages the "
                       f"summary counts are not in the readable chunks ({names})")
    return out


def _chunk_length(src: _Bytes, pos: int) -> int | None:
    """The body length (bytes) the fields of the chunk record at ``pos`` add up to, when
    the chunk they describe checks out (its CRC), else None."""
    fixed = src.read(pos + 9, 32)  # start, end, uncompressed size, CRC, compression length
    if len(fixed) < 32:
        return None
    (clen,) = struct.unpack_from("<I", fixed, 28)
    records = src.read(pos + 9 + 32 + clen, 8) if clen <= 64 else b""
    if len(records) < 8:
        return None
    own = 32 + clen + 8 + _U64.unpack(records)[0]
    if pos + 9 + own > src.size:
        return None
    try:
        _parse_chunk(src.read(pos + 9, own))
    except Exception:  # noqa: BLE001 - a chunk that does not check out has no length
        return None
    return own


def _check_length(src: _Bytes, pos: int, op: int, length: int) -> None:
    """Raise ValueError when the length of a record the reader skips over (header,
    message index) disagrees with what its own fields add up to."""
    if op == _OP_MESSAGE_INDEX:  # channel id u16, array of (u64, u64) with a u32 length
        head = src.read(pos + 9, 6)
        entries = struct.unpack_from("<I", head, 2)[0] if len(head) == 6 else -1
        if entries % 16 or length != 6 + entries:
            raise ValueError(f"length {length} disagrees with its fields")
    elif op == _OP_HEADER:  # two u32-prefixed strings
        head = src.read(pos + 9, 4)
        p = struct.unpack_from("<I", head)[0] if len(head) == 4 else length
        lib = src.read(pos + 13 + p, 4) if p + 8 <= length else b""
        if len(lib) < 4 or length != 8 + p + struct.unpack_from("<I", lib)[0]:
            raise ValueError(f"length {length} disagrees with its fields")


def _valid_record_at(src: _Bytes, pos: int) -> bool:
    """A strong check that a record starts at ``pos`` (used to resynchronise)."""
    n = src.size
    hdr = src.read(pos, 9)
    op = hdr[0]
    (length,) = _U64.unpack_from(hdr, 1)
    if pos + 9 + length > n or length > _MAX_UNCOMPRESSED:
        return False
    try:
        if op == _OP_DATA_END:
            return length == 4 and pos + 13 + 9 <= n and src.read(pos + 13, 1)[0] in _KNOWN_OPS
        body = src.read(pos + 9, length)
        if op == _OP_CHUNK:
            _parse_chunk(body)
            return True
        if op == _OP_METADATA:
            from mcap.records import Metadata

            md = Metadata.read(_stream(body))
            return md.name.startswith("teleop.") and _check_crc(md.metadata)
        if op == _OP_ATTACHMENT:
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            return zlib.crc32(body[:-4]) == crc
    except Exception:  # noqa: BLE001
        return False
    return False


def _floats(v: Any) -> Any:
    if isinstance(v, list):
        return [_floats(x) for x in v]
    if isinstance(v, str):
        return float(v)  # "NaN", "Infinity", "-Infinity"
    return v


def _event(e: str) -> ModeEvent:
    try:
        return ModeEvent(e)
    except ValueError:
        return ModeEvent[e]


def sample_from_json(p: Mapping[str, Any]) -> Sample:
    """Rebuild the ``console.Sample`` recorded on an ``/input/*`` topic (bit-exact arrays)."""
    values = {}
    shapes = p.get("shapes", {})
    dtypes = p.get("dtypes", {})
    for k, v in p["values"].items():
        dt = np.dtype(dtypes.get(k, "<f8"))
        if dt.kind in "fc":
            a = np.array(_floats(v), dtype=np.float64).astype(dt)
        else:
            a = np.array(v, dtype=dt)
        if k in shapes:
            a = a.reshape(shapes[k])
        a.setflags(write=False)
        values[k] = a
    g = p.get("gesture")
    gesture = None if g is None else GestureReading(
        int(g["label"]), str(g["name"]), float(g["log_likelihood"]), float(g["p0"]),
        int(g["debounce"]), int(g["debounce_frames"]))
    return Sample(t_ns=int(p["t_ns"]), source=str(p["source"]), kind=str(p["kind"]),
                  values=values, events=tuple(_event(e) for e in p.get("events", ())),
                  valid=bool(p.get("valid", True)), reason=str(p.get("reason", "")),
                  gesture=gesture, motion=bool(p.get("motion", True)))

