"""Damaged files: truncation recovers what it can, everything else is a RecordingError."""

from __future__ import annotations

import random
import warnings

import pytest

from tests.record.mcap_spec_reader import read_mcap
from twin.record.errors import (
    CorruptRecording,
    NotAnMcapFile,
    RecordingError,
    RecordingWarning,
    TruncatedRecording,
)
from twin.record.reader import MAGIC, open_recording


@pytest.fixture(scope="module")
def recording() -> tuple[bytes, list[tuple[str, int]]]:
    """A finished recording with many small chunks, and its (topic, time) sequence."""
    import io

    from twin.record.writer import Recorder

    buf = io.BytesIO()
    written = []
    with Recorder(buf, chunk_size=1024) as rec:
        rec.add_metadata("twin.run", {"seed": "1"})
        for k in range(300):
            msg = {"step": k, "kinetic_energy": 1.0 / (k + 1), "max_velocity": 0.1 * k,
                   "settled": False}  # fmt: skip
            rec.write("/twin/settle", msg, k * 1000)
            written.append(("/twin/settle", k * 1000))
            if k % 10 == 0:
                rec.log("info", f"step {k}", k * 1000)
                written.append(("/log", k * 1000))
    return buf.getvalue(), written


def _read(data: bytes, **kwargs) -> tuple[list[tuple[str, int]], list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = open_recording(data, **kwargs)
        got = [(m.topic, m.log_time_ns) for m in rec.messages()]
    assert rec.complete == (not caught)
    return got, [str(w.message) for w in caught if issubclass(w.category, RecordingWarning)]


@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.25, 0.4, 0.6, 0.75, 0.9, 0.99])
def test_truncated_file_warns_and_yields_a_prefix(recording, fraction):
    data, written = recording
    cut = data[: int(len(data) * fraction)]
    got, problems = _read(cut)
    assert len(problems) == 1 and "truncated" in problems[0] and "no MCAP footer" in problems[0]
    assert got == written[: len(got)], "recovered messages must be exactly the first ones"
    if fraction >= 0.6:
        assert len(got) > len(written) // 3  # small chunks: most of the run survives


@pytest.mark.parametrize("cut", [1, 8, 9, 17, -1, -8, -9])
def test_truncation_at_the_edges(recording, cut):
    data, written = recording
    part = data[:cut]
    if cut > 0 and len(part) <= 17:  # nothing past the magic / inside the header
        with pytest.raises(TruncatedRecording, match="truncated"):
            open_recording(part)
        return
    got, problems = _read(part)
    assert problems and got == written  # only the summary or the footer is missing


def test_strict_mode_raises_on_truncation(recording):
    data, _ = recording
    with pytest.raises(TruncatedRecording, match=r"<bytes>: truncated at byte \d+"):
        open_recording(data[: len(data) // 2], strict=True)


def test_truncated_file_on_disk_names_the_file(tmp_path, recording):
    data, _ = recording
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: len(data) // 2])
    with pytest.warns(RecordingWarning, match="cut.mcap"):
        rec = open_recording(path)
    assert not rec.complete and rec.message_count > 0


@pytest.mark.parametrize(
    "content",
    [b"", b"hello, this is not mcap", bytes(range(256)) * 4, b"\x89PNG\r\n\x1a\n" + b"0" * 50],
    ids=["empty", "text", "binary", "png"],
)
def test_garbage_is_not_an_mcap_file(tmp_path, content):
    path = tmp_path / "junk.mcap"
    path.write_bytes(content)
    with pytest.raises(NotAnMcapFile, match="junk.mcap: not an MCAP file"):
        open_recording(path)


def test_magic_followed_by_garbage_is_corrupt():
    junk = random.Random(3).randbytes(500)
    with pytest.raises(CorruptRecording, match="Header"):
        open_recording(MAGIC + b"\x07" + junk + MAGIC)


def test_missing_file_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="nope.mcap"):
        open_recording(tmp_path / "nope.mcap")


def test_flipped_byte_in_a_chunk_is_detected(recording):
    data, _ = recording
    chunk = next(r for r in read_mcap(data).records if r[0] == "Chunk")
    _name, offset, length = chunk
    damaged = bytearray(data)
    damaged[offset + length - 10] ^= 0xFF  # inside the compressed records
    with pytest.raises(CorruptRecording, match="<bytes>"):
        rec = open_recording(bytes(damaged))
        list(rec.messages())


def test_lost_chunk_is_caught_by_the_statistics(recording):
    data, _ = recording
    chunk = [r for r in read_mcap(data).records if r[0] == "Chunk"][5]  # no channel defs in it
    damaged = bytearray(data)
    damaged[chunk[1]] = 0x80  # an unknown opcode: readers must skip the record, per the spec
    with pytest.raises(CorruptRecording, match="statistics list"):
        open_recording(bytes(damaged))


def test_huge_record_length_is_refused_without_reading(tmp_path, recording):
    """A length field claiming 4 EiB at the cut must not make the reader allocate it."""
    data, _ = recording
    first_chunk = next(r for r in read_mcap(data).records if r[0] == "Chunk")
    offset = first_chunk[1]
    damaged = bytearray(data[: offset + 100])
    damaged[offset] = 0x80  # unknown records are skipped by reading `length` bytes
    damaged[offset + 1 : offset + 9] = (2**62).to_bytes(8, "little")
    path = tmp_path / "huge.mcap"
    path.write_bytes(damaged)
    with pytest.warns(RecordingWarning, match="truncated"):
        rec = open_recording(path)
    assert rec.message_count == 0 and rec.metadata == {"twin.run": {"seed": "1"}}


def test_random_damage_never_leaks_library_errors(recording):
    """Flip, zero or cut bytes at random: the reader either works or raises RecordingError."""
    data, written = recording
    rng = random.Random(20240601)
    outcomes = {"ok": 0, "error": 0}
    for _ in range(150):
        damaged = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            pos = rng.randrange(len(damaged))
            damaged[pos] = rng.randrange(256) if rng.random() < 0.7 else 0
        if rng.random() < 0.3:
            damaged = damaged[: rng.randrange(len(damaged))]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RecordingWarning)
                rec = open_recording(bytes(damaged))
                got = list(rec.messages())
            assert len(got) <= len(written) + 1
            outcomes["ok"] += 1
        except RecordingError:
            outcomes["error"] += 1
    assert outcomes["error"] > 0 and outcomes["ok"] > 0
