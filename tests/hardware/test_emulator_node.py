"""The emulated EPOS2: SDO server and abort codes (golden frames), NMT, PDO mapping, FIFO, PVT, EMCY."""

import struct

import pytest

from snakecli.hardware.epos2 import config as cfg
from snakecli.hardware.epos2 import objects as ob
from snakecli.hardware.epos2.records import pack_record
from snakecli.hardware.epos2.state import State
from snakecli.hardware.emulator.faults import NodeFaults
from snakecli.hardware.emulator.node import EmulatedEpos2
from snakecli.hardware.emulator.sim import configure_direct
from snakecli.hardware.epos2.config import DriveSettings


def sdo(node, frame: bytes, t=0.0):
    out = node.receive(0x600 + node.id, frame, t)
    sdo_out = [o for o in out if o[1] == 0x580 + node.id]
    assert len(sdo_out) == 1
    return sdo_out[0][2]


def abort_code(reply: bytes) -> int:
    assert reply[0] == 0x80
    return struct.unpack_from("<I", reply, 4)[0]


def test_boot_up_and_heartbeat_frames():
    n = EmulatedEpos2(5)
    assert n.boot(0.0)[0][1:] == (0x705, b"\x00")
    sdo(n, bytes.fromhex("2b17100064000000"))  # 0x1017 = 100 ms
    outs = n.advance(0.1001)
    assert [(c, d) for _, c, d in outs] == [(0x705, b"\x7f")]  # pre-operational
    n.receive(0x000, b"\x01\x00", 0.11)  # NMT start all
    outs = n.advance(0.2002)
    assert (0x705, b"\x05") in [(c, d) for _, c, d in outs]


def test_expedited_upload_and_download_golden():
    n = EmulatedEpos2(1)
    assert sdo(n, bytes.fromhex("4018100100000000")) == bytes.fromhex("43181001fb000000")  # vendor = maxon
    assert sdo(n, bytes.fromhex("2f60600007000000")) == bytes.fromhex("6060600000000000")  # mode 7 accepted
    assert n.mode == 7


@pytest.mark.parametrize("frame,code", [
    ("4000700000000000", ob.ABORT_NO_OBJECT),            # read 0x7000: no such object
    ("4041600500000000", ob.ABORT_NO_SUBINDEX),          # 0x6041:5
    ("2b41600000000000", ob.ABORT_READ_ONLY),            # write statusword
    ("40c1200000000000", ob.ABORT_WRITE_ONLY),           # read 0x20C1
    ("2f60600009000000", ob.ABORT_VALUE_RANGE),          # mode 9
    ("2bc06000feff0000", ob.ABORT_VALUE_RANGE),          # sub mode -2 (only PVT -1)
    ("2b60600007000000", ob.ABORT_LENGTH),               # 2 bytes to an INT8
    ("237f6000204e0100", ob.ABORT_VALUE_HIGH),           # 0x607F = 85536 > 25000
    ("e000000000000000", ob.ABORT_BAD_COMMAND),          # block transfer
])
def test_sdo_abort_codes(frame, code):
    assert abort_code(sdo(EmulatedEpos2(1), bytes.fromhex(frame))) == code


def test_pdo_mapping_rules():
    n = EmulatedEpos2(2)
    # mapping entry while the count is not 0: wrong device state
    assert abort_code(sdo(n, struct.pack("<BHBI", 0x23, 0x1601, 1, 0x20C10040))) == ob.ABORT_DEVICE_STATE
    sdo(n, struct.pack("<BHBI", 0x2F, 0x1601, 0, 0))
    # statusword cannot go into an RPDO
    assert abort_code(sdo(n, struct.pack("<BHBI", 0x23, 0x1601, 1, 0x60410010))) == ob.ABORT_PDO_MAPPING
    sdo(n, struct.pack("<BHBI", 0x23, 0x1601, 1, 0x20C10040))
    sdo(n, struct.pack("<BHBI", 0x23, 0x1601, 2, 0x60400010))
    assert abort_code(sdo(n, struct.pack("<BHBI", 0x2F, 0x1601, 0, 2))) == ob.ABORT_PDO_LENGTH  # 80 bits
    n.receive(0x000, b"\x01\x02", 0.0)
    assert abort_code(sdo(n, struct.pack("<BHBI", 0x2F, 0x1601, 0, 1))) == ob.ABORT_NMT_STATE


