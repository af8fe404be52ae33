"""Write twin runs to MCAP files that Foxglove opens and `twin.record.reader` replays.

Messages are JSON (message encoding ``json``, schema encoding ``jsonschema``). Encoding is
deterministic: keys sorted, no whitespace, floats written with ``repr`` so they read back
bit for bit; numpy arrays and scalars become lists and Python numbers. JSON has no NaN or
infinity, so those are written as ``null`` (and read back as None). Log times are integer
nanoseconds of simulated time. Identical inputs give byte-identical files: nothing depends
on the wall clock.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from twin.interrupt import deferred_signals, hold_default_signals, release_default_signals
from twin.record import foxglove
from twin.record.errors import ChannelConflict, RecorderClosed, RecordingInUse
from twin.record.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, schema_data, schema_for_topic

LOG_TOPIC = "/log"
# Smaller than mcap's 1 MiB default: a run killed mid-way loses at most one chunk.
DEFAULT_CHUNK_SIZE = 256 * 1024
_MAX_U64 = 2**64 - 1


def _module_available(name: str) -> bool:
    try:
        __import__(name)
    except ImportError:
        return False
    return True


def available_compressions() -> tuple[str, ...]:
    """Chunk compressions usable here, best first; ``"none"`` is always available."""
    modules = (("zstd", "zstandard"), ("lz4", "lz4.frame"))
    return (*(c for c, module in modules if _module_available(module)), "none")


_COMPRESSION_TYPES = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


def to_jsonable(obj: Any) -> Any:
    """`obj` with numpy types converted and non-finite floats replaced by None."""
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int):
        return int(obj)  # also plain ints from IntEnum / bool subclasses
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"JSON object keys must be str, got {key!r}")
            out[key] = to_jsonable(value)
        return out
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biu":
            return obj.tolist()
        if obj.dtype.kind == "f" and np.isfinite(obj).all():
            return obj.tolist()  # fast path: nothing to replace
        return to_jsonable(obj.tolist())
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    raise TypeError(f"cannot encode {type(obj).__name__} as JSON: {obj!r}")


def encode_json(message: Any) -> bytes:
    """Deterministic JSON bytes of `message` (see module docstring)."""
    return json.dumps(
        to_jsonable(message), sort_keys=True, separators=(",", ":"), allow_nan=False
    ).encode("ascii")


def _library_id() -> str:
    try:
        twin_version = version("twin")
    except PackageNotFoundError:
        twin_version = "dev"
    try:
        mcap_version = version("mcap")
    except PackageNotFoundError:
        mcap_version = "unknown"
    return f"twin/{twin_version}; mcap-python/{mcap_version}"


def _check_time(time_ns: int, what: str) -> int:
    if isinstance(time_ns, float | np.floating) or int(time_ns) != time_ns:
        raise TypeError(f"{what} must be integer nanoseconds, got {time_ns!r}")
    t = int(time_ns)
    if not 0 <= t <= _MAX_U64:
        raise ValueError(f"{what} must be in [0, 2**64) ns, got {t}")
    return t


class _FlushingStream:
    """What the mcap Writer writes to: every write it makes is whole records (the header, one
    metadata record or attachment, a finished chunk, its message indexes, the summary), and each
    is flushed to the OS at once. A process killed mid-run (``kill -9``) therefore leaves every
    finished record in the file and loses only the chunk still being built in memory; without
    this, Python's buffer would also hold back the header, the run's metadata and the last
    chunk's indexes. There is no ``os.fsync``: the OS keeps what it was given when a process
    dies; fsync only matters for an OS crash or power loss, and costs a disk round trip per
    chunk."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._stream = stream

    def write(self, data: bytes) -> int:
        n = self._stream.write(data)
        if data:
            self._stream.flush()
        return len(data) if n is None else n

    def tell(self) -> int:
        return self._stream.tell()

    def flush(self) -> None:
        self._stream.flush()


def _describe(exc: BaseException) -> str:
    kind = type(exc).__qualname__
    if type(exc).__module__ not in ("builtins", "__main__"):
        kind = f"{type(exc).__module__}.{kind}"
    text = str(exc)
    return f"{kind}: {text}" if text else kind


