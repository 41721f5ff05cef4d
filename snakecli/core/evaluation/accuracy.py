"""Accuracy of one recording against the desired path (paper §V.C, Table IV).

Per path-phase point: the contour error (shortest distance to the desired polyline), split into
its in-plane and out-of-plane parts along the normal of the path's best-fit plane
(:func:`~snakecli.core.evaluation.polyline.contour_error`, the definition ``snake simulate`` uses
too), the error vector's robot-frame components, and — a different number — the time-based
tracking error ‖q(t) − r(t)‖ against the planned trajectory after time alignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core.evaluation.polyline import contour_error
from snakecli.core.evaluation.reference import Reference
from snakecli.core.evaluation.registration import MIN_POINTS, Registration, refine_time_offset, register
from snakecli.core.evaluation.rigid import Rigid
from snakecli.core.evaluation.stats import ErrorStats, error_stats
from snakecli.core.evaluation.timing import estimate_time_offset
from snakecli.errors import EvaluationError


@dataclass(frozen=True)
class AccuracyResult:
    """Per-point errors (n path-phase points) and their statistics.

    Attributes:
        t: (n,) trial time, s.  position: (n, 3) recorded points in the robot frame, mm.
        index: (n,) index of each point in the recording's good points.
        contour, in_plane: (n,) mm.  out_of_plane: (n,) signed mm (along the path plane normal);
        contour² = in_plane² + out_of_plane².
        error_vector: (n, 3) point minus its closest path point, robot frame, mm.
        path_arc: (n,) arc length of the closest path point along the desired path, mm.
        tracking: (n,) time-based tracking error ‖q(t) − r(t)‖, mm.
        transform: robot_from_tracker used: the registration's, the ``frame`` given, or the
            identity (``registered`` False and no frame: the recording is in the robot frame).
        frame_given: the transform is a known frame from outside the trial (``frame``), not fitted.
        time_offset_s: ``t_trial = t_recording − time_offset_s``.
        registration: details when registered.
        excluded: good points outside the path phase (before/after it, lead-in).
        dropped: points the tracker flagged or lost.
    """

    t: np.ndarray
    position: np.ndarray
    index: np.ndarray
    contour: np.ndarray
    in_plane: np.ndarray
    out_of_plane: np.ndarray
    error_vector: np.ndarray
    path_arc: np.ndarray
    tracking: np.ndarray
    transform: Rigid
    registered: bool
    time_offset_s: float
    registration: Registration | None
    excluded: int
    dropped: int
    frame_given: bool = False

    def stats(self, which: str) -> ErrorStats:
        """Statistics of ``contour``, ``in_plane``, ``out_of_plane`` (magnitudes) or ``tracking``."""
        e = {"contour": self.contour, "in_plane": self.in_plane,
             "out_of_plane": np.abs(self.out_of_plane), "tracking": self.tracking}[which]
        return error_stats(e, self.dropped)

    def per_axis(self) -> dict[str, dict[str, float]]:
        """Mean, RMS and max |·| of the contour error vector per robot axis, mm."""
        out = {}
        for k, name in enumerate("xyz"):
            c = self.error_vector[:, k]
            out[name] = {"mean_mm": float(c.mean()), "rmse_mm": float(np.sqrt(np.mean(c * c))),
                         "max_abs_mm": float(np.abs(c).max())}
        return out


def evaluate_accuracy(t_rec: np.ndarray, p_rec: np.ndarray, reference: Reference, *,
                      register_frames: bool = True, time_offset_s: float | None = None,
                      align: str = "fit", dropped: int = 0, turns: int = 4, flips: bool = True,
                      step_s: float = 1.0, f_scale_mm: float = 0.5, frame: Rigid | None = None) -> AccuracyResult:
    """Accuracy of a recording (good points only).

    Args:
        t_rec: (N,) s, recording clock (a measurement's ``t``: already near the trial's clock).
        p_rec: (N, 3) mm, tracker frame (robot frame with ``register_frames`` False).
        reference: the trial's planned trajectory and desired path.
        time_offset_s: fixed offset (``t_trial = t_rec − offset``); default estimated
            (``align`` ``fit`` or ``onset``, frame-free), then refined after registration.
        dropped: tracker-dropped count carried into the statistics.
        frame: a known robot_from_tracker (a calibration's): the recording is mapped into the robot
            frame by it, with no rigid best fit (``register_frames`` must be False); the time offset
            is estimated and refined as without registration.
    """
    t_rec = np.asarray(t_rec, dtype=float)
    p_rec = np.asarray(p_rec, dtype=float)
    if t_rec.size < MIN_POINTS:
        raise EvaluationError(f"only {t_rec.size} good points in the recording (need {MIN_POINTS})")
    if frame is not None and register_frames:
        raise ValueError("a known frame and a registration exclude each other")
    fixed = time_offset_s is not None
    if not fixed:
        time_offset_s = estimate_time_offset(t_rec, p_rec, reference.t, reference.position, method=align).offset_s
    window = 0.0 if fixed else 0.5
    reg: Registration | None = None
    if register_frames:
        reg = register(t_rec, p_rec, reference, time_offset_s=time_offset_s, turns=turns, flips=flips,
                       step_s=step_s, f_scale_mm=f_scale_mm, time_window_s=max(window, 1e-9))
        transform = reg.robot_from_tracker
        offset = time_offset_s if fixed else reg.time_offset_s
    else:
        transform = Rigid.identity() if frame is None else frame
        sel0 = reference.on_path(t_rec - time_offset_s)
        offset = time_offset_s if fixed or not sel0.any() else refine_time_offset(
            transform.apply(p_rec[sel0]), t_rec[sel0], reference, time_offset_s)
    t_trial = t_rec - offset
    sel = reference.on_path(t_trial)
    if np.count_nonzero(sel) < MIN_POINTS:
        raise EvaluationError(f"only {np.count_nonzero(sel)} recorded points fall on the path phase of the trial")
    q = transform.apply(p_rec[sel])
    ts = t_trial[sel]
    ce = contour_error(q, reference.waypoints, reference.path_plane().normal)
    tracking = np.linalg.norm(q - reference.position_at(ts), axis=1)
    return AccuracyResult(
        t=ts, position=q, index=np.nonzero(sel)[0], contour=ce.closest.distance, in_plane=ce.in_plane,
        out_of_plane=ce.out_of_plane, error_vector=ce.vector, path_arc=ce.closest.arc_length, tracking=tracking,
        transform=transform, registered=register_frames, time_offset_s=float(offset), registration=reg,
        excluded=int(t_rec.size - np.count_nonzero(sel)), dropped=int(dropped), frame_given=frame is not None,
    )
