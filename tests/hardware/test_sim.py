"""Deterministic runs on the discrete-event simulation (bus-time model, simulated host clock)."""

import numpy as np

from snakecli.hardware.emulator.faults import NodeFaults
from snakecli.hardware.emulator.sim import simulate

from tests.hardware.synth import NODES, synthetic_arrays


def test_whole_trial_exact_records_and_final_positions():
    pos, vel, seg = synthetic_arrays(40, 20)
    r = simulate(pos, vel, seg, NODES)
    assert r.completed and r.stop is None
    assert r.records_exact  # every node got exactly the planned records, in order
    assert (r.records_sent == 40).all() and r.underflows == 0
    for j, n in enumerate(NODES):
        assert r.nodes[n].position_actual(r.nodes[n].now) == pos[-1, j]
    assert 0.3 < r.bus_load < r.budget_load + 0.05


def test_host_stalls_of_50_ms_at_20_ms_segments_no_underflow():
    pos, vel, seg = synthetic_arrays(150, 20, amplitude_qc=20000, cycles=1)
    r = simulate(pos, vel, seg, NODES, stalls=[(0.5, 0.05), (1.5, 0.05), (2.2, 0.04)])
    assert r.completed and r.underflows == 0
    assert r.min_used_drive.min() >= 1 and r.max_gap_s >= 0.05
    assert r.final_target > 7  # the target adapted to the stalls


def test_stall_longer_than_buffer_underflows_and_stops_everything():
    pos, vel, seg = synthetic_arrays(100, 10, amplitude_qc=5000)
    r = simulate(pos, vel, seg, NODES, stalls=[(0.3, 0.4)])
    assert not r.completed and r.stop is not None and r.stop.kind == "underflow"
    assert r.underflows > 0
    # every axis got the stop command (or had stopped itself by underflow)
    assert all(n.stop_command_at is not None or n.underflows for n in r.nodes.values())


def test_node_dies_every_axis_stops_within_one_segment_of_detection():
    pos, vel, seg = synthetic_arrays(100, 20)
    r = simulate(pos, vel, seg, NODES, node_faults={7: NodeFaults(die_at=0.4)})
    assert r.stop is not None and r.stop.kind == "silent" and r.stop.node == 7
    for n, t in r.stop_times.items():
        if n != 7:
            assert t is not None and t - r.stop_detected_at <= 0.020


def test_lost_record_frames_detected():
    pos, vel, seg = synthetic_arrays(100, 20, amplitude_qc=5000)
    r = simulate(pos, vel, seg, NODES, node_faults={4: NodeFaults(drop_records={20, 21, 22})})
    assert r.stop is not None and r.stop.node == 4


def test_host_cpu_per_cycle_is_measured():
    pos, vel, seg = synthetic_arrays(40, 10)
    r = simulate(pos, vel, seg, NODES)
    assert r.completed and 0 < r.host_cpu_ms_mean < 50
    assert np.isfinite(r.host_cpu_ms_p99)


def test_host_heartbeat_runs_and_a_normal_trial_completes():
    pos, vel, seg = synthetic_arrays(40, 20)
    r = simulate(pos, vel, seg, NODES)
    assert r.completed and r.host_heartbeat.cob_id == 0x77F
    assert all(n.heartbeats_consumed >= 8 and not n.heartbeat_timeouts for n in r.nodes.values())


def test_host_dies_every_node_faults_on_the_heartbeat_timeout_and_stops():
    """The host process dies 1 s into the trial: its heartbeat, SYNC and loop stop, nothing more is
    sent (not even a stop). 100 ms segments: the FIFOs hold more than the 300 ms time-out, so it is
    the heartbeat consumer, not an underflow, that stops every drive, within the time-out."""
    from snakecli.hardware.epos2 import objects as ob
    from snakecli.hardware.epos2.state import State

    pos, vel, seg = synthetic_arrays(40, 100, amplitude_qc=40000)
    r = simulate(pos, vel, seg, NODES, host_dies_at=1.0, settle_s=1.0)
    assert not r.completed and r.host_died_at is not None
    timeout = r.host_heartbeat.timeout_ms / 1000.0
    last = r.last_host_heartbeat
    assert r.host_died_at - r.host_heartbeat.period_s <= last <= r.host_died_at
    for n, node in r.nodes.items():
        assert node.stop_command_at is None  # the dead host sent no stop
        assert len(node.heartbeat_timeouts) == 1, n
        t_fault = node.heartbeat_timeouts[0]
        assert abs(t_fault - (last + timeout)) < 0.001, (n, t_fault, last)
        assert (t_fault, ob.EMCY_HEARTBEAT) in node.emcy_sent
        assert node.underflows == 0 and node.state is State.FAULT and not node.ip_running
        assert node.velocity_demand(node.now) == 0  # ramped down to standstill
    assert r.underflows == 0


def test_only_the_heartbeat_stops_drives_fault_with_0x8130_and_the_host_names_it():
    """hostdead: the heartbeat stops, the host keeps streaming; the drives still fault on it."""
    pos, vel, seg = synthetic_arrays(60, 20)
    r = simulate(pos, vel, seg, NODES, heartbeat_stops_at=0.2)
    assert r.stop is not None and r.stop.kind == "emcy" and r.stop.code == 0x8130
    assert "life guard / heartbeat error" in r.stop.message
    timeout = r.host_heartbeat.timeout_ms / 1000.0
    assert all(len(n.heartbeat_timeouts) == 1 and n.heartbeat_timeouts[0] <= r.host_died_at + timeout + 1e-9
               for n in r.nodes.values())
    assert r.stop_detected_at - (r.last_host_heartbeat + timeout) < 0.03  # seen within a host tick or two
