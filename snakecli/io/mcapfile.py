"""MCAP trial files: one writer wrapper and one reader, as the trial-file contract says (README, "Trial format").

Every file ``snake`` writes goes through :class:`TrialWriter` (header profile ``snake``,
JSON messages with ``jsonschema`` schemas, a ``snake`` metadata record, chunk indexes and a
summary; the records by :class:`snakecli.io.mcapwriter.McapWriter`, messages encoded by
orjson, numpy arrays directly). It is a context manager whose ``finish()`` always runs:

* ``atomic=True`` (plans, simulations, measurements): the file is written under a temporary
  name beside the target and moved into place only on success; on an exception nothing is
  left behind and an existing file of the same name is untouched. Each topic has chunks of
  its own, compressed in a worker thread: memory is bounded by a few chunks, and a reader of
  one topic decompresses only that topic's chunks.
* ``atomic=False`` (stream logs): written in place as it happens with small chunks shared by
  all topics; on an exception the file is still finished, so what was recorded stays readable.

:func:`open_mcap` reads one back and checks the contract (:class:`~snakecli.errors.TrialFormatError`);
with ``fields`` it keeps only the named fields of the named topics, as columns.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import orjson

from snakecli import __version__
from snakecli.errors import InputError, TrialFormatError
from snakecli.io import mcapscan
from snakecli.io.files import forget_temporary, temporary_file
from snakecli.io.mcapwriter import McapWriter

FORMAT = "snake/1"
PROFILE = "snake"
KINDS = ("plan", "simulation", "stream", "measurement")
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: ``snake`` metadata key: JSON {attachment name: hex SHA-256 of its bytes}, checked on reading
ATTACHMENTS_KEY = "attachments_sha256"
#: footer record: opcode, length, summary start, summary offset start, summary CRC
_FOOTER = struct.Struct("<BQQQI")
#: data end record: opcode, length, data section CRC
_DATA_END = struct.Struct("<BQI")


def sha256_of(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (for ``source_sha256``)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def utc_now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _json_default(obj: Any) -> Any:
    # numpy scalars and arrays without importing numpy here
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "item"):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


_ORJSON = orjson.OPT_SERIALIZE_NUMPY
#: samples encoded per block by the writers of long topics: memory holds one block of arrays, not the trial
BLOCK = 1024


def every(m: int, k: int):
    """Indices 0, k, 2k, … of m samples (a numpy array), always with the last one."""
    import numpy as np

    idx = np.arange(0, m, min(int(k), max(int(m), 1)))  # a step beyond the samples: the first and the last
    return idx if idx[-1] == m - 1 else np.append(idx, m - 1)


def dumps(msg: Mapping[str, Any]) -> bytes:
    """One message as compact JSON bytes (orjson; numpy arrays and scalars as they are, C-contiguous
    rows of a 2-D array included). NaN and infinities have no JSON form: they become null."""
    return orjson.dumps(msg, option=_ORJSON)


class TrialWriter:
    """Write one ``snake`` MCAP file.

    >>> with TrialWriter("x.mcap", kind="plan", metadata={"method": "two-level"}) as w:  # doctest: +SKIP
    ...     w.add_topic("/plan/task", "snake.plan.Task", TASK_SCHEMA)
    ...     w.write("/plan/task", 0.0, {"t": 0.0, ...})

    ``metadata`` values are converted to strings (dicts/lists to JSON). ``source`` names the
    file this one was derived from; its SHA-256 goes into ``source_sha256``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        kind: str,
        metadata: Mapping[str, Any] | None = None,
        source: str | os.PathLike | None = None,
        atomic: bool = True,
        chunk_size: int = 1 << 20,
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
        self.path = Path(path)
        self.kind = kind
        self.atomic = atomic
        self._meta: dict[str, str] = {
            "format": FORMAT,
            "kind": kind,
            "created": utc_now_iso(),
            "snakecli_version": __version__,
        }
        if source is not None:
            self._meta["source_sha256"] = sha256_of(source)
        for k, v in (metadata or {}).items():
            self._meta[k] = v if isinstance(v, str) else json.dumps(v, default=_json_default)
        folder = self.path.parent
        if not folder.exists():
            raise InputError(f"{self.path}: the folder {folder} does not exist; create it or choose another output")
        if not folder.is_dir():
            raise InputError(f"{self.path}: cannot write it: {folder} is not a folder")
        try:
            if atomic:  # registered: an interrupted command removes it even if this constructor is cut short
                fd, tmp = temporary_file(self.path)
                self._tmp: Path | None = tmp
                self._fh = os.fdopen(fd, "wb")
            else:
                self._fh = open(self.path, "wb")
                self._tmp = None
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write it ({exc.strerror or exc}); choose a folder you can write to") from None
        self._writer = McapWriter(self._fh, chunk_size=chunk_size, per_topic=atomic, background=atomic,
                                  data_crc=atomic)
        self._attached: dict[str, str] = {}
        self._writer.start(profile=PROFILE, library=f"snakecli {__version__}")
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._extra_meta: list[tuple[str, dict[str, str]]] = []
        self._finished = False
        #: topics a child process writes (:meth:`fork`), and, in such a child, the only topics it may write
        self._forked: dict[str, Any] = {}
        self._only: set[str] | None = None

    # -- building -------------------------------------------------------------------------
    def add_topic(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> int:
        """Register a topic with its JSON schema (idempotent)."""
        if topic in self._channels:
            return self._channels[topic]
        sid = self._writer.register_schema(
            name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode()
        )
        cid = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._channels[topic] = cid
        self._seq[topic] = 0
        return cid

    def write(self, topic: str, t: float, msg: Mapping[str, Any], *, log_time_ns: int | None = None) -> None:
        """Write one message. ``log_time`` defaults to ``t`` in integer nanoseconds."""
        ns = int(round(t * 1e9)) if log_time_ns is None else int(log_time_ns)
        self._mine(topic)
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        self._writer.add_message(self._channels[topic], log_time=ns, data=dumps(msg), publish_time=ns, sequence=seq)

    def write_raw(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Write pre-encoded JSON bytes (hot loops that build many messages)."""
        self._mine(topic)
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        self._writer.add_message(self._channels[topic], log_time=log_time_ns, data=data, publish_time=log_time_ns, sequence=seq)

    def write_raw_many(self, topic: str, log_times_ns: list[int], datas: list[bytes]) -> None:
        """Many pre-encoded messages of one topic at once (log time = publish time)."""
        self._mine(topic)
        seq = self._seq[topic]
        self._seq[topic] = seq + len(datas)
        self._writer.add_messages(self._channels[topic], log_times_ns, datas, seq)

    def _mine(self, topic: str) -> None:
        if topic in self._forked or (self._only is not None and topic not in self._only):
            raise RuntimeError(f"{topic} is written by another process of this file")

    def fork(self, topics: tuple[str, ...], fill, *, worth: bool = True) -> bool:
        """Let a child process write ``topics`` (registered, none written yet) by ``fill(self)``
        while the caller goes on with the others (:mod:`snakecli.io.mcapfork`); joined when the
        file is finished. Where that is not possible, or not ``worth`` it, ``fill`` runs here and
        now. Returns whether a child writes them."""
        from snakecli.io import mcapfork

        if not (worth and self.atomic and mcapfork.available()) or self._only is not None:
            fill(self)
            return False
        self._writer._drain()  # no chunk of the worker thread in flight across the fork
        self._fh.flush()
        child = mcapfork.Child(tuple(topics), self.path.parent)
        for topic in topics:
            self._forked[topic] = child  # known before it starts: an error from here on stops it
        child.start(self, fill)
        return True

    def _join_children(self, success: bool) -> None:
        children = list(dict.fromkeys(self._forked.values()))
        self._forked = {}
        error: BaseException | None = None
        for child in children:
            if success and error is None:
                try:
                    child.join(self._writer)
                except BaseException as exc:  # noqa: BLE001 - raised below, once every child is gone
                    error = exc
            else:
                child.cancel()
        if error is not None:
            raise error

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        """Attach ``data``; its SHA-256 goes into the ``snake`` record's ``attachments_sha256``."""
        self._writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)
        self._attached[name] = hashlib.sha256(data).hexdigest()
        self._meta[ATTACHMENTS_KEY] = json.dumps(self._attached, sort_keys=True)

    def set_metadata(self, key: str, value: Any) -> None:
        """Add or change a key of the ``snake`` metadata record (written at finish)."""
        self._meta[key] = value if isinstance(value, str) else json.dumps(value, default=_json_default)

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Another metadata record (e.g. ``snake.summary``); values become strings."""
        rec = {k: (v if isinstance(v, str) else json.dumps(v, default=_json_default)) for k, v in data.items()}
        self._extra_meta.append((name, rec))

    # -- finishing ------------------------------------------------------------------------
    def finish(self, *, success: bool = True) -> None:
        if self._finished:
            return
        self._finished = True
        try:
            if self._forked:
                self._join_children(success)
            self._writer.add_metadata("snake", self._meta)
            for name, rec in self._extra_meta:
                self._writer.add_metadata(name, rec)
            self._writer.finish()
        except BaseException:
            # a chunk the worker thread could not write surfaces here: an atomic file is dropped
            if self._tmp is not None:
                self._fh.close()
                self._tmp.unlink(missing_ok=True)
                forget_temporary(self._tmp)
            raise
        finally:
            self._fh.close()
        if self._tmp is not None:
            try:
                if success:
                    os.replace(self._tmp, self.path)
                else:
                    self._tmp.unlink(missing_ok=True)
            finally:
                forget_temporary(self._tmp)

    def abort(self) -> None:
        """Drop an atomic file (nothing is left); finish a non-atomic one."""
        self.finish(success=not self.atomic)

    def __enter__(self) -> "TrialWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finish(success=True)
        else:
            self.abort()


@dataclass
class McapFile:
    """A ``snake`` MCAP file read into memory: metadata, attachments and decoded messages.

    ``messages`` holds whole messages (dicts) of the topics read without ``fields``;
    ``columns`` the fields asked for, one list per field (None where a message lacks it).
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    messages: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    log_times: dict[str, list[int]] = field(default_factory=dict)
    columns: dict[str, dict[str, list[Any]]] = field(default_factory=dict)

    @property
    def snake(self) -> dict[str, str]:
        return self.metadata["snake"]

    @property
    def kind(self) -> str:
        return self.snake["kind"]

    def _missing(self, name: str) -> TrialFormatError:
        return TrialFormatError(f"{self.path}: topic {name} is missing (kind {self.kind})")

    def topic(self, name: str) -> list[dict[str, Any]]:
        try:
            return self.messages[name]
        except KeyError:
            raise self._missing(name) from None

    def column(self, topic: str, name: str) -> list[Any]:
        """One field of every message of ``topic`` (read with ``fields``), in file order."""
        try:
            return self.columns[topic][name]
        except KeyError:
            raise self._missing(topic) from None


#: the largest |time| of a message in a trial, simulation or measurement, s (a year: more than any
#: trial's bounds.max_duration_s allows, and than a recording's time stamps may span)
MAX_TIME_S = 3.2e7


def _plain_numbers(col: list, width: int | None) -> bool:
    """Whether every value of ``col`` is a plain int or float (no bool), or with ``width`` a list of
    ``width`` of them: the column-wide test of :func:`finite_column`, by the values' types at once."""
    import itertools

    if width is None:
        return set(map(type, col)) <= {int, float}
    return (set(map(type, col)) <= {list} and set(map(len, col)) <= {width}
            and set(map(type, itertools.chain.from_iterable(col))) <= {int, float})


def finite_column(f: "McapFile", topic: str, name: str, width: int | None = None, limit: float | None = None):
    """Field ``name`` of every ``topic`` message (read with ``fields``) as a float array — (n,), or
    (n, width) of lists of ``width`` numbers — refusing a message that lacks it, holds null, the
    wrong shape, a number that is not finite (NaN, ±inf, beyond 1.8e308) or beyond ±``limit`` with
    a :class:`TrialFormatError` naming the message (1-based, in file order)."""
    import numpy as np

    col = f.column(topic, name)
    what = "a number" if width is None else f"a list of {width} numbers"
    if not _plain_numbers(col, width):  # message by message only then: the first one at fault
        for k, v in enumerate(col):
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) if width is None else (
                isinstance(v, list) and len(v) == width
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))
            if not ok:
                raise TrialFormatError(f"{f.path}: {topic} message {k + 1}: {name} must be {what}, got {_short(v)}")
    with np.errstate(all="ignore"):
        a = np.array(col, dtype=float).reshape((len(col),) if width is None else (len(col), width))
    bad = ~np.isfinite(a) if width is None else ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise TrialFormatError(f"{f.path}: {topic} message {k + 1}: {name} is not finite ({_short(col[k])})")
    if limit is not None:
        far = ~(np.abs(a) <= limit) if width is None else ~np.all(np.abs(a) <= limit, axis=1)
        if far.any():
            k = int(np.argmax(far))
            raise TrialFormatError(f"{f.path}: {topic} message {k + 1}: {name} {_short(col[k])} is beyond "
                                   f"±{limit:g}; the file is damaged")
    return a


