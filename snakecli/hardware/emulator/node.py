"""One emulated maxon EPOS2 (pure: frames in, timestamped frames out).

What it does, after ``EPOS2.md``:

* NMT (start / stop / pre-operational / reset node / reset communication), boot-up message,
  heartbeat producer (0x1017) and consumer (0x1016:1 = node id << 16 | time-out ms: watching
  starts at the first heartbeat heard after the entry is written, CiA 301; a time-out raises
  EMCY 0x8130, the drive goes to Fault and stops on the quick-stop ramp);
* SDO server over the object table of :mod:`snakecli.hardware.epos2.objects` with the abort
  codes of a real drive (unknown index/subindex, read-only/write-only, length, range, wrong
  device or NMT state, PDO mapping/length);
* PDO mapping applied as the master writes it (0x1400–0x1A03): RPDO data are stored into the
  mapped objects (asynchronous or on SYNC), TPDOs are sent on SYNC (type 1–240) or on change
  (254/255);
* the CiA-402 state machine, modes 7 (IPM) with sub mode −1 (PVT) only;
* a 64-record FIFO with the 0x20C4:1 bits (warnings at the levels 0x20C4:2/:3, errors abort
  the trajectory), PVT cubic Hermite interpolation evaluated every 1 ms, the actual position
  following the demand one interpolation cycle later, halt and quick-stop ramps;
* EMCY on faults (0xFF0C IP error, 0x8611 following error, injected codes), and the injected
  faults of :class:`~snakecli.hardware.emulator.faults.NodeFaults`.

Times are seconds on the caller's clock; :meth:`advance` must be called with non-decreasing
times, and before :meth:`receive` at the same time.
"""

from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass
from typing import Union

from snakecli.hardware.epos2 import objects as ob
from snakecli.hardware.epos2.records import PvtRecord, unpack_record
from snakecli.hardware.epos2.state import Command, State, decode_command, next_state, state_bits
from snakecli.hardware.epos2.units import qc_per_turn
from snakecli.hardware.emulator.faults import NodeFaults
from snakecli.hardware.epos2.pvt import Hold, Ramp, Segment, quantize
from snakecli.hardware.emulator.sdo_server import SdoAbort, SdoServer

NMT_INIT, NMT_STOPPED, NMT_OPERATIONAL, NMT_PREOP = 0x00, 0x04, 0x05, 0x7F
RESPONSE_DELAY_S = 0.0002  #: processing time before a drive answers a frame, s
INTERPOLATION_S = 0.001  #: the EPOS2's interpolation cycle, s

Motion = Union[Segment, Ramp, Hold]
Out = tuple[float, int, bytes]  # (time ready to send, COB-ID, data)


@dataclass
class _Pdo:
    cob_id: int
    trans_type: int
    entries: list[tuple[int, int, int]]  # (index, sub, bits)
    valid: bool


