"""The MCAP writer of every ``snake`` file: the records of the MCAP format, built for speed.

Same calls as ``mcap.writer.Writer`` (``start``, ``register_schema``, ``register_channel``,
``add_message``, ``add_attachment``, ``add_metadata``, ``finish``), same file structure (magic,
header, chunks each followed by its message indexes, attachments, metadata, data end, a summary
with schemas, channels, statistics, chunk/attachment/metadata indexes and summary offsets, the
footer with the summary CRC), and with ``per_topic=False, compression_level=3, background=False``
the same bytes (``tests/io/test_mcapwriter.py`` holds it to ``mcap.writer.Writer`` byte for
byte). The library's own record classes write every record except the hot two (messages and
message indexes), which are packed here with one ``struct`` call each. What is different:

* ``per_topic=True``: every channel gets chunks of its own, so a reader that wants one topic
  decompresses only that topic's chunks (``mcap`` readers skip chunks whose message index
  lacks the channel). Chunks of different topics then overlap in time, which the format
  allows; readers in log-time order merge them. Schemas and channels are written in the data
  section ahead of any chunk.
* zstd at ``compression_level`` (1 by default: faster than the library's 3 and, on these
  JSON numbers, no larger).
* ``background=True``: a finished chunk is compressed by one worker thread while the caller
  encodes the next (zstd and the CRC release the GIL), at most ``MAX_PENDING`` chunks in flight,
  so memory stays bounded by a few chunks. The worker does nothing else: each time it needs the
  GIL back it waits for the caller's switch interval (5 ms), so the records and the file writes
  are the caller's, in the order the chunks were finished (the same bytes as without the thread).
"""

from __future__ import annotations

import struct
import zlib
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
#: opcode, record length, channel id, sequence, log time, publish time (then the data)
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = _MESSAGE.size - 9  # record length without the data: 2 + 4 + 8 + 8
#: opcode, record length, channel id, byte length of the (log time, offset) pairs
_INDEX_HEAD = struct.Struct("<BQHI")
#: the same record head as a numpy structured dtype (packed, little-endian): the heads of a batch at once
_HEAD_FIELDS = [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"), ("log_time", "<u8"),
                ("publish_time", "<u8")]
#: chunks finished but not yet written, at most (the caller waits for the oldest beyond this)
MAX_PENDING = 2


class _Chunk:
    """Message records of one chunk being built: parts, size, per-channel index, time span."""

    __slots__ = ("parts", "size", "index", "start", "end", "messages")

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        #: channel → pieces of its message index, each flat (log_time, offset, log_time, offset, …): a
        #: list of ints (single messages) or a uint64 array (a batch)
        self.index: dict[int, list] = {}
        self.start = 0
        self.end = 0
        self.messages = 0

    def add_record(self, data: bytes) -> None:
        """A non-message record (schema, channel) inside the chunk."""
        self.parts.append(data)
        self.size += len(data)