def _short(v: Any) -> str:
    from snakecli.io.yamlsafe import quote

    return "null" if v is None else quote(v, 80)


def open_mcap(path: str | os.PathLike, *, kind: str | tuple[str, ...] | None = None,
              topics: list[str] | None = None, fields: Mapping[str, Sequence[str]] | None = None) -> McapFile:
    """Read a ``snake`` MCAP file and check the contract; ``kind`` restricts what is accepted.

    ``topics``: read only these topics' messages (whole, into ``messages``); ``fields``: topic →
    field names, read only these topics and keep only these fields (into ``columns``, streamed:
    a message is decoded and dropped, so memory holds the columns, not the messages). Only
    the chunks that hold a wanted topic are decompressed.
    """
    p = Path(path)
    if not p.exists():
        raise TrialFormatError(f"{p}: no such file")
    try:
        with open(p, "rb") as fh:
            magic = fh.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                what = "it is empty" if not magic else "it does not start with the MCAP magic bytes"
                raise TrialFormatError(f"{p}: not an MCAP file ({what}); expected a file written by snake")
            size = check_crcs(p, fh)
            msgs: dict[str, list[dict[str, Any]]] = {}
            times: dict[str, list[int]] = {}
            cols: dict[str, dict[str, list[Any]]] = {}
            wanted = None if topics is None and fields is None else list(topics or []) + list(fields or {})

            def take(tp: str, log_times: list[int], datas: list[bytes]) -> None:
                """One chunk's messages of one topic: decoded in one orjson call, kept whole or as columns."""
                try:
                    decoded = orjson.loads(b"[" + b",".join(datas) + b"]")
                except orjson.JSONDecodeError:
                    decoded = [orjson.loads(d) for d in datas]  # the message at fault raises, as one by one
                if fields is not None and tp in fields:
                    c = cols.get(tp)
                    if c is None:
                        c = cols[tp] = {name: [] for name in fields[tp]}
                    if not all(isinstance(d, dict) for d in decoded):
                        raise TrialFormatError(f"{p}: a {tp} message is not a JSON object")
                    for name in fields[tp]:
                        c[name].extend([d.get(name) for d in decoded])
                else:
                    msgs.setdefault(tp, []).extend(decoded)
                times.setdefault(tp, []).extend(log_times)

            try:  # the fast route (snakecli.io.mcapscan); the mcap library for what it does not handle
                found, chunks = mcapscan.scan(fh, size)
                metadata, attachments = found.metadata, found.attachments
                if found.profile != PROFILE:
                    raise TrialFormatError(f"{p}: not a snake file (MCAP profile {found.profile!r}, expected 'snake')")
                _check_snake(p, metadata, kind)  # before any message is read
                _check_attachments(p, metadata["snake"], attachments)
                mcapscan.messages(fh, found, chunks, None if wanted is None else set(wanted), take)
            except (mcapscan.Unsupported, struct.error, UnicodeDecodeError, IndexError):
                msgs.clear(), times.clear(), cols.clear()
                from mcap.reader import make_reader  # the library's reader: only where ours does not read

                fh.seek(0)
                reader = make_reader(fh, validate_crcs=True)
                header = reader.get_header()
                if header.profile != PROFILE:
                    raise TrialFormatError(f"{p}: not a snake file (MCAP profile {header.profile!r}, expected 'snake')")
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                _check_snake(p, metadata, kind)  # before any message is read
                attachments = {a.name: a.data for a in reader.iter_attachments()}
                _check_attachments(p, metadata["snake"], attachments)
                for _schema, channel, message in reader.iter_messages(topics=wanted, log_time_order=False):
                    take(channel.topic, [message.log_time], [message.data])
    except TrialFormatError:
        raise
    except Exception as exc:  # mcap raises a variety of errors on truncated / foreign files
        raise TrialFormatError(f"{p}: cannot read as MCAP: {exc}") from exc
    return McapFile(path=p, metadata=metadata, attachments=attachments, messages=msgs, log_times=times, columns=cols)