class EmulatedEpos2:
    """One EPOS2 node.

    Args:
        node_id: 1..127.
        counts_per_turn: encoder quadcounts per motor turn (sets 0x2210:1 = cpt / 4).
        faults: injected faults.
        position: initial actual position, qc (plus ``faults.offset_qc``).
    """

    def __init__(self, node_id: int, *, counts_per_turn: int = 2000, faults: NodeFaults | None = None,
                 position: int = 0) -> None:
        self.id = int(node_id)
        self.faults = faults or NodeFaults()
        self._cpt_default = int(counts_per_turn)
        self._initial_position = float(position + self.faults.offset_qc)
        self.sdo = SdoServer(self._sdo_read, self._sdo_write)
        self.dead = False
        self.now = 0.0
        self._reset_node(0.0, boot=False)
        # statistics for tests and benchmarks
        self.records_received: list[PvtRecord] = []
        self.records_dropped = 0
        self.records_rejected = 0
        self.underflows = 0
        self.overflows = 0
        self.emcy_sent: list[tuple[float, int]] = []
        self.heartbeats_consumed = 0
        self.heartbeat_timeouts: list[float] = []
        self.min_used: int | None = None
        self.stop_command_at: float | None = None

    # ------------------------------------------------------------------------------------------
    # power-on and NMT
    def _reset_node(self, t: float, *, boot: bool) -> None:
        self.od: dict[tuple[int, int], int] = {k: s.default for k, s in ob.OBJECT_TABLE.items()}
        self.od[(ob.COB_ID_EMCY, 0)] = 0x80 + self.id
        self.od[(ob.IDENTITY, 4)] = 0x45000000 + self.id
        self.od[(ob.ENCODER_PULSES, 1)] = self._cpt_default // 4
        self._default_pdos()
        self._reset_drive(t, keep_position=boot)
        self.nmt = NMT_PREOP
        self.next_heartbeat: float | None = None
        self._reschedule_heartbeat(t)
        self.consumer_deadline: float | None = None  # host heartbeat expected by then

    def _default_pdos(self) -> None:
        """Default mapping of EPOS2.md: RPDO1..4 controlword (+6060/607A/60FF), TPDO1 statusword."""
        for n in range(4):
            self.od[(ob.RPDO_COMM + n, 1)] = 0x200 + n * 0x100 + self.id
            self.od[(ob.RPDO_COMM + n, 2)] = 255
            self.od[(ob.RPDO_MAP + n, 0)] = 1
            self.od[(ob.RPDO_MAP + n, 1)] = ob.mapping_entry(ob.CONTROLWORD, 0, 16)
            self.od[(ob.TPDO_COMM + n, 1)] = (0x180 + n * 0x100 + self.id) | (0 if n == 0 else 0x80000000)
            self.od[(ob.TPDO_COMM + n, 2)] = 255
            self.od[(ob.TPDO_MAP + n, 0)] = 1
            self.od[(ob.TPDO_MAP + n, 1)] = ob.mapping_entry(ob.STATUSWORD, 0, 16)
        self._rebuild_pdos()

    def _reset_drive(self, t: float, *, keep_position: bool) -> None:
        p = self.position_demand(t) if keep_position and hasattr(self, "motion") else self._initial_position
        self.state = State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.mode = 0
        self.fifo: deque[PvtRecord] = deque()
        self.buffer_enabled = False
        self.ip_running = False
        self.ip_origin = 0.0
        self.ip_start: float | None = None
        self.segment_end: float | None = None
        self.current: PvtRecord | None = None
        self.motion: Motion = Hold(p)
        self.target_reached = True
        self.ip_errors = 0
        self.ip_warn = 0
        self.error_register = 0
        self.blocked_at: float | None = None
        self.blocked_position = 0.0
        self.following = False
        self._state_after_ramp: State | None = None
        self._ramp_end: float | None = None
        self._pending_sync: dict[int, bytes] = {}
        self._sync_count: dict[int, int] = {}
        self._last_async: dict[int, bytes] = {}
        self._emcy_queue = sorted(self.faults.emcy)

    def boot(self, t: float) -> list[Out]:
        """Power on: the boot-up message (heartbeat frame with state 0)."""
        self.now = t
        if self.faults.missing:
            return []
        return [(t + RESPONSE_DELAY_S, 0x700 + self.id, b"\x00")]

    def _reschedule_heartbeat(self, t: float) -> None:
        period = self.od[(ob.PRODUCER_HEARTBEAT, 0)]
        self.next_heartbeat = t + period / 1000.0 if period else None

    def consumed_heartbeat(self) -> tuple[int, float] | None:
        """(producer node id, time-out s) of the 0x1016:1 entry, or ``None`` if unused."""
        v = self.od[(ob.CONSUMER_HEARTBEAT, 1)]
        node, ms = (v >> 16) & 0xFF, v & 0xFFFF
        return (node, ms / 1000.0) if node and 1 <= node <= 127 and ms else None

    def consumes(self, cob_id: int) -> bool:
        """Whether a frame with ``cob_id`` is a heartbeat this node watches."""
        c = self.consumed_heartbeat()
        return c is not None and cob_id == 0x700 + c[0]

    # ------------------------------------------------------------------------------------------
    # time
    def next_event(self) -> float | None:
        """The earliest time something happens by itself (heartbeat, segment end, fault...)."""
        if self.dead or self.faults.missing:
            return None
        times = [x for x in (self.next_heartbeat, self.segment_end, self._ramp_end, self.consumer_deadline)
                 if x is not None]
        if self.ip_start is not None:
            if self.faults.die_at is not None:
                times.append(self.ip_start + self.faults.die_at)
            if self.faults.following_at is not None and self.blocked_at is None and self.ip_running:
                times.append(self.ip_start + self.faults.following_at)
            if self._emcy_queue:
                times.append(self.ip_start + self._emcy_queue[0][0])
        if self.blocked_at is not None and not self.following and self.state is State.OPERATION_ENABLED:
            times.append(self.now + INTERPOLATION_S)
        return min(times) if times else None

    def advance(self, t: float) -> list[Out]:
        """Handle everything due up to ``t``; returns the frames produced."""
        out: list[Out] = []
        if self.dead or self.faults.missing:
            return out
        while True:
            e = self.next_event()
            if e is None or e > t + 1e-12:
                break
            self.now = max(self.now, e)
            self._handle_event(e, out)
            if self.dead:
                return out
        self.now = max(self.now, t)
        self._async_tpdos(self.now, out)
        return out

    def _handle_event(self, e: float, out: list[Out]) -> None:
        if self.ip_start is not None and self.faults.die_at is not None and e >= self.ip_start + self.faults.die_at:
            self.dead = True
            self.motion = Hold(self.position_demand(e))
            return
        if self.next_heartbeat is not None and e >= self.next_heartbeat - 1e-12:
            out.append((e + RESPONSE_DELAY_S + self.faults.late_s, 0x700 + self.id, bytes([self.nmt])))
            self._reschedule_heartbeat(self.next_heartbeat)
        if self.consumer_deadline is not None and e >= self.consumer_deadline - 1e-12:
            # the watched producer (the host) is gone: heartbeat error, fault reaction
            self.consumer_deadline = None
            self.heartbeat_timeouts.append(e)
            self._fault(e, ob.EMCY_HEARTBEAT, out)
        if self.segment_end is not None and e >= self.segment_end - 1e-12:
            self._segment_boundary(self.segment_end, out)
        if self._ramp_end is not None and e >= self._ramp_end - 1e-12:
            self._ramp_end = None
            self.target_reached = True
            if self._state_after_ramp is not None:
                self.state = self._state_after_ramp
                self._state_after_ramp = None
        if self.ip_start is not None:
            if (self.faults.following_at is not None and self.blocked_at is None and self.ip_running
                    and e >= self.ip_start + self.faults.following_at):
                self.blocked_at = e
                self.blocked_position = self.position_actual(e)
            if self._emcy_queue and e >= self.ip_start + self._emcy_queue[0][0]:
                _, code = self._emcy_queue.pop(0)
                self._fault(e, code, out)
        if self.blocked_at is not None and not self.following:
            window = self.od[(ob.FOLLOWING_ERROR_WINDOW, 0)]
            if abs(self.position_demand(e) - self.blocked_position) > window:
                self.following = True
                self._fault(e, ob.EMCY_FOLLOWING_ERROR, out)

    # ------------------------------------------------------------------------------------------
    # motion
    def position_demand(self, t: float) -> float:
        """Demand position at ``t``, qc (evaluated on the 1 ms interpolation grid while in IP)."""
        tq = quantize(t, self.ip_origin) if isinstance(self.motion, Segment) else t
        return self.motion.at(tq)[0]

    def velocity_demand(self, t: float) -> float:
        """Demand velocity, qc/s."""
        tq = quantize(t, self.ip_origin) if isinstance(self.motion, Segment) else t
        return self.motion.at(tq)[1]

    def position_actual(self, t: float) -> float:
        """Actual position: the demand one interpolation cycle earlier (or frozen when blocked)."""
        if self.blocked_at is not None:
            return self.blocked_position
        return self.position_demand(max(t - INTERPOLATION_S, 0.0)) if isinstance(self.motion, Segment) \
            else self.position_demand(t)

    @property
    def counts_per_turn(self) -> int:
        return qc_per_turn(self.od[(ob.ENCODER_PULSES, 1)])

    def _rpm(self, rpm: float) -> float:
        return rpm * self.counts_per_turn / 60.0

    def _start_ip(self, t: float, out: list[Out]) -> None:
        if self.mode != ob.MODE_IPM or self.state is not State.OPERATION_ENABLED or not self.buffer_enabled:
            return
        self.ip_running = True
        self.ip_origin = t
        self.ip_start = t
        self.target_reached = False
        self.current = None
        first = self.fifo[0] if self.fifo else None
        if first is not None:
            window = self.od[(ob.FOLLOWING_ERROR_WINDOW, 0)]
            if abs(first.position - self.position_demand(t)) > window:
                self.following = True
                self._fault(t, ob.EMCY_FOLLOWING_ERROR, out)
                return
        self._segment_boundary(t, out)

    def _segment_boundary(self, t: float, out: list[Out]) -> None:
        """Record i's segment starts at ``t``: take it from the FIFO, check the next one is there."""
        if not self.fifo:
            self._ip_error(t, ob.IPS_UNDERFLOW_ERROR, out)
            self.underflows += 1
            return
        rec = self.fifo.popleft()
        self.current = rec
        if rec.time_ms == 0:  # the last record: trajectory ends without error
            self.motion = Hold(float(rec.position))
            self.segment_end = None
            self.ip_running = False
            self.target_reached = True
            return
        if not self.fifo:
            self.motion = Hold(float(rec.position))
            self._ip_error(t, ob.IPS_UNDERFLOW_ERROR, out)
            self.underflows += 1
            return
        nxt = self.fifo[0]
        used = len(self.fifo)
        if self.fifo[-1].time_ms != 0:  # not the final drain (the last record is not in yet)
            self.min_used = used if self.min_used is None else min(self.min_used, used)
        duration = rec.time_ms / 1000.0
        accel = abs(nxt.velocity - rec.velocity) / duration  # rpm/s
        self.ip_warn = 0
        if abs(nxt.velocity) > self.od[(ob.MAX_PROFILE_VELOCITY, 0)]:
            self._ip_error(t, ob.IPS_VELOCITY_ERROR, out)
            return
        if accel > self.od[(ob.MAX_ACCELERATION, 0)]:
            self._ip_error(t, ob.IPS_ACCELERATION_ERROR, out)
            return
        if abs(nxt.velocity) > self.od[(ob.PROFILE_VELOCITY, 0)]:
            self.ip_warn |= ob.IPS_VELOCITY_WARNING
        if accel > self.od[(ob.PROFILE_ACCELERATION, 0)]:
            self.ip_warn |= ob.IPS_ACCELERATION_WARNING
        self.motion = Segment(t, float(rec.position), self._rpm(rec.velocity), float(nxt.position),
                              self._rpm(nxt.velocity), duration)
        self.segment_end = t + duration

    def _stop_ramp(self, t: float, decel_rpm_s: int, then: State | None) -> None:
        p, v = self.motion.at(t)
        self.motion = Ramp(t, p, v, max(self._rpm(decel_rpm_s), 1e-9))
        self.ip_running = False
        self.segment_end = None
        self._ramp_end = self.motion.t_stop
        self._state_after_ramp = then
        self.target_reached = False

    def _ip_error(self, t: float, bit: int, out: list[Out]) -> None:
        self.ip_errors |= bit
        if bit == ob.IPS_OVERFLOW_ERROR:
            self.overflows += 1
        self._fault(t, ob.EMCY_IP_ERROR, out)

    def _fault(self, t: float, code: int, out: list[Out]) -> None:
        """Fault reaction: EMCY, quick-stop ramp, state fault."""
        self.error_register |= 0x01
        self.emcy_sent.append((t, code))
        if self.od[(ob.COB_ID_EMCY, 0)] & 0x80000000 == 0 and self.nmt != NMT_STOPPED:
            data = struct.pack("<HBB", code, self.error_register, 0) + struct.pack("<H", self.ip_status()) + b"\x00\x00"
            out.append((t + RESPONSE_DELAY_S + self.faults.late_s, self.od[(ob.COB_ID_EMCY, 0)] & 0x7FF, data))
        if self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
            self._stop_ramp(t, self.od[(ob.QUICK_STOP_DECELERATION, 0)], None)
        self.ip_running = False
        self.segment_end = None
        self.state = State.FAULT

    # ------------------------------------------------------------------------------------------
    # status
    def ip_status(self) -> int:
        """0x20C4:1 now."""
        bits = self.ip_errors | self.ip_warn
        used = len(self.fifo)
        if self.buffer_enabled:
            bits |= ob.IPS_BUFFER_ENABLED
            if used <= self.od[(ob.IP_BUFFER_STATUS, 2)]:
                bits |= ob.IPS_UNDERFLOW_WARNING
            if used >= self.od[(ob.IP_BUFFER_STATUS, 3)]:
                bits |= ob.IPS_OVERFLOW_WARNING
        if self.ip_running:
            bits |= ob.IPS_IP_ACTIVE
        return bits

    def statusword(self) -> int:
        sw = state_bits(self.state) | ob.SW_REMOTE
        if self.target_reached:
            sw |= ob.SW_TARGET_REACHED
        if self.ip_running:
            sw |= ob.SW_IP_ACTIVE
        if self.ip_warn or self.ip_status() & (ob.IPS_UNDERFLOW_WARNING | ob.IPS_OVERFLOW_WARNING) and self.ip_running:
            sw |= ob.SW_WARNING
        if self.following:
            sw |= ob.SW_FOLLOWING_ERROR
        return sw

    def _dynamic(self, index: int, sub: int) -> int | None:
        t = self.now
        if index == ob.STATUSWORD:
            return self.statusword()
        if (index, sub) == (ob.IP_BUFFER_STATUS, 1):
            return self.ip_status()
        if index == ob.POSITION_ACTUAL:
            return int(round(self.position_actual(t)))
        if index == ob.VELOCITY_ACTUAL:
            return int(round(self.velocity_demand(t) * 60.0 / self.counts_per_turn))
        if index == ob.MODES_DISPLAY:
            return self.mode
        if index == ob.MODES_OF_OPERATION:
            return self.mode
        if index == ob.CONTROLWORD:
            return self.controlword
        if (index, sub) == (ob.IP_DATA_CONFIG, 2):
            return ob.FIFO_CAPACITY - len(self.fifo)
        if (index, sub) == (ob.IP_DATA_CONFIG, 4):
            return len(self.fifo)
        if index == ob.ERROR_REGISTER:
            return self.error_register
        if index == ob.HIGH_RES_TIMESTAMP:
            return int(t * 1e6) & 0xFFFFFFFF
        return None

    def read_value(self, index: int, sub: int) -> int:
        """The current value of an object (no access check)."""
        v = self._dynamic(index, sub)
        return self.od[(index, sub)] if v is None else v

    # ------------------------------------------------------------------------------------------
    # SDO dictionary access
    def _spec(self, index: int, sub: int) -> ob.ObjectSpec:
        s = ob.OBJECT_TABLE.get((index, sub))
        if s is None:
            raise SdoAbort(ob.ABORT_NO_SUBINDEX if index in ob.INDICES else ob.ABORT_NO_OBJECT)
        return s

    def _sdo_read(self, index: int, sub: int) -> bytes:
        s = self._spec(index, sub)
        if s.access == "wo":
            raise SdoAbort(ob.ABORT_WRITE_ONLY)
        return ob.encode_value(s, self.read_value(index, sub))

    def _sdo_write(self, index: int, sub: int, data: bytes, size_indicated: bool) -> None:
        s = self._spec(index, sub)
        if s.access == "ro":
            raise SdoAbort(ob.ABORT_READ_ONLY)
        if (size_indicated and len(data) != s.size) or len(data) < s.size:
            raise SdoAbort(ob.ABORT_LENGTH)
        self.write_value(index, sub, ob.decode_value(s, data[: s.size]), self.now, source="sdo")

    def write_value(self, index: int, sub: int, value: int, t: float, *, source: str = "sdo",
                    out: list[Out] | None = None) -> None:
        """Write an object with the drive's range and state checks (raises :class:`SdoAbort`)."""
        out = out if out is not None else self._sdo_out
        s = self._spec(index, sub)
        if s.allowed is not None and value not in s.allowed:
            raise SdoAbort(ob.ABORT_VALUE_RANGE)
        if s.lo is not None and value < s.lo:
            raise SdoAbort(ob.ABORT_VALUE_LOW)
        if s.hi is not None and value > s.hi:
            raise SdoAbort(ob.ABORT_VALUE_HIGH)
        if 0x1400 <= index <= 0x1403 or 0x1600 <= index <= 0x1603 or 0x1800 <= index <= 0x1803 \
                or 0x1A00 <= index <= 0x1A03:
            self._write_pdo_config(index, sub, value)
            return
        if index == ob.CONTROLWORD:
            self._controlword(value, t, out)
            return
        if index == ob.MODES_OF_OPERATION:
            if self.ip_running:
                raise SdoAbort(ob.ABORT_DEVICE_STATE)
            self.mode = value
            self.od[(index, sub)] = value
            return
        if index == ob.IP_DATA_RECORD:
            if not self.buffer_enabled and source == "sdo":
                raise SdoAbort(ob.ABORT_DEVICE_STATE)
            self._push_record(value.to_bytes(8, "little"), t, out)
            return
        if (index, sub) == (ob.IP_DATA_CONFIG, 6):
            if value == 0:
                self.fifo.clear()
                self.buffer_enabled = False
                self.ip_errors = 0
            else:
                self.buffer_enabled = True
            return
        if index == ob.PRODUCER_HEARTBEAT:
            self.od[(index, sub)] = value
            self._reschedule_heartbeat(t)
            return
        if (index, sub) == (ob.CONSUMER_HEARTBEAT, 1):
            if value >> 24:
                raise SdoAbort(ob.ABORT_VALUE_RANGE)
            self.od[(index, sub)] = value
            self.consumer_deadline = None  # watching (re)starts with the next heartbeat heard
            return
        self.od[(index, sub)] = value

    def _write_pdo_config(self, index: int, sub: int, value: int) -> None:
        if self.nmt == NMT_OPERATIONAL:
            raise SdoAbort(ob.ABORT_NMT_STATE)
        is_map = 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03
        if is_map:
            rx = index < 0x1800
            if sub == 0:
                bits = sum(self.od[(index, k)] & 0xFF for k in range(1, value + 1))
                if bits > 64:
                    raise SdoAbort(ob.ABORT_PDO_LENGTH)
            else:
                if self.od[(index, 0)] != 0:
                    raise SdoAbort(ob.ABORT_DEVICE_STATE)
                if value != 0:
                    obj = ob.OBJECT_TABLE.get((value >> 16, (value >> 8) & 0xFF))
                    if obj is None or not obj.pdo or obj.size * 8 != value & 0xFF \
                            or (rx and obj.access == "ro") or (not rx and obj.access == "wo"):
                        raise SdoAbort(ob.ABORT_PDO_MAPPING)
        self.od[(index, sub)] = value
        self._rebuild_pdos()

    def _rebuild_pdos(self) -> None:
        def pdo(comm: int, mapping: int) -> _Pdo:
            cob = self.od[(comm, 1)]
            n = self.od[(mapping, 0)]
            entries = []
            for k in range(1, n + 1):
                e = self.od[(mapping, k)]
                entries.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
            return _Pdo(cob & 0x7FF, self.od[(comm, 2)], entries, cob & 0x80000000 == 0)

        self.rpdos = [pdo(ob.RPDO_COMM + n, ob.RPDO_MAP + n) for n in range(4)]
        self.tpdos = [pdo(ob.TPDO_COMM + n, ob.TPDO_MAP + n) for n in range(4)]
        self._rpdo_by_cob = {p.cob_id: (n, p) for n, p in enumerate(self.rpdos) if p.valid and p.entries}

    # ------------------------------------------------------------------------------------------
    # controlword and FIFO
    def _controlword(self, cw: int, t: float, out: list[Out]) -> None:
        prev = self.controlword
        self.controlword = cw
        cmd = decode_command(cw, prev)
        before = self.state
        if cmd is Command.QUICK_STOP and before is State.OPERATION_ENABLED:
            self.stop_command_at = t if self.stop_command_at is None else self.stop_command_at
            self.state = State.QUICK_STOP_ACTIVE
            self._stop_ramp(t, self.od[(ob.QUICK_STOP_DECELERATION, 0)], State.SWITCH_ON_DISABLED)
            return
        if cmd is Command.FAULT_RESET and before is State.FAULT:
            self.ip_errors = 0
            self.error_register = 0
            self.following = False
            self.blocked_at = None
        after = next_state(before, cmd)
        self.state = after
        if before is State.OPERATION_ENABLED and after is not State.OPERATION_ENABLED:
            # disable operation / shutdown / disable voltage: the motor stops where it is
            self.motion = Hold(self.position_demand(t))
            self.ip_running = False
            self.segment_end = None
            self.target_reached = True
            return
        if after is not State.OPERATION_ENABLED:
            return
        if cw & ob.CW_HALT_BIT:
            if self.ip_running or isinstance(self.motion, Segment):
                self.stop_command_at = t if self.stop_command_at is None else self.stop_command_at
                self._stop_ramp(t, self.od[(ob.PROFILE_DECELERATION, 0)], None)
            return
        start_edge = bool(cw & 0x10) and not (prev & 0x10 and before is State.OPERATION_ENABLED)
        if start_edge and not self.ip_running:
            self._start_ip(t, out)
        elif not cw & 0x10 and self.ip_running:
            self.motion = Hold(self.position_demand(t))
            self.ip_running = False
            self.segment_end = None

    def _push_record(self, data: bytes, t: float, out: list[Out]) -> None:
        if not self.buffer_enabled:
            self.records_rejected += 1
            return
        if len(self.fifo) >= ob.FIFO_CAPACITY:
            self._ip_error(t, ob.IPS_OVERFLOW_ERROR, out)
            return
        rec = unpack_record(data)
        self.fifo.append(rec)
        self.records_received.append(rec)

    # ------------------------------------------------------------------------------------------
    # frames
    def receive(self, cob_id: int, data: bytes, t: float) -> list[Out]:
        """Handle one frame seen on the bus at ``t`` (call :meth:`advance` up to ``t`` first)."""
        out: list[Out] = []
        if self.dead or self.faults.missing:
            return out
        self.now = max(self.now, t)
        self._sdo_out = out
        if cob_id == 0x000:
            self._nmt(data, t, out)
        elif cob_id == 0x600 + self.id and self.nmt in (NMT_PREOP, NMT_OPERATIONAL):
            reply = self.sdo.handle(bytes(data))
            if reply is not None:
                out.append((t + RESPONSE_DELAY_S + self.faults.late_s, 0x580 + self.id, reply))
        elif cob_id == (self.od[(ob.COB_ID_SYNC, 0)] & 0x7FF) and self.nmt in (NMT_PREOP, NMT_OPERATIONAL):
            self._sync(t, out)
        elif self.consumes(cob_id):
            self.heartbeats_consumed += 1
            self.consumer_deadline = t + self.consumed_heartbeat()[1]
        elif self.nmt == NMT_OPERATIONAL and cob_id in self._rpdo_by_cob:
            n, pdo = self._rpdo_by_cob[cob_id]
            if pdo.trans_type <= 240:
                self._pending_sync[n] = bytes(data)
            else:
                self._apply_rpdo(pdo, bytes(data), t, out)
        self._async_tpdos(t, out)
        return out

    def _nmt(self, data: bytes, t: float, out: list[Out]) -> None:
        if len(data) != 2 or data[1] not in (0, self.id):
            return
        cs = data[0]
        if cs == 0x01:
            self.nmt = NMT_OPERATIONAL
        elif cs == 0x02:
            self.nmt = NMT_STOPPED
        elif cs == 0x80:
            self.nmt = NMT_PREOP
        elif cs in (0x81, 0x82):
            if cs == 0x81:
                self._reset_node(t, boot=True)
            else:
                self._default_pdos()
                self.od[(ob.PRODUCER_HEARTBEAT, 0)] = 0
                self.od[(ob.CONSUMER_HEARTBEAT, 1)] = 0
                self.consumer_deadline = None
                self._reschedule_heartbeat(t)
                self.nmt = NMT_PREOP
            out.append((t + RESPONSE_DELAY_S + self.faults.late_s, 0x700 + self.id, b"\x00"))

    def _apply_rpdo(self, pdo: _Pdo, data: bytes, t: float, out: list[Out]) -> None:
        need = sum(bits for _, _, bits in pdo.entries) // 8
        if len(data) < need:
            self._fault(t, ob.EMCY_PDO_LENGTH, out)
            return
        offset = 0
        for index, sub, bits in pdo.entries:
            size = bits // 8
            chunk = data[offset:offset + size]
            offset += size
            if index == ob.IP_DATA_RECORD:
                k = len(self.records_received) + self.records_dropped + self.records_rejected + 1
                if k in self.faults.drop_records:
                    self.records_dropped += 1
                    continue
            if index == ob.CONTROLWORD and self.faults.no_start and int.from_bytes(chunk, "little") & 0x10:
                continue
            s = ob.OBJECT_TABLE[(index, sub)]
            try:
                self.write_value(index, sub, ob.decode_value(s, chunk), t, source="pdo", out=out)
            except SdoAbort:
                pass  # a PDO has no answer; the value is ignored as on the drive

    def _sync(self, t: float, out: list[Out]) -> None:
        for n, data in sorted(self._pending_sync.items()):
            self._apply_rpdo(self.rpdos[n], data, t, out)
        self._pending_sync.clear()
        if self.nmt != NMT_OPERATIONAL:
            return
        for n, pdo in enumerate(self.tpdos):
            if not pdo.valid or not 1 <= pdo.trans_type <= 240:
                continue
            count = self._sync_count.get(n, 0) + 1
            self._sync_count[n] = count
            if count % pdo.trans_type == 0:
                out.append((t + RESPONSE_DELAY_S + self.faults.late_s, pdo.cob_id, self._tpdo_data(pdo)))

    def _tpdo_data(self, pdo: _Pdo) -> bytes:
        parts = []
        for index, sub, bits in pdo.entries:
            s = ob.OBJECT_TABLE[(index, sub)]
            parts.append(ob.encode_value(s, self.read_value(index, sub))[: bits // 8])
        return b"".join(parts)

    def _async_tpdos(self, t: float, out: list[Out]) -> None:
        if self.nmt != NMT_OPERATIONAL or self.dead:
            return
        for n, pdo in enumerate(self.tpdos):
            if not pdo.valid or pdo.trans_type < 254 or not pdo.entries:
                continue
            data = self._tpdo_data(pdo)
            if self._last_async.get(n) != data:
                self._last_async[n] = data
                out.append((t + RESPONSE_DELAY_S + self.faults.late_s, pdo.cob_id, data))

    _sdo_out: list[Out] = []
