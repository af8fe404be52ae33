"""Read twin recordings (or any MCAP file) robustly.

`open_recording` scans the file once with mcap's non-seeking stream reader, so a file cut
short (writer killed, partial copy) still yields every complete chunk before the cut: it
emits a `RecordingWarning` and marks the recording incomplete (or raises
`TruncatedRecording` with ``strict=True``). Everything else that is wrong raises a
`RecordingError` subclass naming the file; no exception from inside the mcap library
escapes.
"""

from __future__ import annotations

import io
import json
import os
import stat
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any, NamedTuple

from mcap.records import Attachment as McapAttachment
from mcap.records import Channel, Header, McapRecord, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from twin.record.errors import (
    CorruptRecording,
    NotAnMcapFile,
    RecordingError,
    RecordingWarning,
    TruncatedRecording,
)

MAGIC = b"\x89MCAP0\r\n"
_HEADER_OPCODE = 0x01
Source = str | os.PathLike[str] | bytes | bytearray | memoryview | IO[bytes]


class _Truncated(Exception):
    def __init__(self, offset: int, needed: int, available: int) -> None:
        super().__init__(offset, needed, available)
        self.offset, self.needed, self.available = offset, needed, available


class _Malformed(Exception):
    pass


class _StrictStream:
    """File wrapper that refuses short reads.

    mcap's stream reader accepts a short read as long as it is not empty, which would turn a
    cut inside a record into garbage; here any read past the end raises `_Truncated`, and a
    read longer than the file is refused before allocating (corrupt length fields).
    """

    def __init__(self, raw: IO[bytes], size: int) -> None:
        self._raw, self._size, self.pos = raw, size, 0

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            raise _Malformed(f"negative length at byte {self.pos}")
        if n > self._size - self.pos:
            raise _Truncated(self.pos, n, self._size - self.pos)
        data = self._raw.read(n)
        if len(data) != n:  # the file shrank while we read it
            raise _Truncated(self.pos, n, len(data))
        self.pos += n
        return data