def configured(node_id=3, faults=None):
    n = EmulatedEpos2(node_id, faults=faults)
    configure_direct(n, DriveSettings(100, 8000, 20000, 20000), 1, 0.0)
    return n


def test_segmented_download_of_a_record_by_sdo():
    n = configured()
    rec = pack_record(-1000, -25, 10)
    assert sdo(n, struct.pack("<BHBI", 0x21, 0x20C1, 0, 8)) == struct.pack("<BHBI", 0x60, 0x20C1, 0, 0)
    assert sdo(n, bytes([0x00]) + rec[:7]) == bytes([0x20]) + bytes(7)
    assert sdo(n, bytes([0x10 | (6 << 1) | 1]) + rec[7:] + bytes(6)) == bytes([0x30]) + bytes(7)
    assert n.records_received[-1].position == -1000 and n.records_received[-1].velocity == -25


def test_pvt_trajectory_via_rpdo_reaches_last_setpoint():
    n = configured()
    recs = [(0, 0, 10), (100, 600, 10), (400, 0, 10), (400, 0, 0)]
    for p, v, t in recs:
        n.receive(0x303, pack_record(p, v, t), 0.0)
    assert len(n.fifo) == 4 and n.ip_status() & ob.IPS_UNDERFLOW_WARNING
    n.receive(0x200, struct.pack("<H", 0x1F), 0.001)
    assert n.ip_running and n.statusword() & ob.SW_IP_ACTIVE
    n.advance(0.0065)  # halfway through segment 0 (quantised to 1 ms: 5 ms in)
    p_mid = n.position_demand(0.0065)
    assert 0 < p_mid < 100
    n.advance(0.05)
    assert not n.ip_running and n.target_reached and n.position_actual(0.05) == 400
    assert n.underflows == 0


def test_underflow_emcy_and_fault():
    n = configured()
    for p, v, t in [(0, 0, 10), (100, 0, 10)]:
        n.receive(0x303, pack_record(p, v, t), 0.0)
    n.receive(0x200, struct.pack("<H", 0x1F), 0.0)
    outs = n.advance(0.0101)
    emcy = [d for _, c, d in outs if c == 0x83]
    assert emcy and struct.unpack_from("<H", emcy[0])[0] == ob.EMCY_IP_ERROR
    assert struct.unpack_from("<H", emcy[0], 4)[0] & ob.IPS_UNDERFLOW_ERROR
    assert n.state is State.FAULT and n.underflows == 1


def test_overflow_at_65th_record():
    n = configured()
    for k in range(64):
        n.receive(0x303, pack_record(k, 0, 10), 0.0)
    assert n.ip_status() & ob.IPS_OVERFLOW_WARNING
    outs = n.receive(0x303, pack_record(64, 0, 10), 0.0)
    assert [c for _, c, _ in outs if c == 0x83] and n.ip_errors & ob.IPS_OVERFLOW_ERROR


def test_tpdo_on_sync_has_statusword_ipstatus_position():
    n = configured()
    outs = n.receive(0x080, b"", 0.01)
    tp = [d for _, c, d in outs if c == 0x183]
    sw, ips, pos = struct.unpack("<HHi", tp[0])
    assert sw & 0x6F == 0x27 and ips & ob.IPS_BUFFER_ENABLED and pos == 0


def test_following_error_fault_injection():
    n = configured(faults=NodeFaults(following_at=0.005))
    for k in range(8):
        n.receive(0x303, pack_record(k * 3000, 6000 if k < 7 else 0, 10 if k < 7 else 0), 0.0)
    n.receive(0x200, struct.pack("<H", 0x1F), 0.0)
    outs = n.advance(0.08)
    assert (ob.EMCY_FOLLOWING_ERROR in [c for _, c in n.emcy_sent]) and n.state is State.FAULT
    assert any(c == 0x83 for _, c, _ in outs)


