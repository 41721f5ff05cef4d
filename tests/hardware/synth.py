"""Synthetic trials for the hardware tests: 36 sinusoidal motor trajectories (no planner needed)."""

from __future__ import annotations

import numpy as np

NODES = tuple(range(1, 37))
CPT = 2000


def synthetic_arrays(samples: int = 30, segment_ms: int = 20, nodes: int = 36, amplitude_qc: float = 5000.0,
                     cycles: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position (N,M) qc, velocity (N,M) rpm, segment_ms (N,)) of rest-to-rest sinusoids.

    Node j moves amp_j·(1 − cos(2π·cycles·s))/2·(−1)^j with s = t/T, so it starts and ends at 0
    with zero velocity; velocities are the exact derivative in rpm.
    """
    n = samples
    seg = np.full(n, segment_ms, dtype=np.int64)
    seg[-1] = 0
    t = np.arange(n) * segment_ms / 1000.0
    total = t[-1]
    s = t / total
    amp = amplitude_qc * (0.5 + np.arange(nodes) / nodes) * np.where(np.arange(nodes) % 2, -1.0, 1.0)
    pos = amp[None, :] * (1 - np.cos(2 * np.pi * cycles * s))[:, None] / 2
    vel_qc_s = amp[None, :] * (np.pi * cycles / total) * np.sin(2 * np.pi * cycles * s)[:, None]
    vel_rpm = vel_qc_s * 60.0 / CPT
    position = np.rint(pos).astype(np.int64)
    velocity = np.rint(vel_rpm).astype(np.int64)
    position[-1] = 0
    velocity[-1] = 0
    velocity[0] = 0
    return position, velocity, seg


def synthetic_plan(samples: int = 30, segment_ms: int = 20, **kw):
    """A :class:`snakecli.core.plan.Plan` around :func:`synthetic_arrays`."""
    from snakecli.core.plan import Plan

    pos, vel, seg = synthetic_arrays(samples, segment_ms, **kw)
    n, m = pos.shape
    z3 = np.zeros((n, 3))
    return Plan(
        method="two-level", control_period=segment_ms / 1000.0, t=np.arange(n) * segment_ms / 1000.0,
        position=z3, velocity=z3, acceleration=z3, orientation=np.tile([0, 0, 0, 1.0], (n, 1)),
        segment=np.zeros(n, dtype=int), lead_in=False, joint_angle=np.zeros((n, 24)),
        joint_velocity=np.zeros((n, 24)), cable_length=np.zeros((n, m)), cable_change=np.zeros((n, m)),
        cable_velocity=np.zeros((n, m)), motor_position=pos, motor_velocity=vel, segment_ms=seg,
        nodes=np.array(NODES[:m]), waypoints=np.zeros((2, 3)), ik_residual=np.zeros(n),
    )
