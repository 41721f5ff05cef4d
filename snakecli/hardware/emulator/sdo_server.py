"""SDO server protocol (CiA 301) for one emulated node (pure).

Expedited and segmented download and upload; block transfer is refused with 0x05040001.
Access, length and range checks live in the node's object dictionary (``read`` / ``write``
callables raising :class:`SdoAbort`); this module only speaks the protocol.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Callable

from snakecli.hardware.epos2 import objects as ob


class SdoAbort(Exception):
    """Raised by the dictionary to abort a transfer with ``code``."""

    def __init__(self, code: int) -> None:
        super().__init__(ob.abort_text(code))
        self.code = code


def abort_frame(index: int, sub: int, code: int) -> bytes:
    """The 8-byte abort response.

    >>> abort_frame(0x6060, 0, 0x06090030).hex()
    '8060600030000906'
    """
    return struct.pack("<BHBI", 0x80, index, sub, code)


@dataclass
class _Transfer:
    kind: str  # "download" or "upload"
    index: int
    sub: int
    data: bytearray
    toggle: int = 0
    size: int | None = None


class SdoServer:
    """One node's SDO server.

    Args:
        read: ``(index, sub) -> bytes``; raises :class:`SdoAbort`.
        write: ``(index, sub, data: bytes, size_indicated: bool) -> None``; raises :class:`SdoAbort`.
    """

    def __init__(self, read: Callable[[int, int], bytes], write: Callable[[int, int, bytes, bool], None]) -> None:
        self._read = read
        self._write = write
        self._xfer: _Transfer | None = None

    def handle(self, data: bytes) -> bytes | None:
        """Answer one request frame (8 bytes); ``None`` when no answer is due (client abort)."""
        if len(data) != 8:
            self._xfer = None
            return abort_frame(0, 0, ob.ABORT_BAD_COMMAND)
        cmd = data[0]
        ccs = cmd >> 5
        if ccs == 4:  # abort from the client
            self._xfer = None
            return None
        if ccs in (1, 2):
            index, sub = struct.unpack_from("<HB", data, 1)
            try:
                return self._initiate_download(cmd, index, sub, data) if ccs == 1 else self._initiate_upload(index, sub)
            except SdoAbort as exc:
                self._xfer = None
                return abort_frame(index, sub, exc.code)
        if ccs in (0, 3):
            x = self._xfer
            if x is None or (x.kind == "download") != (ccs == 0):
                self._xfer = None
                return abort_frame(0 if x is None else x.index, 0 if x is None else x.sub, ob.ABORT_BAD_COMMAND)
            toggle = (cmd >> 4) & 1
            if toggle != x.toggle:
                self._xfer = None
                return abort_frame(x.index, x.sub, 0x05030000)  # toggle bit not alternated
            try:
                return self._download_segment(x, cmd, data) if ccs == 0 else self._upload_segment(x)
            except SdoAbort as exc:
                self._xfer = None
                return abort_frame(x.index, x.sub, exc.code)
        self._xfer = None
        index, sub = struct.unpack_from("<HB", data, 1)
        return abort_frame(index, sub, ob.ABORT_BAD_COMMAND)  # block transfers and unknown commands

    # -- download (client writes) -----------------------------------------------------------------
    def _initiate_download(self, cmd: int, index: int, sub: int, data: bytes) -> bytes:
        expedited = bool(cmd & 0x02)
        size_indicated = bool(cmd & 0x01)
        if expedited:
            n = (cmd >> 2) & 0x03 if size_indicated else 0
            payload = bytes(data[4:8 - n])
            self._write(index, sub, payload, size_indicated)
            self._xfer = None
        else:
            size = struct.unpack_from("<I", data, 4)[0] if size_indicated else None
            self._xfer = _Transfer("download", index, sub, bytearray(), 0, size)
        return struct.pack("<BHBI", 0x60, index, sub, 0)

    def _download_segment(self, x: _Transfer, cmd: int, data: bytes) -> bytes:
        n = (cmd >> 1) & 0x07
        x.data += data[1:8 - n]
        reply = bytes([0x20 | (x.toggle << 4)]) + bytes(7)
        x.toggle ^= 1
        if cmd & 0x01:
            self._xfer = None
            if x.size is not None and x.size != len(x.data):
                raise SdoAbort(ob.ABORT_LENGTH)
            self._write(x.index, x.sub, bytes(x.data), True)
        return reply

    # -- upload (client reads) ----------------------------------------------------------------
    def _initiate_upload(self, index: int, sub: int) -> bytes:
        value = self._read(index, sub)
        if len(value) <= 4:
            n = 4 - len(value)
            self._xfer = None
            return struct.pack("<BHB", 0x43 | (n << 2), index, sub) + value + bytes(n)
        self._xfer = _Transfer("upload", index, sub, bytearray(value), 0, len(value))
        return struct.pack("<BHBI", 0x41, index, sub, len(value))

    def _upload_segment(self, x: _Transfer) -> bytes:
        chunk = bytes(x.data[:7])
        del x.data[:7]
        last = not x.data
        n = 7 - len(chunk)
        reply = bytes([(x.toggle << 4) | (n << 1) | (1 if last else 0)]) + chunk + bytes(n)
        x.toggle ^= 1
        if last:
            self._xfer = None
        return reply