def _lock(fd: int, path: str) -> None:
    """Hold an exclusive ``flock`` on ``fd`` for as long as it is open, or raise
    :class:`RecordingInUse` at once: two runs recording to one file both used to finish
    normally while the file kept only one of them (issue 25). The kernel drops the lock when
    the process dies, ``kill -9`` included, so no stale lock is ever left behind."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (twin runs on Linux)
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise RecordingInUse(f"{path} is being recorded by another run right now; record to "
                             "another file, or wait for that run to end") from None


def check_not_in_use(path: str | os.PathLike[str]) -> None:
    """Raise :class:`RecordingInUse` if another run is recording to ``path`` now (checked
    before a command starts its work; the recorder itself holds the lock while it writes)."""
    path = os.fspath(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return  # missing (or unreadable, which the recorder reports): not in use
    try:
        _lock(fd, path)
    finally:
        os.close(fd)  # releases the probe's lock


def _open_exclusive(path: str) -> IO[bytes]:
    """``path`` opened for writing under :func:`_lock`, truncated only once the lock is held
    (``open(path, "wb")`` would empty another run's recording before finding it busy)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        _lock(fd, path)
        os.ftruncate(fd, 0)
        return os.fdopen(fd, "wb")
    except BaseException:
        os.close(fd)
        raise


class Recorder:
    """One MCAP recording, from construction (header written) to `finish()` (footer written).

    Use it as a context manager: leaving the block finishes the file, and if an exception
    (including KeyboardInterrupt) ends the block, an ERROR ``foxglove.Log`` naming it is
    written on ``/log`` first. The exception still propagates.

    Topics are registered with `channel()`, or implicitly by `write()` for the topics in
    `twin.record.schemas.TOPIC_SCHEMAS`. A path target is opened here and closed by
    `finish()`; a stream target is left open.

    Everything reaches the target as soon as it is complete: the header at construction, each
    metadata record and attachment when added, each chunk (``chunk_size`` bytes of messages,
    before compression) when full; each is flushed. A killed process leaves a file that
    `twin.record.reader` reads up to the last finished chunk.
    """

    def __init__(
        self,
        target: str | os.PathLike[str] | IO[bytes],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str | None = None,
        profile: str = "",
    ) -> None:
        """`compression`: "zstd", "lz4" or "none"; None picks the best available."""
        options = available_compressions()
        if compression is None:
            compression = options[0]
        if compression not in _COMPRESSION_TYPES:
            raise ValueError(f"unknown compression {compression!r}; use one of {options}")
        if compression not in options:
            raise ValueError(f"compression {compression!r} needs a package that is not installed")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        self.compression = compression
        self._detach = False
        if isinstance(target, str | os.PathLike):
            self.path: str | None = os.fspath(target)
            # exclusive: another run's recording is refused, not overwritten (closed by finish)
            self._stream: IO[bytes] = _open_exclusive(self.path)
            self._owns_stream = True
        else:
            name = getattr(target, "name", None)
            self.path = name if isinstance(name, str) else None
            self._owns_stream = False
            # Buffer unbuffered streams here rather than in mcap, so finish() can flush them.
            self._detach = isinstance(target, io.RawIOBase)
            self._stream = io.BufferedWriter(target) if self._detach else target  # type: ignore[arg-type]
        # a library caller's Ctrl-C is held inside a write too, as the CLI's is (twin.interrupt)
        hold_default_signals()
        try:
            self._writer = Writer(
                _FlushingStream(self._stream),
                chunk_size=chunk_size,
                compression=_COMPRESSION_TYPES[compression],
            )
            self._writer.start(profile=profile, library=_library_id())
        except BaseException:
            release_default_signals()
            self._release_stream()
            if self._owns_stream:  # no header (Ctrl-C right after the open): not a recording,
                with contextlib.suppress(OSError):  # never leave an empty file behind
                    os.unlink(self.path)
            raise
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, schema name)
        self._sequence: dict[int, int] = {}
        self._last_time_ns = 0
        self._finished = False

    # lifecycle -----------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def last_time_ns(self) -> int:
        """Latest log time written so far (0 before the first message)."""
        return self._last_time_ns

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.finish()
            return
        # Record why the run stopped, then close the file; neither step may replace `exc`.
        if not self._finished:
            try:
                reason = f"run stopped: {_describe(exc)}"
                self.log(foxglove.LogLevel.ERROR, reason, self._last_time_ns)
            except Exception as log_error:
                exc.add_note(f"twin.record: could not log the error: {_describe(log_error)}")
        try:
            self.finish()
        except Exception as finish_error:
            exc.add_note(f"twin.record: could not finish the recording: {_describe(finish_error)}")

    def finish(self) -> None:
        """Write the summary and footer; close the file if the recorder opened it. Idempotent."""
        if self._finished:
            return
        self._finished = True
        try:
            with deferred_signals():  # the last chunk and the summary, whole
                self._writer.finish()
        finally:
            self._release_stream()
            release_default_signals()

    def _release_stream(self) -> None:
        if self._owns_stream:
            self._stream.close()
            return
        self._stream.flush()
        if self._detach:  # leave the caller's raw stream open
            self._stream.detach()  # type: ignore[attr-defined]

    def flush(self) -> None:
        """Write the chunk in progress to the stream now (costs compression ratio)."""
        self._check_open()
        with deferred_signals():
            self._writer.flush()

    def _check_open(self) -> None:
        if self._finished:
            raise RecorderClosed(f"recording {self.path or '<stream>'} is already finished")

    # content -------------------------------------------------------------------------------

    def channel(self, topic: str, schema_name: str | None = None) -> int:
        """Register `topic` and return its channel id.

        Without `schema_name` the topic keeps the schema it was registered with, else gets
        its default from TOPIC_SCHEMAS. Registering again with the same schema is a no-op.
        """
        self._check_open()
        known = self._channels.get(topic)
        if known is not None and schema_name is None:
            return known[0]
        schema_name = schema_name or schema_for_topic(topic)
        if known is not None:
            if known[1] != schema_name:
                raise ChannelConflict(
                    f"topic {topic!r} is registered with schema {known[1]!r}, not {schema_name!r}"
                )
            return known[0]
        schema_id = self._schema_ids.get(schema_name)
        if schema_id is None:
            with deferred_signals():
                schema_id = self._writer.register_schema(
                    name=schema_name, encoding=SCHEMA_ENCODING, data=schema_data(schema_name)
                )
            self._schema_ids[schema_name] = schema_id
        with deferred_signals():
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
            )
        self._channels[topic] = (channel_id, schema_name)
        return channel_id

    def write(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        """Append `message` on `topic` at simulated time `log_time_ns`."""
        self._check_open()
        t = _check_time(log_time_ns, "log_time_ns")
        data = encode_json(message)  # before touching the file, so a bad message writes nothing
        self._append(topic, data, t)

    def write_plain(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        """:meth:`write` for messages that are already plain JSON data (what
        ``ndarray.tolist()`` gives): encoded directly, skipping the `to_jsonable` walk that costs
        ~3x the encoding on scene-sized messages. Same bytes as :meth:`write` for such data;
        anything else (numpy values, NaN, non-string keys) falls back to :meth:`write`."""
        if not all(isinstance(k, str) for k in message):
            self.write(topic, message, log_time_ns)
            return
        try:
            data = json.dumps(message, sort_keys=True, separators=(",", ":"),
                              allow_nan=False).encode("ascii")
        except (TypeError, ValueError):
            self.write(topic, message, log_time_ns)
            return
        self._check_open()
        self._append(topic, data, _check_time(log_time_ns, "log_time_ns"))

    def _append(self, topic: str, data: bytes, t: int) -> None:
        channel_id = self.channel(topic)
        sequence = self._sequence.get(channel_id, 0)
        # a signal is held until the message is in (twin.interrupt): the writer counts a
        # message before its chunk is written, and an interrupt while a full chunk is
        # compressed would lose the chunk but keep the count
        with deferred_signals():
            self._writer.add_message(
                channel_id=channel_id, log_time=t, publish_time=t, data=data, sequence=sequence
            )
        self._sequence[channel_id] = (sequence + 1) & 0xFFFFFFFF
        self._last_time_ns = max(self._last_time_ns, t)

    def log(
        self,
        level: foxglove.LogLevel | int | str,
        message: str,
        log_time_ns: int,
        name: str = "twin",
        *,
        file: str = "",
        line: int = 0,
    ) -> None:
        """Write a foxglove.Log on ``/log``; `level` is a LogLevel, its value or its name."""
        msg = foxglove.log_message(level, message, log_time_ns, name=name, file=file, line=line)
        self.write(LOG_TOPIC, msg, log_time_ns)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a Metadata record (string keys and values only, as MCAP requires)."""
        self._check_open()
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise TypeError(f"metadata {name!r}: keys and values must be str (bad keys: {bad})")
        with deferred_signals():
            self._writer.add_metadata(name=name, data=dict(data))

    def add_attachment(
        self,
        name: str,
        data: bytes,
        media_type: str,
        *,
        log_time_ns: int = 0,
        create_time_ns: int = 0,
    ) -> None:
        """Embed a file (e.g. the MJCF model) in the recording."""
        self._check_open()
        with deferred_signals():
            self._writer.add_attachment(
                create_time=_check_time(create_time_ns, "create_time_ns"),
                log_time=_check_time(log_time_ns, "log_time_ns"),
                name=name,
                media_type=media_type,
                data=bytes(data),
            )


__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "LOG_TOPIC",
    "Recorder",
    "available_compressions",
    "check_not_in_use",
    "encode_json",
    "to_jsonable",
]