def test_halt_ramps_to_standstill():
    n = configured()
    for k in range(10):
        n.receive(0x303, pack_record(k * 1000, 3000 if k < 9 else 0, 20 if k < 9 else 0), 0.0)
    n.receive(0x200, struct.pack("<H", 0x1F), 0.0)
    n.advance(0.05)
    n.receive(0x200, struct.pack("<H", 0x010F), 0.05)
    n.advance(0.5)
    assert n.velocity_demand(0.5) == 0 and n.state is State.OPERATION_ENABLED and n.target_reached
    assert n.stop_command_at == 0.05


def test_pdo_writes_are_accepted_by_the_emulator():
    n = EmulatedEpos2(7)
    for w in cfg.pdo_writes(7, feedback_every=3):
        n.write_value(w.index, w.sub, w.value, 0.0)
    assert n._rpdo_by_cob[0x200][1].entries == [(0x6040, 0, 16)]
    assert n._rpdo_by_cob[0x307][1].entries == [(0x20C1, 0, 64)]
    assert n.tpdos[0].entries == [(0x6041, 0, 16), (0x20C4, 1, 16), (0x6064, 0, 32)] and n.tpdos[0].trans_type == 3
    assert not n.tpdos[1].valid and not n.rpdos[2].valid


def test_host_heartbeat_consumer_times_out_into_fault_and_quick_stop():
    """0x1016:1 = 0x7F << 16 | 300 ms: watching starts at the first host heartbeat (CiA 301);
    300 ms without one: EMCY 0x8130, Fault, the motion ramps down on the quick-stop deceleration."""
    host = cfg.host_heartbeat(tuple(range(1, 37)), 100)
    n = EmulatedEpos2(3)
    configure_direct(n, DriveSettings(100, 8000, 20000, 20000, host=host), 1, 0.0)
    assert n.read_value(0x1016, 1) == 0x007F012C and n.consumes(0x77F) and not n.consumes(0x77E)
    assert n.consumer_deadline is None  # not armed before the first heartbeat
    n.advance(1.0)
    assert n.state is State.OPERATION_ENABLED and not n.heartbeat_timeouts
    recs = [(0, 0, 100)] + [(2000 * k, 1200, 100) for k in range(1, 20)]
    for p, v, t in recs:
        n.receive(0x303, pack_record(p, v, t), 1.0)
    n.receive(0x200, struct.pack("<H", 0x1F), 1.0)
    for k in range(6):  # beats every 100 ms keep it going
        n.advance(1.0 + 0.1 * k)
        n.receive(0x77F, b"\x05", 1.0 + 0.1 * k)
    assert n.heartbeats_consumed == 6 and n.state is State.OPERATION_ENABLED and n.ip_running
    outs = n.advance(1.5 + 0.2999)
    assert not n.heartbeat_timeouts and not [o for o in outs if o[1] == 0x83]
    outs = n.advance(1.5 + 0.3001)  # the host's last heartbeat was at 1.5 s
    assert n.heartbeat_timeouts == [pytest.approx(1.8)]
    emcy = [d for _, c, d in outs if c == 0x83]
    assert emcy and struct.unpack_from("<H", emcy[0])[0] == ob.EMCY_HEARTBEAT == 0x8130
    assert n.state is State.FAULT and not n.ip_running and n.underflows == 0
    v0 = abs(n.velocity_demand(1.8))
    assert v0 > 0  # it was moving: quick-stop ramp, 20000 rpm/s
    n.advance(3.0)
    assert n.velocity_demand(3.0) == 0 and n.target_reached
    assert len(n.heartbeat_timeouts) == 1  # one fault, not one per period


def test_consumer_off_never_times_out():
    n = configured()
    n.receive(0x77F, b"\x05", 0.0)  # not watched (0x1016:1 = 0)
    n.advance(5.0)
    assert n.state is State.OPERATION_ENABLED and not n.heartbeat_timeouts and n.heartbeats_consumed == 0
