"""``--can-log FILE``: every frame on the bus, via python-can's writers (.asc, .blf, .log).

The writer is chosen by python-can from the suffix (``can.Logger``). Frames come from the
notifier thread (received, and own frames where the interface echoes them) and from the host's
own sends otherwise; a lock serialises both.
"""

from __future__ import annotations

import threading
from pathlib import Path

from snakecli.errors import InputError

SUFFIXES = (".asc", ".blf", ".log")


class CanLog:
    """A thread-safe python-can log writer (a ``can.Listener``)."""

    def __init__(self, path: str | Path) -> None:
        import can

        p = Path(path)
        if p.suffix.lower() not in SUFFIXES:
            raise InputError(f"--can-log {p}: use a .asc, .blf or .log file")
        p.parent.mkdir(parents=True, exist_ok=True)
        self.path = p
        self._writer = can.Logger(str(p))
        self._lock = threading.Lock()
        self._closed = False
        self.frames = 0

    def on_message_received(self, msg) -> None:
        with self._lock:
            if not self._closed:
                self._writer.on_message_received(msg)
                self.frames += 1

    def __call__(self, msg) -> None:
        self.on_message_received(msg)

    def log_tx(self, cob_id: int, data: bytes, timestamp: float) -> None:
        import can

        self.on_message_received(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False,
                                             timestamp=timestamp, is_rx=False))

    def stop(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.stop()

    # python-can's Listener protocol
    def on_error(self, exc: Exception) -> None:  # pragma: no cover - notifier error path
        pass