class McapWriter:
    """Write one MCAP file to ``stream`` (see the module docstring for the options)."""

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 1 << 20, compression_level: int | None = 1,
                 per_topic: bool = True, background: bool = True, data_crc: bool = False) -> None:
        self._stream = stream
        #: ``data_crc``: the data end record carries the CRC-32 of the data section (magic included),
        #: as the MCAP format defines it, so a reader finds a flipped bit; without it 0 ("not computed"),
        #: as ``mcap.writer.Writer`` writes
        self._crc: int | None = 0 if data_crc else None
        self._chunk_size = chunk_size
        self._level = compression_level  # None: no compression
        if compression_level is not None:
            import zstandard

            self._zstd = zstandard.ZstdCompressor(level=compression_level)
        self._per_topic = per_topic
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-chunks") if background else None
        #: chunks being compressed: (chunk, its records, the worker's future of (data, CRC))
        self._pending: list[tuple[_Chunk, bytes, Future]] = []
        self._schemas: OrderedDict[int, Schema] = OrderedDict()
        self._channels: OrderedDict[int, Channel] = OrderedDict()
        self._chunks: dict[int, _Chunk] = {}  # per channel (per_topic) or the one shared chunk under key 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._stats = Statistics(message_count=0, schema_count=0, channel_count=0, attachment_count=0,
                                 metadata_count=0, chunk_count=0, message_start_time=0, message_end_time=0,
                                 channel_message_counts={})
        self._offset = 0  # bytes written to the stream so far (the stream may not be seekable)

    # -- the data section ---------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        if self._crc is not None:
            self._crc = zlib.crc32(data, self._crc)

    def _write_record(self, record: Any) -> int:
        """Write one record outside chunks; returns its offset."""
        self._drain()
        b = RecordBuilder()
        record.write(b)
        offset = self._offset
        self._write(b.end())
        return offset

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC)
        self._write_record(Header(profile, library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas[sid] = schema
        self._stats.schema_count += 1
        self._place(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._channels[cid] = channel
        self._stats.channel_count += 1
        self._place(channel)
        return cid

    def _place(self, record: Any) -> None:
        """Schemas and channels: ahead of every chunk (per topic) or in the shared chunk, as mcap does."""
        if self._per_topic:
            self._write_record(record)
            return
        b = RecordBuilder()
        record.write(b)
        self._chunk_for(0).add_record(b.end())
        self._maybe_finish(0)

    def _chunk_for(self, key: int) -> _Chunk:
        ch = self._chunks.get(key)
        if ch is None:
            ch = self._chunks[key] = _Chunk()
        return ch

    def _count(self, channel_id: int, lo: int, hi: int, n: int) -> None:
        """The statistics of n messages of a channel with log times in [lo, hi]."""
        st = self._stats
        if st.message_count == 0:
            st.message_start_time, st.message_end_time = lo, hi
        else:
            st.message_start_time = min(st.message_start_time, lo)
            st.message_end_time = max(st.message_end_time, hi)
        st.message_count += n
        counts = st.channel_message_counts
        counts[channel_id] = counts.get(channel_id, 0) + n

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self._add(channel_id, (log_time,), (data,), sequence, (publish_time,))

    def add_messages(self, channel_id: int, log_times, datas: list[bytes], first_sequence: int = 0) -> None:
        """Many messages of one channel (log time = publish time, sequences counting up): the same
        records as as many :meth:`add_message` calls, built without a Python step per message: the
        record heads of a chunk's share in one numpy structured array, the message index pairs in
        another, the records joined once (``log_times``: a list or an integer array)."""
        k = len(datas)
        if not k:
            return
        import numpy as np

        lt = np.asarray(log_times, dtype=np.uint64)
        if lt.shape != (k,):
            raise ValueError(f"{k} messages need {k} log times, got {lt.shape}")
        self._count(channel_id, int(lt.min()), int(lt.max()), k)
        key = channel_id if self._per_topic else 0
        fixed = _MESSAGE.size
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=k) + fixed
        ends = np.cumsum(sizes)  # end of record i, counted from the batch's first record
        lo = 0
        while lo < k:
            ch = self._chunk_for(key)
            base = int(ends[lo - 1]) if lo else 0  # batch bytes before record lo
            # the chunk closes after the first record that takes its size past the limit (as _add)
            hi = int(np.searchsorted(ends, self._chunk_size - ch.size + base, side="right")) + 1
            hi = min(hi, k)
            n = hi - lo
            heads = np.empty(n, dtype=np.dtype(_HEAD_FIELDS))
            heads["op"] = Opcode.MESSAGE
            heads["length"] = sizes[lo:hi] - 9
            heads["channel"] = channel_id
            heads["sequence"] = np.arange(first_sequence + lo, first_sequence + hi, dtype=np.uint64)
            heads["log_time"] = lt[lo:hi]
            heads["publish_time"] = lt[lo:hi]
            hb = memoryview(heads.tobytes())
            parts: list = [None] * (2 * n)
            parts[0::2] = [hb[i:i + fixed] for i in range(0, n * fixed, fixed)]
            parts[1::2] = datas[lo:hi]
            offsets = ends[lo:hi] - sizes[lo:hi] - base + ch.size
            pairs = np.empty((n, 2), dtype=np.uint64)
            pairs[:, 0] = lt[lo:hi]
            pairs[:, 1] = offsets
            seg = lt[lo:hi]
            a, b = int(seg.min()), int(seg.max())
            if ch.messages == 0:
                ch.start, ch.end = a, b
            else:
                ch.start, ch.end = min(ch.start, a), max(ch.end, b)
            ch.index.setdefault(channel_id, []).append(pairs.reshape(-1))
            ch.parts += parts  # joined once, when the chunk is finished
            ch.size += int(ends[hi - 1]) - base
            ch.messages += n
            lo = hi
            if ch.size > self._chunk_size:
                self._finish_chunk(key)

    def _add(self, channel_id: int, log_times, datas, first_sequence: int, publish_times) -> None:
        if not datas:
            return
        self._count(channel_id, min(log_times), max(log_times), len(datas))
        key = channel_id if self._per_topic else 0
        pack, op, fixed, limit = _MESSAGE.pack, Opcode.MESSAGE, _MESSAGE_FIXED, self._chunk_size
        seq = first_sequence
        ch = None
        for lt, pt, data in zip(log_times, publish_times, datas):
            if ch is None:  # a chunk and an index entry only when a message needs them
                ch = self._chunk_for(key)
                parts, pieces = ch.parts, ch.index.setdefault(channel_id, [])
                if not pieces or not isinstance(pieces[-1], list):
                    pieces.append([])
                idx = pieces[-1]
            if ch.messages == 0:
                ch.start = ch.end = lt
            elif lt < ch.start:
                ch.start = lt
            elif lt > ch.end:
                ch.end = lt
            idx.append(lt)
            idx.append(ch.size)
            head = pack(op, fixed + len(data), channel_id, seq, lt, pt)
            parts.append(head)
            parts.append(data)
            ch.size += len(head) + len(data)
            ch.messages += 1
            seq += 1
            if ch.size > limit:
                self._finish_chunk(key)
                ch = None

    def _maybe_finish(self, key: int) -> None:
        ch = self._chunks.get(key)
        if ch is not None and ch.size > self._chunk_size:
            self._finish_chunk(key)

    def _finish_chunk(self, key: int) -> None:
        ch = self._chunks.get(key)
        if ch is None or ch.messages == 0:
            return
        del self._chunks[key]
        self._stats.chunk_count += 1
        raw = b"".join(ch.parts)
        ch.parts = []
        if self._pool is None:
            self._emit(ch, raw, *self._compress(raw))
            return
        # the worker only compresses (and takes the CRC): two calls that release the GIL, nothing
        # else that needs it back, so it keeps up with a caller that holds the GIL while it encodes;
        # the records are written here, in the order the chunks were finished
        self._pending.append((ch, raw, self._pool.submit(self._compress, raw)))
        self._write_ready(MAX_PENDING)

    def _compress(self, raw: bytes) -> tuple[bytes, int]:
        """The chunk's data as stored (zstd, or as it is) and the CRC-32 of its records."""
        return (raw if self._level is None else self._zstd.compress(raw)), zlib.crc32(raw)

    def _write_ready(self, keep: int) -> None:
        """Write the finished chunks whose compression is done, oldest first; wait for the oldest
        while more than ``keep`` are in flight."""
        pending = self._pending
        while pending and (len(pending) > keep or pending[0][2].done()):
            ch, raw, fut = pending.pop(0)
            self._emit(ch, raw, *fut.result())

    def _emit(self, ch: _Chunk, raw: bytes, data: bytes, crc: int) -> None:
        """Write one chunk (``data``: its records ``raw`` compressed, ``crc``: their CRC-32) and its message indexes."""
        chunk = Chunk(compression="" if self._level is None else "zstd", data=data, message_start_time=ch.start,
                      message_end_time=ch.end, uncompressed_crc=crc, uncompressed_size=len(raw))
        b = RecordBuilder()
        chunk.write(b)
        rec = b.end()
        start = self._offset
        self._write(rec)
        index_start = self._offset
        offsets: dict[int, int] = {}
        parts = []
        pos = index_start
        for cid, pieces in ch.index.items():
            offsets[cid] = pos
            body = b"".join(struct.pack(f"<{len(p)}Q", *p) if isinstance(p, list) else p.astype("<u8").tobytes()
                            for p in pieces)
            head = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body))
            parts.append(head)
            parts.append(body)
            pos += len(head) + len(body)
        self._write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=ch.start, message_end_time=ch.end, chunk_start_offset=start, chunk_length=len(rec),
            message_index_offsets=offsets, message_index_length=pos - index_start, compression=chunk.compression,
            compressed_size=len(data), uncompressed_size=len(raw)))

    def _drain(self) -> None:
        """Write every finished chunk (before a record outside chunks)."""
        self._write_ready(0)

    def flush(self) -> None:
        """Finish the chunks in progress and write them out (a reader of a growing file sees them)."""
        for key in list(self._chunks):
            self._finish_chunk(key)
        self._drain()
        self._stream.flush()

    # -- chunks written elsewhere (snakecli.io.mcapfork) ---------------------------------------
    def chunk_records(self) -> tuple[list[ChunkIndex], Statistics]:
        """Finish every chunk and write it out; the chunk indexes (offsets from the start of this
        writer's stream) and the statistics of what was written. For a writer of chunks only
        (no :meth:`start`, no :meth:`finish`) whose records another writer adopts."""
        self.flush()
        return list(self._chunk_indexes), self._stats

    def adopt(self, stream: IO[bytes], size: int, chunk_indexes: list[ChunkIndex], stats: Statistics) -> None:
        """Copy ``size`` bytes of chunk records (and their message indexes) from ``stream`` (read
        from where it is) into this file, with their ``chunk_indexes`` and ``stats`` (as
        :meth:`chunk_records` gives them: offsets from their own stream's start)."""
        self._drain()
        base = self._offset
        left = size
        while left > 0:
            piece = stream.read(min(left, 1 << 20))
            if not piece:
                raise OSError(f"the chunk records end {left} bytes early")
            self._write(piece)
            left -= len(piece)
        for ci in chunk_indexes:
            ci.chunk_start_offset += base
            ci.message_index_offsets = {cid: off + base for cid, off in ci.message_index_offsets.items()}
            self._chunk_indexes.append(ci)
        self._stats.chunk_count += stats.chunk_count
        if stats.message_count:
            self._count(next(iter(stats.channel_message_counts)), stats.message_start_time, stats.message_end_time, 0)
            self._stats.message_count += stats.message_count
            counts = self._stats.channel_message_counts
            for cid, n in stats.channel_message_counts.items():
                counts[cid] = counts.get(cid, 0) + n

    # -- outside chunks -----------------------------------------------------------------------
    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        att = Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data)
        b = RecordBuilder()
        att.write(b)
        rec = b.end()
        self._drain()
        offset = self._offset
        self._write(rec)
        self._stats.attachment_count += 1
        self._attachment_indexes.append(AttachmentIndex(offset=offset, length=len(rec), create_time=create_time,
                                                        log_time=log_time, data_size=len(data), name=name,
                                                        media_type=media_type))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        b = RecordBuilder()
        Metadata(name=name, metadata=data).write(b)
        rec = b.end()
        self._drain()
        offset = self._offset
        self._write(rec)
        self._stats.metadata_count += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))

    def finish(self) -> None:
        """Write the last chunks, the data end, the summary and the footer (the stream stays open)."""
        try:
            for key in list(self._chunks):
                self._finish_chunk(key)
            self._drain()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
        self._write_record(DataEnd(self._crc or 0))
        summary_start = self._offset
        sb = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records) -> None:
            g0 = sb.count
            for r in records:
                r.write(sb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0, group_length=sb.count - g0))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [self._stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + sb.count
        for g in groups:
            g.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start if summary else 0, offsets_start), crc)
        self._write(summary)
        fb = RecordBuilder()
        Footer(summary_start=summary_start if summary else 0, summary_offset_start=offsets_start, summary_crc=crc).write(fb)
        self._write(fb.end())
        self._write(MAGIC)
