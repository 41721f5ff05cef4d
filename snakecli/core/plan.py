"""The result of planning: one frozen value with every per-sample array of a trial.

Both planners (:mod:`snakecli.core.two_level`, :mod:`snakecli.core.iterative`) return a
:class:`Plan`; :mod:`snakecli.io.trial` writes it to and reads it from MCAP (kind ``plan``).
Shapes: N samples on the control-period grid, n sections (2n joints, 3n cables).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Plan:
    """A planned trial.

    Attributes (units mm, rad, s unless said):
        method: ``"two-level"`` or ``"iterative"``.
        control_period: T, s.
        t: (N,) s since start, t[0] = 0.
        position, velocity, acceleration: (N, 3) task-space tip, mm, mm/s, mm/s².
        orientation: (N, 4) tip orientation quaternion (x, y, z, w).
        segment: (N,) int, 0-based path segment (lead-in is segment 0 when ``lead_in``).
        lead_in: whether segment 0 is the lead-in from the start pose.
        joint_angle, joint_velocity: (N, 2n) rad, rad/s.
        cable_length, cable_change, cable_velocity: (N, 3n) mm, mm, mm/s.
        motor_position: (N, 3n) int64 quadcounts (relative to the start pose).
        motor_velocity: (N, 3n) int64 rpm.
        segment_ms: (N,) int time to the next record, 0 on the last.
        nodes: (3n,) CAN node id per cable.
        waypoints: (M, 3) the path's points (after any lead-in start point), mm.
        ik_residual: (N,) mm, tip position error left by the IK (model).
        info: extra figures (segment durations, tolerance, ...), JSON-serialisable.
    """

    method: str
    control_period: float
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    orientation: np.ndarray
    segment: np.ndarray
    lead_in: bool
    joint_angle: np.ndarray
    joint_velocity: np.ndarray
    cable_length: np.ndarray
    cable_change: np.ndarray
    cable_velocity: np.ndarray
    motor_position: np.ndarray
    motor_velocity: np.ndarray
    segment_ms: np.ndarray
    nodes: np.ndarray
    waypoints: np.ndarray
    ik_residual: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if self.t.size else 0.0
