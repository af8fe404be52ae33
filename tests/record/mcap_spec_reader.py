"""A small MCAP reader written from the format specification (https://mcap.dev/spec).

It shares no code with the ``mcap`` package; tests use it to show that twin's files follow
the spec rather than one library's reading of it. It parses every record in file order,
expands chunks (compression "", "zstd", "lz4"), checks CRCs and raises ValueError on
anything malformed. Not for production reading: see `twin.record.reader`.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

MAGIC = b"\x89MCAP0\r\n"
OPCODES = {
    0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message",
    0x06: "Chunk", 0x07: "MessageIndex", 0x08: "ChunkIndex", 0x09: "Attachment",
    0x0A: "AttachmentIndex", 0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "MetadataIndex",
    0x0E: "SummaryOffset", 0x0F: "DataEnd",
}  # fmt: skip


@dataclass
class SpecFile:
    profile: str = ""
    library: str = ""
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # name, enc, data
    channels: dict[int, tuple[int, str, str, dict[str, str]]] = field(default_factory=dict)
    messages: list[tuple[int, int, int, int, bytes]] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)
    chunk_compressions: list[str] = field(default_factory=list)
    records: list[tuple[str, int, int]] = field(default_factory=list)  # name, offset, length
    statistics_message_count: int | None = None

    def topic_messages(self) -> list[tuple[str, int, bytes]]:
        """(topic, log_time, data) per message, in file order."""
        return [(self.channels[c][1], t, d) for c, _seq, t, _pub, d in self.messages]


class _Cursor:
    def __init__(self, buf: bytes) -> None:
        self.buf, self.pos = buf, 0

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.buf):
            raise ValueError(f"need {n} bytes at {self.pos}, have {len(self.buf) - self.pos}")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def uint(self, n: int) -> int:
        return int.from_bytes(self.take(n), "little")

    def string(self) -> str:
        return self.take(self.uint(4)).decode("utf-8")

    def string_map(self) -> dict[str, str]:
        inner = _Cursor(self.take(self.uint(4)))
        out = {}
        while inner.pos < len(inner.buf):
            key = inner.string()
            out[key] = inner.string()
        return out

    def done(self) -> bool:
        return self.pos == len(self.buf)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _parse_records(buf: bytes, out: SpecFile, base: int, in_chunk: bool) -> bool:
    """Parse a record sequence; return True once a Footer was read."""
    cur = _Cursor(buf)
    while not cur.done():
        start = cur.pos
        opcode, length = cur.uint(1), cur.uint(8)
        body = _Cursor(cur.take(length))
        name = OPCODES.get(opcode, f"Unknown(0x{opcode:02x})")
        out.records.append((name, base + start, 9 + length))
        if in_chunk and name not in ("Schema", "Channel", "Message"):
            raise ValueError(f"{name} record inside a chunk")
        if name == "Header":
            out.profile, out.library = body.string(), body.string()
        elif name == "Footer":
            if not cur.done():
                raise ValueError("records after the Footer")
            return True
        elif name == "Schema":
            sid, sname, enc = body.uint(2), body.string(), body.string()
            schema = (sname, enc, body.take(body.uint(4)))
            if out.schemas.setdefault(sid, schema) != schema:
                raise ValueError(f"schema {sid} redefined differently")
        elif name == "Channel":
            cid, sid, topic, enc = body.uint(2), body.uint(2), body.string(), body.string()
            if sid != 0 and sid not in out.schemas:
                raise ValueError(f"channel {topic!r} references unknown schema {sid}")
            channel = (sid, topic, enc, body.string_map())
            if out.channels.setdefault(cid, channel) != channel:
                raise ValueError(f"channel {cid} redefined differently")
        elif name == "Message":
            cid, seq, log_time, pub_time = body.uint(2), body.uint(4), body.uint(8), body.uint(8)
            if cid not in out.channels:
                raise ValueError(f"message on unknown channel {cid}")
            out.messages.append((cid, seq, log_time, pub_time, body.take(length - 22)))
        elif name == "Chunk":
            _t0, _t1, size, crc = body.uint(8), body.uint(8), body.uint(8), body.uint(4)
            compression = body.string()
            records = _decompress(compression, body.take(body.uint(8)), size)
            if len(records) != size or (crc and zlib.crc32(records) != crc):
                raise ValueError(f"chunk at byte {base + start} fails its size or CRC check")
            out.chunk_compressions.append(compression)
            _parse_records(records, out, base, in_chunk=True)
        elif name == "Attachment":
            _log, _create, aname, media = body.uint(8), body.uint(8), body.string(), body.string()
            data = body.take(body.uint(8))
            crc_end = body.pos
            crc = body.uint(4)
            if crc and zlib.crc32(body.buf[:crc_end]) != crc:
                raise ValueError(f"attachment {aname!r} fails its CRC check")
            out.attachments.append((aname, media, data))
        elif name == "Metadata":
            out.metadata.append((body.string(), body.string_map()))
        elif name == "Statistics":
            out.statistics_message_count = body.uint(8)
        # MessageIndex, ChunkIndex, AttachmentIndex, MetadataIndex, SummaryOffset and DataEnd
        # only index the records above; unknown opcodes must be skipped per the spec.
    return False


def read_mcap(data: bytes) -> SpecFile:
    """Parse a whole MCAP file held in memory."""
    if data[:8] != MAGIC or data[-8:] != MAGIC or len(data) < 16:
        raise ValueError("missing MCAP magic at the start or end")
    out = SpecFile()
    if not _parse_records(data[8:-8], out, base=8, in_chunk=False):
        raise ValueError("no Footer record")
    if not out.records or out.records[0][0] != "Header":
        raise ValueError("first record is not a Header")
    if "DataEnd" not in (r[0] for r in out.records):
        raise ValueError("no DataEnd record")
    count = out.statistics_message_count
    if count is not None and count != len(out.messages):
        raise ValueError(f"Statistics says {count} messages, found {len(out.messages)}")
    return out
