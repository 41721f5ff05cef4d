"""The buffer controller on a simulated clock: fill model, target adaptation, budget, feedback check."""

import math

import numpy as np

from snakecli.hardware.buffer import BufferController


def make(n=200, seg=20, m=4, tick=0.005, rate=math.inf):
    s = np.full(n, seg)
    s[-1] = 0
    return BufferController(s, m, tick_s=tick, records_per_s=rate)


def run(ctl, t_end, tick, stalls=()):
    """Drive the controller with a perfect clock plus stalls; returns the depth seen at each segment start."""
    t = 0.0
    ctl.mark_sent(ctl.plan(t), t)
    ctl.start(t)
    mins = []
    while t < t_end:
        t += tick
        for at, dur in stalls:
            if at <= t < at + tick:
                t += dur
        ctl.observe_tick(t)
        if not ctl.all_sent:
            mins.append(int(ctl.depth(t).min()))
        ctl.mark_sent(ctl.plan(t), t)
    return mins


def test_consumption_schedule():
    ctl = make(n=5, seg=10)
    ctl.start(1.0)
    assert [ctl.consumed(1.0 + x) for x in (-0.001, 0.0, 0.0099, 0.010, 0.040, 9.0)] == [0, 1, 1, 2, 5, 5]


def test_steady_streaming_keeps_target_and_never_empties():
    ctl = make()
    mins = run(ctl, 4.1, 0.005)
    assert min(mins) >= ctl.params.underflow_level + 1
    assert ctl.all_sent and (ctl.sent == 200).all()
    assert ctl.max_depth.max() <= ctl.params.overflow_level - 1


def test_stall_raises_target_and_is_survived():
    ctl = make()
    before = ctl.target
    mins = run(ctl, 4.1, 0.005, stalls=[(1.0, 0.05)])
    assert ctl.target > before  # adapted to the observed 50 ms gap
    assert ctl.max_gap_s >= 0.05
    assert min(mins) >= 1  # the drive never ran dry during the stall


def test_token_bucket_limits_catch_up_lowest_first():
    ctl = make(m=4, rate=100.0)  # 100 records/s for 4 nodes
    ctl.sent[:] = [5, 3, 4, 3]
    ctl.start(0.0)
    ctl._tokens = 3.0
    want = ctl.plan(0.0)
    assert want.sum() == 3
    assert want[1] >= 1 and want[3] >= 1  # the two emptiest got served first


def test_feedback_contradiction_detected():
    ctl = make(n=100, seg=20, m=2)
    ctl.mark_sent(np.array([20, 20]), 0.0)
    ctl.start(0.0)
    # at t = 0.1 s the host knows of 20 - 6 = 14 records; an underflow warning means ≤ 4 in the drive
    assert ctl.check_feedback(0, 0x4001 | 0x8000, 0.1, 0.005) is not None
    assert ctl.check_feedback(1, 0xC000, 0.1, 0.005) is None
