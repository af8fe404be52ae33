"""Interoperability: an independent reader written from the MCAP spec sees the same file."""

from __future__ import annotations

import json

import pytest
from mcap.reader import make_reader

from tests.record.mcap_spec_reader import MAGIC, read_mcap
from twin.record import schemas
from twin.record.writer import available_compressions, encode_json


@pytest.mark.parametrize("compression", available_compressions())
def test_spec_reader_matches_mcap_library(tmp_path, sample_writer, compression):
    path = tmp_path / f"run-{compression}.mcap"
    written = sample_writer(path, steps=6, compression=compression, chunk_size=4096)
    data = path.read_bytes()
    spec = read_mcap(data)

    with open(path, "rb") as f:
        reader = make_reader(f)  # the mcap library's seeking (indexed) reader
        lib = [(ch.topic, m.log_time, m.data) for _s, ch, m in reader.iter_messages()]
        lib_metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        lib_attachments = [(a.name, a.media_type, a.data) for a in reader.iter_attachments()]
        summary = reader.get_summary()

    assert spec.topic_messages() == lib
    assert lib == [(topic, t, encode_json(message)) for topic, message, t in written]
    assert spec.metadata == lib_metadata == [("twin.run", {"model": "arm-3seg", "seed": "7"})]
    assert spec.attachments == lib_attachments
    assert summary is not None and summary.statistics is not None
    assert spec.statistics_message_count == summary.statistics.message_count == len(written)
    expected = {"none": ""}.get(compression, compression)
    assert spec.chunk_compressions and set(spec.chunk_compressions) == {expected}
    if compression != "none":
        assert len(spec.chunk_compressions) > 1  # the test really spans several chunks


def test_spec_reader_sees_json_channels_with_shipped_schemas(sample_bytes):
    data, _ = sample_bytes(steps=2)
    spec = read_mcap(data)
    names = [r[0] for r in spec.records]
    assert names[0] == "Header" and names[-1] == "Footer"
    assert names.index("DataEnd") < names.index("Footer")
    for sid, topic, encoding, _meta in spec.channels.values():
        name, schema_encoding, schema_data = spec.schemas[sid]
        assert (encoding, schema_encoding) == ("json", "jsonschema")
        assert name == schemas.schema_for_topic(topic)
        assert json.loads(schema_data) == schemas.load_schema(name)


@pytest.mark.parametrize(
    "mutate",
    [
        lambda d: d[:-1],  # no trailing magic
        lambda d: d[:8] + b"\x02" + d[9:],  # first record is not a Header
        lambda d: d[:-30] + MAGIC,  # summary/footer damaged
    ],
)
def test_spec_reader_rejects_malformed_files(sample_bytes, mutate):
    data, _ = sample_bytes(steps=1)
    with pytest.raises(ValueError):
        read_mcap(mutate(data))
