"""Engine fault rules with hand-made feedback frames (no bus)."""

import struct

from snakecli.hardware.session import build_session

from tests.hardware.synth import synthetic_arrays


def engine():
    pos, vel, seg = synthetic_arrays(100, 20, nodes=2)
    e = build_session(pos, vel, seg, (1, 2), bitrate=1_000_000, heartbeat_ms=100, counts_per_turn=2000).engine
    e.prefill(0.0)
    e.mark_started(0.0)
    return e


def tpdo(sw=0x1237, ips=0xC000, pos=0):
    return struct.pack("<HHi", sw, ips, pos)


def test_warning_bit_that_does_not_clear_stops():
    e = engine()
    t = 0.02
    while e.stop is None and t < 1.0:
        e.feed(0x181, tpdo(ips=0xC000 | 0x0004), t)  # velocity warning
        e.feed(0x182, tpdo(), t)
        t += 0.02
    assert e.stop is not None and e.stop.kind == "warning" and e.stop.node == 1
    assert t - 0.02 <= e.cfg.warning_timeout_s + 0.05


def test_emcy_and_error_bits_name_node_and_code():
    e = engine()
    e.feed(0x082, struct.pack("<HBB", 0xFF0C, 1, 0) + struct.pack("<H", 0x0100) + b"\0\0", 0.05)
    assert e.stop.kind == "underflow" and e.stop.node == 2 and e.stop.code == 0xFF0C and e.underflows == 1
    e2 = engine()
    e2.feed(0x181, tpdo(ips=0xC200), 0.05)
    assert e2.stop.kind == "overflow" and "overflow error" in e2.stop.message


def test_silent_node_and_reboot():
    e = engine()
    e.feed(0x181, tpdo(), 0.02)
    e.feed(0x182, tpdo(), 0.02)
    e.check(0.25)  # everybody quiet for 230 ms: a host or bus stall, not a dead node
    assert e.stop is None
    e.feed(0x182, tpdo(), 0.2)
    e.check(0.2)
    assert e.stop.kind == "silent" and e.stop.node == 1
    e2 = engine()
    e2.feed(0x702, b"\x00", 0.1)
    assert e2.stop.kind == "reset" and e2.stop.node == 2


def test_deviation_from_plan_stops():
    e = engine()
    e.feed(0x181, tpdo(pos=50_000), 0.5)
    assert e.stop.kind == "deviation" and e.stop.node == 1


def test_sync_gap_with_staggered_heartbeats_is_not_a_silent_node():
    """A 115 ms SYNC gap (seen on a loaded host): no TPDOs from anyone, but node 2's heartbeat
    falls inside the gap. That is a host/bus stall, not node 1 going silent."""
    e = engine()
    t = 0.02
    while t < 0.2:
        e.feed(0x181, tpdo(), t)
        e.feed(0x182, tpdo(), t)
        e.check(t)
        t += 0.02
    last = t - 0.02
    e.feed(0x702, b"\x05", last + 0.1)  # node 2's heartbeat inside the gap; node 1's is later
    e.check(last + 0.1)
    assert e.stop is None, e.stop
    e.feed(0x181, tpdo(), last + 0.115)
    e.feed(0x182, tpdo(), last + 0.115)
    e.check(last + 0.115)
    assert e.stop is None


def test_dead_node_still_detected_while_the_others_feed_back():
    e = engine()
    t = 0.02
    while e.stop is None and t < 1.0:
        e.feed(0x182, tpdo(), t)
        if t < 0.1:
            e.feed(0x181, tpdo(), t)
        e.check(t)
        t += 0.02
    assert e.stop is not None and e.stop.kind == "silent" and e.stop.node == 1
    assert t - 0.1 <= e.cfg.silent_timeout_s + 0.05


def test_after_the_stop_the_first_cause_stays_the_only_error():
    """The quick stop makes every node leave operation enabled: expected, so info (once per node);
    the first cause is the one error."""
    e = engine()
    e.feed(0x181, tpdo(), 0.02)
    e.feed(0x082, struct.pack("<HBB", 0x8110, 1, 0) + bytes(4), 0.04)  # the cause
    assert e.stop.kind == "emcy" and e.stop.node == 2
    for k in range(5):  # quick stop active (0x0017) on both, several feedback rounds
        e.feed(0x181, tpdo(sw=0x0217), 0.06 + 0.02 * k)
        e.feed(0x182, tpdo(sw=0x0217), 0.06 + 0.02 * k)
    e.feed(0x081, struct.pack("<HBB", 0x8130, 1, 0) + bytes(4), 0.2)  # something else after the stop
    errors = [ev for ev in e.events if ev.level == "error"]
    assert [ev.message for ev in errors] == ["node 2: EMCY 0x8110 CAN overrun"]
    left = [ev for ev in e.events if "left operation enabled" in ev.message]
    assert len(left) == 2 and all(ev.level == "info" and "after the stop" in ev.message for ev in left)
    other = [ev for ev in e.events if ev.level == "warning"]
    assert len(other) == 1 and "0x8130" in other[0].message and other[0].node == 1
    assert e.after_stop == {"expected": 2, "other": 1, "suppressed": 8}
    assert e.stop.message == "node 2: EMCY 0x8110 CAN overrun"
