"""The fast reader of ``open_mcap`` (``snakecli.io.mcapscan``) against the ``mcap`` library's reader:
the same metadata, attachments, messages and log times, topic by topic, on files of our writer
(every layout it makes) and of the library's own writer (channels inside chunks, no compression,
lz4); and the library's route taken for what the fast one does not read."""

from __future__ import annotations

import io
import json

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
import mcap.reader
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from snakecli.io import mcapfile, mcapscan
from snakecli.io.mcapfile import FORMAT, PROFILE, TrialWriter, open_mcap


def library_view(path):
    """What the mcap library reads: metadata, attachments, and per topic (log times, messages)."""
    with open(path, "rb") as fh:
        r = make_reader(fh, validate_crcs=True)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        att = {a.name: a.data for a in r.iter_attachments()}
        per: dict[str, tuple[list[int], list]] = {}
        for _s, ch, m in r.iter_messages(log_time_order=False):
            got = per.setdefault(ch.topic, ([], []))
            got[0].append(m.log_time)
            got[1].append(orjson.loads(m.data))
    return meta, att, per


def assert_same(path, *, fast=True, monkeypatch=None):
    if fast:  # the library's reader must not be needed
        monkeypatch.setattr(mcap.reader, "make_reader", lambda *a, **k: pytest.fail("fell back to the library"))
    f = open_mcap(path)
    meta, att, per = library_view(path)
    assert f.metadata == meta and f.attachments == att
    assert set(f.messages) == set(per)
    for tp, (times, msgs) in per.items():
        # per topic, file order (what both readers give without log-time ordering)
        assert f.log_times[tp] == times and f.messages[tp] == msgs
    return f


def _trial(path, topics, chunk_size, atomic=True):
    with TrialWriter(path, kind="plan", metadata={"method": "x"}, chunk_size=chunk_size, atomic=atomic) as w:
        w.attach("a.txt", "text/plain", b"attached bytes")
        for i, (count, width) in enumerate(topics):
            tp = f"/t{i}"
            w.add_topic(tp, "s", {"type": "object"})
            w.write_raw_many(tp, [10**9 + 7 * k for k in range(count)],
                             [orjson.dumps({"t": k, "v": [k * 0.5] * width}) for k in range(count)])
            w.write(tp, 99.0, {"t": -1, "last": True})
        w.add_metadata("extra", {"k": "v"})


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 600), st.integers(0, 40)), min_size=1, max_size=4),
       st.sampled_from([300, 4096, 1 << 20]), st.booleans())
def test_our_files_read_as_the_library_reads_them(tmp_path_factory, topics, chunk_size, atomic):
    p = tmp_path_factory.mktemp("scan") / "x.mcap"
    _trial(p, topics, chunk_size, atomic)
    with pytest.MonkeyPatch.context() as mp:
        assert_same(p, monkeypatch=mp)


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
def test_the_library_writers_layout_reads_the_same(tmp_path, compression, monkeypatch):
    """Channels and schemas inside the chunks, several topics per chunk, small chunks."""
    p = tmp_path / "lib.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, chunk_size=500, compression=compression)
        w.start(profile=PROFILE, library="t")
        w.add_metadata("snake", {"format": FORMAT, "kind": "plan"})
        sid = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
        cids = [w.register_channel(topic=f"/c{i}", message_encoding="json", schema_id=sid) for i in range(3)]
        for k in range(200):
            w.add_message(cids[k % 3], log_time=1000 + k, data=json.dumps({"k": k}).encode(), publish_time=1000 + k)
        w.add_attachment(create_time=0, log_time=0, name="x.bin", media_type="a/b", data=b"\x00\x01")
        w.finish()
    f = assert_same(p, monkeypatch=monkeypatch)
    assert [m["k"] for m in f.messages["/c1"]] == list(range(1, 200, 3))


def test_fields_and_topics_keep_only_what_is_asked(tmp_path, monkeypatch):
    p = tmp_path / "x.mcap"
    _trial(p, [(50, 3), (20, 2)], 4096)
    monkeypatch.setattr(mcap.reader, "make_reader", lambda *a, **k: pytest.fail("fell back to the library"))
    f = open_mcap(p, fields={"/t0": ("t", "last")})
    assert set(f.columns) == {"/t0"} and not f.messages
    assert f.columns["/t0"]["t"] == list(range(50)) + [-1]
    assert f.columns["/t0"]["last"] == [None] * 50 + [True]
    g = open_mcap(p, topics=["/t1"])
    assert set(g.messages) == {"/t1"} and len(g.messages["/t1"]) == 21


def test_what_the_fast_reader_does_not_read_goes_to_the_library(tmp_path):
    """lz4 chunks (the fast reader has zstd and none): the library reads them, with the same result."""
    pytest.importorskip("lz4")
    p = tmp_path / "lz4.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, compression=CompressionType.LZ4)
        w.start(profile=PROFILE, library="t")
        w.add_metadata("snake", {"format": FORMAT, "kind": "plan"})
        sid = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/a", message_encoding="json", schema_id=sid)
        for k in range(10):
            w.add_message(cid, log_time=k, data=b'{"k":%d}' % k, publish_time=k)
        w.finish()
    with open(p, "rb") as fh:
        found, chunks = mcapscan.scan(fh, p.stat().st_size)
        with pytest.raises(mcapscan.Unsupported, match="lz4"):
            mcapscan.messages(fh, found, chunks, None, lambda *a: None)
    assert_same(p, fast=False)


def test_a_flipped_bit_in_a_chunk_is_still_a_damaged_file(tmp_path):
    """A stream log has no data-section CRC: the chunk's own CRC catches the bit (the library's verdict)."""
    p = tmp_path / "x.mcap"
    _trial(p, [(300, 4)], 1 << 20, atomic=False)
    with open(p, "rb") as fh:
        _found, chunks = mcapscan.scan(fh, p.stat().st_size)
    offset, length = chunks[0][:2]
    data = bytearray(p.read_bytes())
    data[offset + length // 2] ^= 0x01
    p.write_bytes(bytes(data))
    with pytest.raises(mcapfile.TrialFormatError, match="x.mcap"):
        open_mcap(p)