def check_crcs(p: Path, fh) -> int:
    """The MCAP CRCs outside chunks (chunks are checked as they are read): the summary's (footer)
    and the data section's (data end record, which ``snake`` writes for every file but stream logs),
    where not 0 ("not computed"). A flipped bit is a :class:`TrialFormatError`, not another trial.
    Returns the file's size."""
    size = fh.seek(0, os.SEEK_END)
    foot_at = size - len(MCAP_MAGIC) - _FOOTER.size
    if foot_at < len(MCAP_MAGIC):
        raise TrialFormatError(f"{p}: cut short ({size} bytes): no MCAP footer; the file is incomplete")
    fh.seek(foot_at)
    tail = fh.read(_FOOTER.size + len(MCAP_MAGIC))
    op, length, summary_start, _offsets_start, summary_crc = _FOOTER.unpack(tail[: _FOOTER.size])
    if op != 0x02 or length != _FOOTER.size - 9 or tail[_FOOTER.size:] != MCAP_MAGIC:
        raise TrialFormatError(f"{p}: no MCAP footer at its end; the file is cut short or damaged")
    if not (summary_start == 0 or len(MCAP_MAGIC) < summary_start <= foot_at):
        raise TrialFormatError(f"{p}: its MCAP footer points outside the file; the file is damaged")
    if summary_crc != 0 and summary_start != 0:
        fh.seek(summary_start)
        crc = _crc_of(fh, foot_at - summary_start)
        crc = zlib.crc32(tail[: _FOOTER.size - 4], crc)
        if crc != summary_crc:
            raise TrialFormatError(f"{p}: the MCAP summary fails its CRC check; the file is damaged")
    end_at = (summary_start or foot_at) - _DATA_END.size
    if end_at < len(MCAP_MAGIC):
        raise TrialFormatError(f"{p}: no MCAP data end record; the file is damaged")
    fh.seek(end_at)
    op, length, data_crc = _DATA_END.unpack(fh.read(_DATA_END.size))
    if op != 0x0F or length != 4:
        raise TrialFormatError(f"{p}: no MCAP data end record before its summary; the file is damaged")
    if data_crc != 0:
        fh.seek(0)
        if _crc_of(fh, end_at) != data_crc:
            raise TrialFormatError(f"{p}: the MCAP data section fails its CRC check; the file is damaged")
    return size


