"""The reference a recording is judged against: the planned trajectory and the desired path.

Built from a :class:`snakecli.core.plan.Plan` (or plain arrays), in the robot frame:

* ``t`` (K,) s and ``position`` (K, 3) mm: planned tip positions with their times (the trial's
  timing, used for time alignment and to break the path's symmetries);
* ``segment`` (K,) and ``lead_in``: which samples belong to the lead-in (segment 0 when
  ``lead_in``), which are not part of the desired path;
* ``waypoints`` (M, 3) mm: the desired path polyline for the contour error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core.evaluation.rigid import Plane, fit_plane


@dataclass(frozen=True)
class Reference:
    """Planned trajectory (robot frame) and desired path polyline; see the module docstring."""

    t: np.ndarray
    position: np.ndarray
    waypoints: np.ndarray
    segment: np.ndarray
    lead_in: bool = False

    def __post_init__(self) -> None:
        if self.t.ndim != 1 or self.position.shape != (self.t.size, 3):
            raise ValueError("Reference: t must be (K,) and position (K, 3)")
        if self.t.size < 2 or np.any(np.diff(self.t) <= 0):
            raise ValueError("Reference: t must be strictly increasing with at least 2 samples")
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 3 or self.waypoints.shape[0] < 2:
            raise ValueError("Reference: waypoints must be (M, 3) with M >= 2")

    @staticmethod
    def from_arrays(t: np.ndarray, position: np.ndarray, waypoints: np.ndarray,
                    segment: np.ndarray | None = None, lead_in: bool = False) -> "Reference":
        t = np.asarray(t, dtype=float)
        seg = np.zeros(t.size, dtype=np.int64) if segment is None else np.asarray(segment, dtype=np.int64)
        return Reference(t, np.asarray(position, dtype=float), np.asarray(waypoints, dtype=float), seg, bool(lead_in))

    @staticmethod
    def from_plan(plan) -> "Reference":
        """From a :class:`snakecli.core.plan.Plan`. When the plan's waypoints start with the
        lead-in's start pose, that point is not part of the desired path and is left out."""
        wp = np.asarray(plan.waypoints, dtype=float)
        if plan.lead_in and wp.shape[0] >= 3 and np.linalg.norm(wp[0] - np.asarray(plan.position)[0]) < 1e-6:
            wp = wp[1:]
        return Reference.from_arrays(plan.t, plan.position, wp, plan.segment, plan.lead_in)

    # -- timing ----------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def path_start(self) -> float:
        """Trial time (s) at which the desired path begins (end of the lead-in, if any)."""
        if not self.lead_in:
            return float(self.t[0])
        on_path = np.nonzero(self.segment > 0)[0]
        if on_path.size == 0:
            return float(self.t[-1])
        return float(self.t[max(on_path[0] - 1, 0)])

    @property
    def path_end(self) -> float:
        return float(self.t[-1])

    def on_path(self, t: np.ndarray) -> np.ndarray:
        """(N,) bool: trial times that fall in the path phase [path_start, path_end]."""
        t = np.asarray(t, dtype=float)
        return (t >= self.path_start) & (t <= self.path_end)

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """Planned positions (N, 3) mm at trial times (N,) s, linear, held before/after the plan."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.t, self.position[:, d]) for d in range(3)], axis=1)

    # -- geometry --------------------------------------------------------------------------
    def path_plane(self) -> Plane:
        """Least-squares plane of the desired path (its waypoints, densified per segment)."""
        return fit_plane(self.dense_path())

    def dense_path(self, step_mm: float = 1.0) -> np.ndarray:
        """The desired polyline resampled every ``step_mm`` (so each side weighs by its length)."""
        from snakecli.core.evaluation.polyline import cumulative_length, point_at_arc_length

        L = cumulative_length(self.waypoints)[-1]
        n = max(int(np.ceil(L / step_mm)), 3)
        return point_at_arc_length(self.waypoints, np.linspace(0.0, L, n))
