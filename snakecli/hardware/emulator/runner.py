"""The emulated EPOS2 nodes on a python-can ``virtual`` bus, in a thread, in real time.

Every frame the host sends is given a bus time by :class:`~snakecli.hardware.bustime.BusClock`
(frame bits at the bitrate, worst-case stuffing): a node sees it when it would have ended on a
real bus, and the nodes' answers are put on the virtual bus only when their modelled frame
has ended. So latencies and bus load are those of the modelled bitrate, not of Python.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time

import can

from snakecli.hardware.bustime import BusClock
from snakecli.hardware.emulator.faults import NodeFaults
from snakecli.hardware.emulator.node import EmulatedEpos2


class EmulatorRunner:
    """Run emulated nodes on a virtual channel until :meth:`stop`.

    Args:
        node_ids: the nodes to emulate.
        channel: python-can virtual channel name (the host opens the same one).
        bitrate: modelled bitrate, bit/s.
        counts_per_turn: encoder resolution of every node, qc per turn.
        faults: injected faults by node id.
    """

    def __init__(self, node_ids: tuple[int, ...], *, channel: str, bitrate: int = 1_000_000,
                 counts_per_turn: int = 2000, faults: dict[int, NodeFaults] | None = None) -> None:
        faults = faults or {}
        self.nodes = {n: EmulatedEpos2(n, counts_per_turn=counts_per_turn, faults=faults.get(n)) for n in node_ids}
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.clock = BusClock(bitrate)
        self._t0 = time.monotonic()
        self._pending: list[tuple[float, int, int, bytes]] = []  # by time ready
        self._out: list[tuple[float, int, int, bytes]] = []  # by modelled end of frame
        self._seq = itertools.count()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="epos2-emulator", daemon=True)
        self.error: BaseException | None = None

    def now(self) -> float:
        """Emulator time, s since the runner was made."""
        return time.monotonic() - self._t0

    def start(self) -> "EmulatorRunner":
        t = self.now()
        for node in self.nodes.values():
            self._queue(node.boot(t))
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.bus.shutdown()

    def __enter__(self) -> "EmulatorRunner":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _queue(self, outs: list[tuple[float, int, bytes]]) -> None:
        for t_ready, cob, data in outs:
            heapq.heappush(self._pending, (t_ready, next(self._seq), cob, data))

    def _transmit_ready(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            t_ready, seq, cob, data = heapq.heappop(self._pending)
            heapq.heappush(self._out, (self.clock.transmit(t_ready, len(data)), seq, cob, data))

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # pragma: no cover - surfaced through .error
            self.error = exc

    def _loop(self) -> None:
        nodes = list(self.nodes.values())
        while not self._stop.is_set():
            now = self.now()
            wait = 0.0005
            if self._out:
                wait = min(wait, max(0.0, self._out[0][0] - now))
            if self._pending:
                wait = min(wait, max(0.0, self._pending[0][0] - now))
            msg = self.bus.recv(timeout=wait)
            with self._lock:
                # one frame per pass, then the nodes' own events and outputs: draining a burst
                # first would hold back the TPDOs answering the SYNCs inside it, and the host
                # (which time-stamps feedback on arrival) would see a drive that lags its count
                if msg is not None and not msg.is_error_frame:
                    self._deliver(nodes, msg)
                now = self.now()
                for node in nodes:
                    e = node.next_event()
                    if e is not None and e <= now:
                        self._queue(node.advance(now))
                self._transmit_ready(now)
                while self._out and self._out[0][0] <= self.now():
                    _, _, cob, data = heapq.heappop(self._out)
                    self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def _deliver(self, nodes: list[EmulatedEpos2], msg: can.Message) -> None:
        t_end = self.clock.transmit(self.now(), msg.dlc)
        cob, data = msg.arbitration_id, bytes(msg.data)
        for node in nodes:
            if cob == 0 or cob == 0x80 or cob == 0x600 + node.id or cob in node._rpdo_by_cob or node.consumes(cob):
                self._queue(node.advance(t_end))
                self._queue(node.receive(cob, data, t_end))

    def bus_load(self, window_s: float) -> float:
        """Modelled bus load over the last ``window_s`` (under the lock: the thread adds frames)."""
        with self._lock:
            now = self.now()
            return self.clock.load(now - window_s, now)

    def inspect_clock(self, fn):
        """Run ``fn(clock)`` on the bus clock under the runner's lock."""
        with self._lock:
            return fn(self.clock)

    def inspect(self, fn):
        """Run ``fn(nodes)`` under the runner's lock (tests read node state safely)."""
        with self._lock:
            return fn(self.nodes)
