"""Repeatability: a trial against a reference trial at corresponding points (paper Table III).

Both recordings are in the tracker's frame; by default they are *not* re-registered (that would
hide drift). Points correspond

* by time since motion start (``match="time"``): the motion starts (same speed threshold on both)
  are aligned, then the shift is refined by the speed-profile fit within ± ``shift_window_s``; or
* by arc length along each recording since its motion start (``match="arclength"``), computed on
  positions smoothed over ``smooth`` samples.

The reference is interpolated between its two neighbouring samples only when they are not
separated by a gap (a beam break); trial points with no such pair are left out and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from snakecli.core.evaluation.rigid import Rigid, kabsch
from snakecli.core.evaluation.stats import ErrorStats, error_stats
from snakecli.core.evaluation.timing import estimate_time_offset, max_gap_for, motion_end, motion_onset, speed_profile
from snakecli.errors import EvaluationError


@dataclass(frozen=True)
class RepeatabilityResult:
    """Per-point differences of a trial from its reference.

    Attributes:
        t: (n,) s since the trial's motion start.  index: (n,) index in the trial's good points.
        error: (n,) mm.  vector: (n, 3) trial minus reference (tracker frame, or the reference's
        frame after ``register``), mm.  position, reference_position: (n, 3) mm.
        match: ``time`` or ``arclength``.  shift_s: t_reference = t_trial − shift_s.
        transform: ref_from_trial when registered, else identity.
        unmatched: trial points in the motion window with no reference counterpart.
        dropped: tracker-dropped points of both recordings.
    """

    t: np.ndarray
    index: np.ndarray
    error: np.ndarray
    vector: np.ndarray
    position: np.ndarray
    reference_position: np.ndarray
    match: str
    shift_s: float
    registered: bool
    transform: Rigid
    unmatched: int
    dropped: int

    def stats(self) -> ErrorStats:
        return error_stats(self.error, self.dropped)


def _interp_no_gap(x: np.ndarray, xs: np.ndarray, ys: np.ndarray, ok_step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ys (K, 3) at x (n,) over increasing xs (K,), only inside steps
    flagged ``ok_step`` (K-1,). Returns values (n, 3) and a validity mask (n,)."""
    j = np.searchsorted(xs, x, side="right")
    inside = (j >= 1) & (j <= xs.size - 1) | (x == xs[-1])
    j = np.clip(j, 1, xs.size - 1)
    valid = inside & ok_step[j - 1]
    span = xs[j] - xs[j - 1]
    u = np.where(span > 0, (x - xs[j - 1]) / np.where(span > 0, span, 1.0), 0.0)
    vals = ys[j - 1] + u[:, None] * (ys[j] - ys[j - 1])
    return vals, valid


def _arc_length(t: np.ndarray, p: np.ndarray, gap: float, smooth: int) -> tuple[np.ndarray, np.ndarray]:
    """Arc length (N,) mm of smoothed positions, and per-step 'no gap' flags (N-1,)."""
    ok = np.diff(t) <= gap
    ps = p.copy()
    starts = np.concatenate([[0], np.nonzero(~ok)[0] + 1, [t.size]])
    for a, b in zip(starts[:-1], starts[1:]):
        if b - a >= smooth > 1:
            ps[a:b] = uniform_filter1d(p[a:b], size=smooth, axis=0, mode="nearest")
    steps = np.linalg.norm(np.diff(ps, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)]), ok


def compare_trials(t_trial: np.ndarray, p_trial: np.ndarray, t_ref: np.ndarray, p_ref: np.ndarray, *,
                   match: str = "time", register_frames: bool = False, onset_fraction: float = 0.1,
                   shift_window_s: float = 2.0, smooth: int = 5, dropped: int = 0,
                   threshold_mm_s: float | None = None, shift_s: float | None = None) -> RepeatabilityResult:
    """Compare a trial (N,)/(N, 3) with a reference recording (K,)/(K, 3) (s, mm; good points).

    ``shift_s`` (``t_ref = t_trial − shift_s``) fixes the time correspondence, e.g. 0 when both
    recordings are already on their trials' clocks; by default it is estimated (motion starts
    aligned, then the speed-profile fit).
    """
    t_trial = np.asarray(t_trial, dtype=float)
    p_trial = np.asarray(p_trial, dtype=float)
    t_ref = np.asarray(t_ref, dtype=float)
    p_ref = np.asarray(p_ref, dtype=float)
    if t_trial.size < 10 or t_ref.size < 10:
        raise EvaluationError("too few good points to compare trials (need 10 in each)")
    if threshold_mm_s is None:
        peak = max(float(speed_profile(t, p).speed.max()) for t, p in ((t_trial, p_trial), (t_ref, p_ref)))
        threshold_mm_s = onset_fraction * peak
    on_trial = motion_onset(t_trial, p_trial, threshold_mm_s)
    on_ref = motion_onset(t_ref, p_ref, threshold_mm_s)
    end_trial = motion_end(t_trial, p_trial, threshold_mm_s)
    window = (t_trial >= on_trial) & (t_trial <= end_trial)
    gap_ref = max_gap_for(t_ref)
    if match == "time" and shift_s is not None:
        shift = float(shift_s)
        ok_step = np.diff(t_ref) <= gap_ref
        ref_at, valid = _interp_no_gap(t_trial - shift, t_ref, p_ref, ok_step)
    elif match == "time":
        guess = on_trial - on_ref
        shift = estimate_time_offset(t_trial, p_trial, t_ref, p_ref, ref_is_plan=False,
                                     bounds=(guess - shift_window_s, guess + shift_window_s)).offset_s
        ok_step = np.diff(t_ref) <= gap_ref
        ref_at, valid = _interp_no_gap(t_trial - shift, t_ref, p_ref, ok_step)
    elif match == "arclength":
        shift = on_trial - on_ref
        s_trial, _ = _arc_length(t_trial, p_trial, max_gap_for(t_trial), smooth)
        s_ref, ok_step = _arc_length(t_ref, p_ref, gap_ref, smooth)
        i0_t = int(np.searchsorted(t_trial, on_trial))
        i0_r = int(np.searchsorted(t_ref, on_ref))
        s_trial = s_trial - s_trial[min(i0_t, t_trial.size - 1)]
        s_ref_rel = s_ref - s_ref[min(i0_r, t_ref.size - 1)]
        # arc length is non-decreasing; make it strictly increasing for the search
        s_ref_rel = s_ref_rel + 1e-9 * np.arange(s_ref_rel.size)
        ref_at, valid = _interp_no_gap(s_trial, s_ref_rel, p_ref, ok_step)
        valid &= s_trial >= 0
    else:
        raise ValueError(f"match must be 'time' or 'arclength', not {match!r}")
    use = window & valid
    if np.count_nonzero(use) < 10:
        raise EvaluationError("fewer than 10 corresponding points between the trial and its reference")
    p = p_trial[use]
    r = ref_at[use]
    transform = Rigid.identity()
    if register_frames:
        transform = kabsch(p, r)
        p = transform.apply(p)
    vec = p - r
    return RepeatabilityResult(
        t=t_trial[use] - on_trial, index=np.nonzero(use)[0], error=np.linalg.norm(vec, axis=1), vector=vec,
        position=p, reference_position=r, match=match, shift_s=float(shift), registered=register_frames,
        transform=transform, unmatched=int(np.count_nonzero(window & ~valid)), dropped=int(dropped),
    )
