"""The figures of one simulated trial (pure numpy): errors at the via points and the report's summary.

:func:`summarize_simulation` gives the contour error (total, in-plane, out-of-plane: see
:func:`snakecli.core.evaluation.polyline.contour_error`), the via-point errors, peak and RMS
velocity and acceleration of motors (deg/s, deg/s² at the motor shaft), joints (deg/s, deg/s²) and
CLCS (mm/s, mm/s²), and the time to complete — over the whole trial and over the path without the
lead-in. :mod:`snakecli.core.comparison` puts several trials side by side.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from snakecli.core.actuators import rpm_to_deg_s
from snakecli.core.evaluation.polyline import point_to_polyline
from snakecli.core.plan import Plan
from snakecli.core.simulation import Simulation


def via_errors(tip: np.ndarray, segment: np.ndarray, t: np.ndarray, waypoints: np.ndarray, t_rec: np.ndarray,
                rec_segment: np.ndarray, *, ends: np.ndarray | None = None,
                around: tuple[int, int] = (0, 1)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors at the via points waypoints[j], j ≥ 1.

    ``ends[j − 1]`` is the segment whose last record reaches via point j (default j − 1: a path's
    segment j − 1 ends at its vertex j; a calibration trial's hold 2j − 1), and the closest
    approach is sought over segments ends[j − 1] + around[0] … ends[j − 1] + around[1].

    Returns (turn, closest, times): ``turn`` (V,) mm is the distance from the via point to the
    tip at the record that ends segment j−1 (where the motion turns toward the next point: a
    vertex of the two-level method, the record where the iterative method's tolerance test
    passed) — the error the tolerance leaves; ``closest`` (V,) mm the closest approach of the tip
    path over segments j−1 and j (an overshooting robot passes near the point and still turns
    beyond it, Fig. 3(b)); ``times`` (V,) s of the turn.
    """
    turn, closest, times = [], [], []
    for j in range(1, len(waypoints)):
        e = j - 1 if ends is None else int(ends[j - 1])
        recs = np.nonzero(rec_segment == e)[0]
        tk = float(t_rec[recs[-1]]) if recs.size else float(t[-1])
        i_turn = min(int(np.searchsorted(t, tk - 1e-9)), tip.shape[0] - 1)
        turn.append(float(np.linalg.norm(tip[i_turn] - waypoints[j])))
        times.append(float(t[i_turn]))
        sel = np.nonzero((segment >= e + around[0]) & (segment <= e + around[1]))[0]
        if sel.size == 0:
            closest.append(turn[-1])
            continue
        lo, hi = int(sel[0]), int(sel[-1]) + 1
        d = np.linalg.norm(tip[lo:hi] - waypoints[j], axis=1)
        i = int(np.argmin(d))
        a, b = max(0, i - 1), min(hi - lo, i + 2)
        c = point_to_polyline(waypoints[j][None], tip[lo + a:lo + b])
        closest.append(float(min(d[i], c.distance[0])))
    return np.array(turn), np.array(closest), np.array(times)


def _stats(x: np.ndarray, scale: float = 1.0) -> dict[str, float]:
    """Peak |x| and RMS of ``x`` times ``scale`` (NaNs left out; all NaN: NaN), without copying ``x``."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return {"peak": float("nan"), "rms": float("nan")}
    peak = max(float(a.max()), -float(a.min()))
    if np.isfinite(peak):
        flat = a.ravel()
        return {"peak": peak * abs(scale), "rms": float(np.sqrt(np.dot(flat, flat) / a.size)) * abs(scale)}
    if np.all(np.isnan(a)):
        return {"peak": float("nan"), "rms": float("nan")}
    b = np.abs(a)
    return {"peak": float(np.nanmax(b)) * abs(scale), "rms": float(np.sqrt(np.nanmean(b * b))) * abs(scale)}


def _per_section(x: np.ndarray, per: int, scale: float = 1.0) -> list[float]:
    a = np.maximum(x.max(axis=0), -x.min(axis=0)) * abs(scale)
    return [float(v) for v in a.reshape(-1, per).max(axis=1)]


def period_changes(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per-period changes of a planner output: |v(k) − v(k−1)| / (t(k) − t(k−1)) between the
    consecutive records of ``values`` (N, m) at times ``t`` (N,) s. Returns (N − 1, m).

    >>> period_changes(np.array([[5.0], [2.0], [2.0], [0.0]]), np.array([0.0, 0.5, 1.0, 1.5])).ravel().tolist()
    [6.0, 0.0, 4.0]
    """
    v = np.asarray(values, dtype=float)
    return np.abs(np.diff(v, axis=0)) / np.diff(np.asarray(t, dtype=float))[:, None]