class _Source:
    """A path (reopened for each pass) or bytes held in memory."""

    def __init__(self, source: Source) -> None:
        self._path: str | None = None
        self._data = b""
        if isinstance(source, str | os.PathLike):
            self._path = self.name = os.fspath(source)
            try:
                st = os.stat(self._path)
            except OSError as exc:
                raise RecordingError(f"{self.name}: cannot read: {exc.strerror or exc}") from None
            if stat.S_ISDIR(st.st_mode):
                raise RecordingError(f"{self.name}: is a directory, not an MCAP file")
            if not stat.S_ISREG(st.st_mode):  # a FIFO or a device: reading could block forever
                raise RecordingError(f"{self.name}: not a regular file, so not an MCAP file")
            self.size = st.st_size
            return
        if isinstance(source, bytes | bytearray | memoryview):
            self._data, self.name = bytes(source), "<bytes>"
        else:
            name = getattr(source, "name", None)
            self.name = name if isinstance(name, str) else "<stream>"
            self._data = source.read()
        self.size = len(self._data)

    def open(self) -> IO[bytes]:
        if self._path is None:
            return io.BytesIO(self._data)
        try:
            return open(self._path, "rb")
        except OSError as exc:
            raise RecordingError(f"{self.name}: cannot read: {exc.strerror or exc}") from None

    def read_at(self, offset: int, n: int) -> bytes:
        with self.open() as f:
            f.seek(offset)
            return f.read(n)


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass(frozen=True)
class ChannelInfo:
    """What one topic holds. Times are None when it has no messages."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int
    first_time_ns: int | None
    last_time_ns: int | None


@dataclass(frozen=True)
class Attachment:
    name: str
    media_type: str
    data: bytes = field(repr=False)
    log_time_ns: int
    create_time_ns: int


class RecordedMessage(NamedTuple):
    topic: str
    log_time_ns: int
    data: Any  # decoded JSON for "json" channels, raw bytes otherwise


@dataclass
class _ChannelDef:
    topic: str
    schema_id: int
    message_encoding: str


class _Scan:
    """Accumulates the summary of a recording during a pass over its records."""

    def __init__(self) -> None:
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, _ChannelDef] = {}
        self.counts: dict[int, int] = {}
        self.first: dict[int, int] = {}
        self.last: dict[int, int] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[Attachment] = []
        self.statistics: Statistics | None = None

    def add(self, record: McapRecord, name: str) -> None:
        if self.header is None:
            if not isinstance(record, Header):
                raise CorruptRecording(f"{name}: first record is a {type(record).__name__}")
            self.header = record
        elif isinstance(record, Message):
            cid, t = record.channel_id, record.log_time
            if cid not in self.channels:
                raise CorruptRecording(f"{name}: message on unknown channel id {cid}")
            self.counts[cid] = self.counts.get(cid, 0) + 1
            self.first[cid] = min(self.first.get(cid, t), t)
            self.last[cid] = max(self.last.get(cid, t), t)
        elif isinstance(record, Schema):
            # The summary repeats schemas and channels; the spec requires identical copies.
            if self.schemas.setdefault(record.id, record) != record:
                raise CorruptRecording(f"{name}: schema id {record.id} is defined twice, unequal")
        elif isinstance(record, Channel):
            if record.schema_id != 0 and record.schema_id not in self.schemas:
                raise CorruptRecording(
                    f"{name}: channel {record.topic!r} uses unknown schema id {record.schema_id}"
                )
            channel = _ChannelDef(record.topic, record.schema_id, record.message_encoding)
            if self.channels.setdefault(record.id, channel) != channel:
                raise CorruptRecording(f"{name}: channel id {record.id} is defined twice, unequal")
        elif isinstance(record, Metadata):
            self.metadata.setdefault(record.name, {}).update(record.metadata)
        elif isinstance(record, McapAttachment):
            self.attachments.append(
                Attachment(
                    record.name, record.media_type, record.data, record.log_time, record.create_time
                )
            )
        elif isinstance(record, Statistics):
            self.statistics = record

    def check_statistics(self, name: str) -> None:
        stats = self.statistics
        if stats is None:
            return
        found = sum(self.counts.values())
        if stats.message_count != found:
            raise CorruptRecording(
                f"{name}: statistics list {stats.message_count} messages, the file holds {found}"
            )
        for cid, n in stats.channel_message_counts.items():
            if self.counts.get(cid, 0) != n:
                raise CorruptRecording(
                    f"{name}: statistics list {n} messages on channel {cid}, "
                    f"the file holds {self.counts.get(cid, 0)}"
                )


class Recording:
    """A recording's summary (from one scan at open) and access to its messages."""

    def __init__(self, src: _Source, scan: _Scan, problem: str | None) -> None:
        self._src = src
        self.path = src.name
        assert scan.header is not None
        self.profile: str = scan.header.profile
        self.library: str = scan.header.library
        self.metadata: dict[str, dict[str, str]] = scan.metadata
        self.attachments: tuple[Attachment, ...] = tuple(scan.attachments)
        self.complete = problem is None
        self.problem = problem
        self._schemas = {s.name: s for s in scan.schemas.values()}
        self._topic_of = {cid: ch.topic for cid, ch in scan.channels.items()}
        self._json_channels = {
            cid for cid, ch in scan.channels.items() if ch.message_encoding == "json"
        }
        self.channels: dict[str, ChannelInfo] = {}
        for cid, ch in sorted(scan.channels.items()):
            schema = scan.schemas.get(ch.schema_id)
            count = scan.counts.get(cid, 0)
            first, last = scan.first.get(cid), scan.last.get(cid)
            prev = self.channels.get(ch.topic)
            if prev is not None:  # several channels on one topic: merge them
                count += prev.message_count
                firsts = [t for t in (first, prev.first_time_ns) if t is not None]
                lasts = [t for t in (last, prev.last_time_ns) if t is not None]
                first, last = min(firsts, default=None), max(lasts, default=None)
            self.channels[ch.topic] = ChannelInfo(
                topic=ch.topic,
                schema_name=schema.name if schema else "",
                schema_encoding=schema.encoding if schema else "",
                message_encoding=ch.message_encoding,
                message_count=count,
                first_time_ns=first,
                last_time_ns=last,
            )

    def __repr__(self) -> str:
        state = "complete" if self.complete else "INCOMPLETE"
        return f"<Recording {self.path} {state}: {self.message_count} messages on {self.topics}>"

    @property
    def topics(self) -> list[str]:
        return sorted(self.channels)

    @property
    def message_count(self) -> int:
        return sum(c.message_count for c in self.channels.values())

    @property
    def start_time_ns(self) -> int | None:
        times = [c.first_time_ns for c in self.channels.values() if c.first_time_ns is not None]
        return min(times) if times else None

    @property
    def end_time_ns(self) -> int | None:
        times = [c.last_time_ns for c in self.channels.values() if c.last_time_ns is not None]
        return max(times) if times else None

    def schema(self, name: str) -> dict[str, Any]:
        """The JSON schema stored in the file under `name`."""
        record = self._schemas.get(name)
        if record is None:
            raise RecordingError(f"{self.path}: no schema named {name!r}")
        try:
            return json.loads(record.data)
        except ValueError as exc:
            raise CorruptRecording(f"{self.path}: schema {name!r} is not JSON: {exc}") from None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
        """Yield (topic, log_time_ns, data) in file order, i.e. the order written.

        `topics` restricts the output; naming a topic the file lacks raises RecordingError.
        For an incomplete recording this stops at the cut, as found when it was opened.
        """
        if topics is None:
            wanted = set(self._topic_of)
        else:
            topics = set(topics)
            missing = sorted(topics - set(self.channels))
            if missing:
                raise RecordingError(f"{self.path}: no topic {missing}; it has {self.topics}")
            wanted = {cid for cid, topic in self._topic_of.items() if topic in topics}
        try:
            for record in _records(self._src):
                if isinstance(record, Message) and record.channel_id in wanted:
                    yield RecordedMessage(
                        self._topic_of[record.channel_id], record.log_time, self._decode(record)
                    )
        except _Truncated as cut:
            if self.complete:
                raise CorruptRecording(
                    f"{self.path}: changed since it was opened (now ends at byte {cut.offset})"
                ) from None

    def _decode(self, record: Message) -> Any:
        if record.channel_id not in self._json_channels:
            return record.data
        try:
            return json.loads(record.data)
        except ValueError as exc:
            topic = self._topic_of[record.channel_id]
            raise CorruptRecording(
                f"{self.path}: message on {topic} at {record.log_time} ns is not JSON: {exc}"
            ) from None