def _crc_of(fh, n: int, crc: int = 0) -> int:
    while n > 0:
        block = fh.read(min(n, 1 << 22))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        n -= len(block)
    return crc


def _check_attachments(p: Path, meta: dict[str, str], attachments: dict[str, bytes]) -> None:
    """Each attachment's bytes against its SHA-256 in ``attachments_sha256`` (files before the key: none)."""
    if ATTACHMENTS_KEY not in meta:
        return
    try:
        want = json.loads(meta[ATTACHMENTS_KEY])
        if not isinstance(want, dict):
            raise ValueError
    except ValueError:
        raise TrialFormatError(f"{p}: metadata snake.{ATTACHMENTS_KEY} is not a JSON object") from None
    for name, digest in want.items():
        if name not in attachments:
            raise TrialFormatError(f"{p}: attachment {name} is missing (snake.{ATTACHMENTS_KEY} names it)")
        if hashlib.sha256(attachments[name]).hexdigest() != digest:
            raise TrialFormatError(f"{p}: attachment {name} was changed after the file was written (its SHA-256 "
                                   f"differs from snake.{ATTACHMENTS_KEY}); plan again from the profile and path")


def _check_snake(p: Path, metadata: dict[str, dict[str, str]], kind: str | tuple[str, ...] | None) -> None:
    """The ``snake`` metadata record: present, of our format, of an accepted kind."""
    if "snake" not in metadata:
        raise TrialFormatError(f"{p}: no 'snake' metadata record; not written by snake")
    meta = metadata["snake"]
    if meta.get("format") != FORMAT:
        raise TrialFormatError(f"{p}: format {meta.get('format')!r} is not supported (expected {FORMAT!r})")
    if kind is not None:
        kinds = (kind,) if isinstance(kind, str) else tuple(kind)
        if meta.get("kind") not in kinds:
            raise TrialFormatError(
                f"{p}: is a {meta.get('kind')!r} file, expected {' or '.join(repr(k) for k in kinds)}"
            )