def per_period_figures(plan: Plan) -> dict[str, float]:
    """The smoothness figures the paper's §IV compares: per-period changes of the planner's outputs
    (the records: motor rpm as deg/s at the shaft, joint rates deg/s, CLCS rates mm/s), peak

    * ``period_*``: over the whole trial, the robot at rest one period before the first record;
    * ``path_period_*``: between the records of the path alone, after the record that ends the
      lead-in (so a record whose rate still carries the lead-in's motion, as a centred rate at the
      first point does, is not counted: the path as if it started at its first point).
    """
    t = np.asarray(plan.t, dtype=float)
    period = float(plan.control_period)
    seg = np.asarray(plan.segment)
    first = int(np.nonzero(seg == 0)[0][-1]) + 1 if plan.lead_in and (seg == 0).any() else 0
    out: dict[str, float] = {}
    for key, values in (("motor_peak_acceleration_deg_s2", rpm_to_deg_s(np.asarray(plan.motor_velocity, dtype=float))),
                        ("joint_peak_acceleration_deg_s2", np.degrees(plan.joint_velocity)),
                        ("cable_peak_acceleration_mm_s2", np.asarray(plan.cable_velocity, dtype=float))):
        rest = np.vstack([np.zeros((1, values.shape[1])), values])
        out[f"period_{key}"] = float(period_changes(rest, np.concatenate([[t[0] - period], t])).max())
        path = period_changes(values[first:], t[first:])
        out[f"path_period_{key}"] = float(path.max()) if path.size else 0.0
    return out


def summary_keep(segment: np.ndarray, lead_in: bool) -> np.ndarray:
    """The samples the path-proper figures use: all but the lead-in's (segment 0), or all."""
    keep = np.asarray(segment) != 0 if lead_in else np.ones(np.shape(segment)[0], dtype=bool)
    return keep if keep.any() else np.ones(np.shape(segment)[0], dtype=bool)