def _records(src: _Source) -> Iterator[McapRecord]:
    """All records in file order, chunks expanded; raises `_Truncated` at a cut."""
    with src.open() as raw:
        stream = _StrictStream(raw, src.size)
        records = StreamReader(stream, validate_crcs=True, record_size_limit=None).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except _Truncated:
                raise
            except _Malformed as exc:
                raise CorruptRecording(f"{src.name}: {exc}") from None
            except Exception as exc:  # anything the mcap library or a decompressor raises
                raise CorruptRecording(
                    f"{src.name}: unreadable record before byte {stream.pos}: {_describe(exc)}"
                ) from None
            yield record


def open_recording(source: Source, *, strict: bool = False) -> Recording:
    """Open an MCAP file (path, bytes or binary stream) and summarise it.

    A path is reopened for each pass over the file; a stream is read into memory once.

    A truncated file gives a `RecordingWarning` and an incomplete `Recording` holding the
    messages before the cut; with ``strict=True`` it raises `TruncatedRecording` instead.
    """
    src = _Source(source)
    head = src.read_at(0, len(MAGIC) + 1)
    if src.size == 0:
        raise NotAnMcapFile(f"{src.name}: not an MCAP file (it is empty)")
    if len(head) < len(MAGIC) and MAGIC.startswith(head):
        raise TruncatedRecording(f"{src.name}: truncated at byte {src.size}, inside the magic")
    if head[: len(MAGIC)] != MAGIC:
        raise NotAnMcapFile(
            f"{src.name}: not an MCAP file (starts with {head[: len(MAGIC)]!r}, not {MAGIC!r})"
        )
    if len(head) > len(MAGIC) and head[len(MAGIC)] != _HEADER_OPCODE:
        raise CorruptRecording(f"{src.name}: the MCAP magic is not followed by a Header record")
    ends_with_magic = src.size >= 2 * len(MAGIC) and src.read_at(src.size - 8, 8) == MAGIC

    scan = _Scan()
    problem = None
    try:
        for record in _records(src):
            scan.add(record, src.name)
        scan.check_statistics(src.name)
    except _Truncated as cut:
        if ends_with_magic:
            raise CorruptRecording(
                f"{src.name}: record at byte {cut.offset} claims {cut.needed} bytes, "
                f"only {cut.available} remain"
            ) from None
        if scan.header is None:
            raise TruncatedRecording(
                f"{src.name}: truncated at byte {src.size}, inside the MCAP header; "
                "nothing to recover"
            ) from None
        n = sum(scan.counts.values())
        last = max(scan.last.values(), default=None)
        problem = (
            f"{src.name}: truncated at byte {src.size} (no MCAP footer: the writer did not "
            f"finish); recovered {n} messages" + (f" up to {last} ns" if last is not None else "")
        )
        if strict:
            raise TruncatedRecording(problem) from None
        warnings.warn(problem, RecordingWarning, stacklevel=2)
    return Recording(src, scan, problem)
