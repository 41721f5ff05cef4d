"""Some topics of one MCAP file encoded by a forked child process while the caller encodes the rest.

Encoding JSON (orjson) holds Python's GIL, so a thread cannot share it; a process can. A writer
that owns whole topics (:meth:`snakecli.io.mcapfile.TrialWriter.fork`) starts one child with
``os.fork()``: the child sees the caller's arrays as they are (copy-on-write, nothing is sent), runs
``fill`` on the same :class:`~snakecli.io.mcapfile.TrialWriter` whose records now go to an
anonymous temporary file beside the output (unlinked from the start: nothing of it can stay
behind), and sends back only the chunk indexes and the statistics (a pickle through a pipe). The
caller, when it finishes the file, copies the child's chunk records in and indexes them
(:meth:`snakecli.io.mcapwriter.McapWriter.adopt`). Each topic's chunks hold the same messages as
one process would write (a topic's chunks depend only on its own messages); only where the
child's chunks sit in the file differs.

An error in the child (a full disk, an interrupt) is raised again in the caller when it joins; an
error in the caller kills the child. Where ``os.fork`` is missing or unsafe (not Linux), with
``SNAKE_NO_FORK=1``, or for small files, the caller encodes everything itself, as before.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

#: environment variable that keeps every topic in the calling process (any value but "", "0")
DISABLE = "SNAKE_NO_FORK"


def available() -> bool:
    """Whether a child process may encode topics here (Linux's fork; not turned off)."""
    if os.environ.get(DISABLE, "") not in ("", "0"):
        return False
    return hasattr(os, "fork") and sys.platform.startswith("linux")


class Child:
    """One forked child encoding ``topics`` of ``writer`` (see the module docstring)."""

    def __init__(self, topics: tuple[str, ...], folder: Path) -> None:
        self.topics = topics
        self._folder = folder
        self._tmp = None
        self._pid: int | None = None
        self._pipe: int | None = None

    def start(self, writer: Any, fill: Callable[[Any], None]) -> None:
        """Fork: the child runs ``fill(writer)`` (see the module docstring), the caller returns at once.
        SIGINT and SIGTERM wait until the fork is done (a handler raising inside ``os.fork`` would
        be lost); one that came meanwhile is acted on as this returns, with the child already
        known here, so that the caller's clean-up stops it."""
        from snakecli.io.files import signals_held

        self._tmp = tempfile.TemporaryFile(dir=self._folder)
        r, w = os.pipe()
        with signals_held():
            pid = os.fork()
            if pid == 0:  # the child: never returns into the caller's code
                code = 1
                try:
                    os.close(r)
                    code = _run_child(writer, self.topics, fill, self._tmp, w)
                finally:
                    os._exit(code)
            os.close(w)
            self._pid, self._pipe = pid, r

    def join(self, target: Any) -> None:
        """Wait for the child; copy its chunk records into ``target`` (a McapWriter), or raise its error."""
        chunks = bytearray()
        try:
            while True:
                piece = os.read(self._pipe, 1 << 16)
                if not piece:
                    break
                chunks += piece
        except BaseException:  # interrupted while waiting: the child goes too
            self.cancel()
            raise
        os.close(self._pipe)
        self._pipe = None
        _pid, status = os.waitpid(self._pid, 0)
        self._pid = None
        try:
            result = pickle.loads(bytes(chunks)) if chunks else ("died", os.waitstatus_to_exitcode(status))
            if result[0] == "error":
                raise result[1]
            if result[0] != "ok":
                raise RuntimeError(f"the process writing {', '.join(self.topics)} ended without a result "
                                   f"(exit status {result[1]})")
            _tag, size, indexes, stats = result
            self._tmp.seek(0)
            target.adopt(self._tmp, size, indexes, stats)
        finally:
            self._tmp.close()

    def cancel(self) -> None:
        """Stop the child (the caller failed): nothing of it stays."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            self._pid = None
        if self._pipe is not None:
            os.close(self._pipe)
            self._pipe = None
        if self._tmp is not None:
            self._tmp.close()


def _run_child(writer: Any, topics: tuple[str, ...], fill: Callable[[Any], None], tmp, pipe: int) -> int:
    """In the child: encode ``topics`` into ``tmp``, send (size, chunk indexes, statistics) or the error."""
    from snakecli.io.mcapwriter import McapWriter

    try:
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # the caller reports an interrupt, not the child
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        old = writer._writer
        writer._writer = McapWriter(tmp, chunk_size=old._chunk_size, compression_level=old._level,
                                    per_topic=True, background=True)
        writer._forked = {}
        writer._only = set(topics)
        fill(writer)
        indexes, stats = writer._writer.chunk_records()
        tmp.flush()
        result: tuple = ("ok", writer._writer._offset, indexes, stats)
        code = 0
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the caller
        try:
            pickle.dumps(exc)
            result = ("error", exc)
        except Exception:  # noqa: BLE001
            result = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"))
        code = 1
    data = pickle.dumps(result)
    view = memoryview(data)
    while view:
        view = view[os.write(pipe, view):]
    os.close(pipe)
    return code