def _rows(x: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``x[keep]``; a view when ``keep`` is one run of rows (the path after its lead-in), not a copy."""
    idx = np.flatnonzero(keep)
    if idx.size and int(idx[-1]) - int(idx[0]) + 1 == idx.size:
        return x[int(idx[0]):int(idx[-1]) + 1]
    return x[keep]


def motor_figures(velocity_rpm: np.ndarray, acceleration_deg_s2: np.ndarray, keep: np.ndarray) -> dict[str, Any]:
    """The motor figures of :func:`summarize_simulation` from the full-rate (M, 3n) arrays."""
    return {"mv": _stats(velocity_rpm, float(rpm_to_deg_s(1.0))), "ma": _stats(acceleration_deg_s2),
            "ma_sec": _per_section(acceleration_deg_s2, 3), "path_ma": _stats(_rows(acceleration_deg_s2, keep)),
            "path_mv": _stats(_rows(velocity_rpm, keep), float(rpm_to_deg_s(1.0)))["peak"]}


def joint_figures(velocity: np.ndarray, acceleration: np.ndarray, keep: np.ndarray) -> dict[str, Any]:
    """The joint figures of :func:`summarize_simulation` from the full-rate (M, 2n) arrays."""
    deg = float(np.degrees(1.0))
    return {"jv": _stats(velocity, deg), "ja": _stats(acceleration, deg), "ja_sec": _per_section(acceleration, 2, deg),
            "path_ja": _stats(_rows(acceleration, keep), deg)}


def cable_figures(velocity: np.ndarray, acceleration: np.ndarray, keep: np.ndarray) -> dict[str, Any]:
    """The CLCS figures of :func:`summarize_simulation` from the full-rate (M, 3n) arrays."""
    return {"cv": _stats(velocity), "ca": _stats(acceleration), "ca_sec": _per_section(acceleration, 3),
            "path_ca": _stats(_rows(acceleration, keep))["peak"]}


def summarize_simulation(sim: Simulation, plan: Plan, axes: dict[str, Any] | None = None) -> dict[str, Any]:
    """The figures of the report, JSON-serialisable, units in the key names.

    Motor figures are at the motor shaft (deg/s = rpm·6, deg/s²); joints in deg/s, deg/s²; CLCS in
    mm/s, mm/s². ``*_per_section`` lists the peak of each section (1-based order). ``axes``: the
    per-axis figures (:func:`motor_figures`, :func:`joint_figures`, :func:`cable_figures` merged)
    computed at the full rate beforehand; needed when ``sim`` keeps its per-axis arrays at some
    samples only (``sim.axis_index``).
    """
    e = sim.contour_error
    keep = summary_keep(sim.segment, plan.lead_in)
    if axes is None:
        if sim.axis_index is not None:
            raise ValueError("a simulation that keeps per-axis arrays at some samples needs their full-rate figures")
        axes = {**motor_figures(sim.motor_velocity_rpm, sim.motor_acceleration_deg_s2, keep),
                **joint_figures(sim.joint_velocity, sim.joint_acceleration, keep),
                **cable_figures(sim.cable_velocity, sim.cable_acceleration, keep)}
    mv, ma, jv, ja, cv, ca = (axes[k] for k in ("mv", "ma", "jv", "ja", "cv", "ca"))
    speed = np.linalg.norm(sim.tip_velocity, axis=1)
    inp, oop = _stats(sim.in_plane_error), _stats(sim.out_of_plane_error)
    out: dict[str, Any] = {
        "method": sim.method,
        "rate_ms": sim.rate * 1000.0,
        "samples": int(sim.t.shape[0]),
        "time_to_complete_s": float(sim.t[-1]),
        "records": plan.samples,
        "control_period_s": plan.control_period,
        "contour_rmse_mm": float(np.sqrt(np.mean(e * e))),
        "contour_max_mm": float(e.max()),
        "contour_mean_mm": float(e.mean()),
        "in_plane_rmse_mm": inp["rms"],
        "in_plane_max_mm": inp["peak"],
        "out_of_plane_rmse_mm": oop["rms"],
        "out_of_plane_max_mm": oop["peak"],
        "via_point_errors_mm": [float(x) for x in sim.via_errors],
        "via_point_closest_mm": [float(x) for x in sim.via_closest],
        "via_point_max_mm": float(np.nanmax(sim.via_errors)) if sim.via_errors.size else 0.0,
        "via_point_mean_mm": float(np.nanmean(sim.via_errors)) if sim.via_errors.size else 0.0,
        "tip_peak_speed_mm_s": float(speed.max()),
        "motor_peak_velocity_deg_s": mv["peak"], "motor_rms_velocity_deg_s": mv["rms"],
        "motor_peak_acceleration_deg_s2": ma["peak"], "motor_rms_acceleration_deg_s2": ma["rms"],
        "joint_peak_velocity_deg_s": jv["peak"], "joint_rms_velocity_deg_s": jv["rms"],
        "joint_peak_acceleration_deg_s2": ja["peak"], "joint_rms_acceleration_deg_s2": ja["rms"],
        "cable_peak_velocity_mm_s": cv["peak"], "cable_rms_velocity_mm_s": cv["rms"],
        "cable_peak_acceleration_mm_s2": ca["peak"], "cable_rms_acceleration_mm_s2": ca["rms"],
        "motor_peak_acceleration_deg_s2_per_section": axes["ma_sec"],
        "joint_peak_acceleration_deg_s2_per_section": axes["ja_sec"],
        "cable_peak_acceleration_mm_s2_per_section": axes["ca_sec"],
        "cable_inverse_residual_mm": float(sim.inverse_residual.max()),
    }
    # the same smoothness and error figures on the path proper, without the lead-in from the
    # start pose (which leaves the straight, singular pose: its joint rates grow like √t there)
    ep = e[keep]
    path_ja, path_ma = axes["path_ja"], axes["path_ma"]
    out.update({
        "path_contour_rmse_mm": float(np.sqrt(np.mean(ep * ep))),
        "path_contour_max_mm": float(ep.max()),
        "path_motor_peak_acceleration_deg_s2": path_ma["peak"],
        "path_motor_rms_acceleration_deg_s2": path_ma["rms"],
        "path_motor_peak_velocity_deg_s": axes["path_mv"],
        "path_joint_peak_acceleration_deg_s2": path_ja["peak"],
        "path_joint_rms_acceleration_deg_s2": path_ja["rms"],
        "path_cable_peak_acceleration_mm_s2": axes["path_ca"],
    })
    out.update(per_period_figures(plan))
    for key in ("lead_in_kind", "velocity_convention"):
        if key in plan.info:
            out[key] = plan.info[key]
    if "tolerance_mm" in plan.info:
        out["tolerance_mm"] = float(plan.info["tolerance_mm"])
    return out
