"""The paper's two-level method (§III.C).

Upper level: each path segment gets a time-optimal rest-to-rest double-S profile under v_max,
a_max, j_max (:mod:`snakecli.core.trajectory`), stretched by less than one control period so
its duration is a whole number of periods — every vertex then lands exactly on a sample — and
sampled from the closed form. A lead-in segment joins the start pose's tip to the first point
(a curve leaving a singular start pose tangent to the directions the tip can move in there).
Lower level: per sample, DLS IK from the previous sample to a tight tolerance (tip on the planned
point ≪ 1 µm in the model, orientation held or interpolated), joint velocities from the
velocity-level inverse, then cables, CLCS and motor PVT (:mod:`snakecli.core.lower_level`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from snakecli.core import kernels
from snakecli.core.ik import DLSSolver
from snakecli.core.kinematics import forward_kinematics, velocity_jacobian
from snakecli.core.lead_in import LeadInCurve
from snakecli.core.lower_level import build_plan
from snakecli.core.model import Robot
from snakecli.core.path import PathSpec
from snakecli.core.plan import Plan
from snakecli.core.so3 import matrix_from_quat, quat_from_matrix, rotation_log
from snakecli.core.trajectory import DoubleS, TrialBounds, grid_duration
from snakecli.errors import Unreachable

Progress = Callable[[int, int], None]

#: c of the IK start guess θₖ₋₁ + c·(θₖ₋₁ − θₖ₋₂) in :func:`plan_two_level` (0 = previous sample)
_EXTRAPOLATION = 0.8
#: CPU seconds a sample's IK takes on numpy beyond the compiled kernel (measured: ~30 µs)
IK_NUMPY_S = 30e-6
#: points of the curved lead-in's polyline stored in the plan (for contour errors)
LEAD_IN_PATH_POINTS = 1001


@dataclass(frozen=True)
class TaskSamples:
    """The upper level's output on the control grid.

    t (N,) s; position/velocity/acceleration (N, 3); rotation (N, 3, 3); omega (N, 3) rad/s;
    segment (N,); waypoints (S+1, 3) incl. any lead-in start; durations (S,) optimal s;
    grid_durations (S,) s; profiles: the DoubleS of each segment.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray
    omega: np.ndarray
    segment: np.ndarray
    waypoints: np.ndarray
    lead_in: bool
    durations: np.ndarray
    grid_durations: np.ndarray
    profiles: tuple[DoubleS, ...]
    point_index: np.ndarray  # (S,) index into the path's points of each segment's end
    lead_in_path: np.ndarray | None = None  # (P, 3) the curved lead-in as a polyline, if curved


def start_pose(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Tip position (3,) mm and rotation (3, 3) of the robot's start pose."""
    T = forward_kinematics(robot.start_theta, robot.geometry)
    return T[:3, 3].copy(), T[:3, :3].copy()


#: The lead-ins both planners offer: the curve out of a singular start pose, or the straight chord.
LEAD_INS = ("curved", "straight")


def lead_in_curve(robot: Robot, p0: np.ndarray, p1: np.ndarray, kind: str = "curved") -> LeadInCurve | None:
    """The lead-in from the start pose's tip ``p0`` to the first point ``p1`` (both (3,) mm):
    with ``kind`` ``"curved"``, the curve of :mod:`snakecli.core.lead_in` when the start pose is
    singular (the straight home pose) — None where a straight line is right, and always None for
    ``"straight"`` (the chord, at whatever cost to the joints leaving the singular pose)."""
    if kind not in LEAD_INS:
        raise ValueError(f"lead-in must be one of {LEAD_INS}, not {kind!r}")
    if kind == "straight" or np.linalg.norm(np.asarray(p1) - np.asarray(p0)) <= 1e-9:
        return None
    return LeadInCurve.for_start(p0, p1, velocity_jacobian(robot.start_theta, robot.geometry)[3:])


def check_reach(robot: Robot, path: PathSpec) -> None:
    """Refuse points that no configuration can reach (farther than the stretched robot)."""
    g = robot.geometry
    c1 = np.array([0.0, 0.0, g.base_to_first_joint])
    reach = (g.sections - 1) * g.pitch + g.tool_offset
    d = np.linalg.norm(path.points - c1, axis=1)
    bad = np.nonzero(d > reach * (1 + 1e-12))[0]
    if bad.size:
        i = int(bad[0])
        raise Unreachable(f"{path.where(i)}: point ({', '.join(f'{v:g}' for v in path.points[i])}) is {d[i]:.1f} mm from "
                          f"the first joint; the robot reaches at most {reach:.1f} mm", point=i, reason="out of reach")


def sample_task(robot: Robot, path: PathSpec, lead_kind: str = "curved",
                min_periods: np.ndarray | None = None, bounds: TrialBounds | None = None) -> TaskSamples:
    """Upper level: double-S per segment on the control grid (see module docstring); ``lead_kind``
    ``"curved"`` or ``"straight"`` (:func:`lead_in_curve`); ``min_periods`` (S,): segment k lasts at
    least that many control periods (a corrected path's room for its offsets, :func:`corrected_task`).
    A trial beyond ``bounds`` (default :class:`TrialBounds`) is refused before its samples are made."""
    lim = robot.limits
    T = lim.control_period
    p0, R0 = start_pose(robot)
    pts = path.points
    rots = matrix_from_quat(path.orientations) if path.orientations is not None else np.repeat(R0[None], len(pts), 0)
    lead_in = bool(np.linalg.norm(pts[0] - p0) > 1e-9 or (path.orientations is not None and
                                                          np.linalg.norm(rotation_log(rots[0] @ R0.T)) > 1e-9))
    if lead_in:
        wp = np.vstack([p0, pts])
        wr = np.concatenate([R0[None], rots])
        point_index = np.arange(len(pts))
    else:
        wp, wr = pts, rots
        point_index = np.arange(1, len(pts))
    # leaving a singular start pose (the straight home pose), the lead-in curves away from it
    # tangent to the directions the tip can move in (:mod:`snakecli.core.lead_in`)
    lead_curve = lead_in_curve(robot, wp[0], wp[1], lead_kind) if lead_in else None
    ts, ps, vs, accs, Rs, ws, segs = [np.zeros(1)], [wp[:1]], [np.zeros((1, 3))], [np.zeros((1, 3))], [wr[:1]], [np.zeros((1, 3))], [np.zeros(1, dtype=int)]
    t0 = 0.0
    profiles, durs, gdurs = [], [], []
    # every segment's profile first (cheap): the trial's size is checked before any sample is made
    segments = []
    for k in range(len(wp) - 1):
        d = wp[k + 1] - wp[k]
        h = float(np.linalg.norm(d))
        rel = rotation_log(wr[k + 1] @ wr[k].T)  # world-frame rotation vector over the segment
        if h < 1e-12:  # orientation-only segment (lead-in of orientation): time it by the angle
            h_eff = float(np.linalg.norm(rel)) * robot.ik.orientation_scale
            u = np.zeros(3)
        else:
            h_eff, u = h, d / h
        curve = lead_curve if (k == 0 and lead_in) else None
        if curve is not None:
            h_eff = curve.length
            prof = DoubleS.plan(h_eff, *curve.safe_limits(lim.v_max, lim.a_max, lim.j_max))
        else:
            prof = DoubleS.plan(h_eff, lim.v_max, lim.a_max, lim.j_max)
        segments.append((d, h, rel, h_eff, u, curve, prof))
    total = float(sum(seg[-1].duration for seg in segments))
    (bounds or TrialBounds()).check(total, total / T + len(segments) + 1, "the plan")
    for k, (d, h, rel, h_eff, u, curve, prof) in enumerate(segments):
        m = grid_duration(prof.duration, T)
        if min_periods is not None and k < len(min_periods):
            m = max(m, int(min_periods[k]))
        sprof = prof.scaled(m * T)
        profiles.append(sprof)
        durs.append(prof.duration)
        gdurs.append(m * T)
        tl = np.arange(1, m + 1) * T
        s, v, a, _j = sprof.evaluate(tl)
        frac = s / h_eff
        dfrac = v / h_eff
        ts.append(t0 + tl)
        if curve is not None:
            pos, vel, acc = curve.evaluate(s, v, a)
            ps.append(pos)
            vs.append(vel)
            accs.append(acc)
        else:
            ps.append(wp[k] + np.outer(s, u))  # u = 0 on an orientation-only segment
            vs.append(np.outer(v, u))
            accs.append(np.outer(a, u))
        ps[-1][-1] = wp[k + 1]  # the vertex exactly
        Rs.append(np.stack([_rotvec_matrix(rel * f) @ wr[k] for f in frac]) if np.linalg.norm(rel) > 1e-12
                  else np.repeat(wr[k][None], m, 0))
        ws.append(np.outer(dfrac, rel))
        segs.append(np.full(m, k))
        t0 += m * T
    lead_path = None if lead_curve is None else lead_curve.polyline(LEAD_IN_PATH_POINTS)
    return TaskSamples(
        lead_in_path=lead_path,
        t=np.round(np.concatenate(ts) / T) * T,
        position=np.vstack(ps), velocity=np.vstack(vs), acceleration=np.vstack(accs),
        rotation=np.concatenate(Rs), omega=np.vstack(ws), segment=np.concatenate(segs), waypoints=wp,
        lead_in=lead_in, durations=np.array(durs), grid_durations=np.array(gdurs), profiles=tuple(profiles),
        point_index=point_index,
    )


def _rotvec_matrix(rv: np.ndarray) -> np.ndarray:
    ang = float(np.linalg.norm(rv))
    if ang < 1e-15:
        return np.eye(3)
    k = rv / ang
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def plan_two_level(robot: Robot, path: PathSpec, *, progress: Progress | None = None,
                   lead_in: str = "curved", plant=None, correction: "Callable[[TaskSamples], np.ndarray] | None" = None,
                   bounds: TrialBounds | None = None) -> Plan:
    """Plan ``path`` with the two-level method; ``lead_in`` ``"curved"`` (default) or ``"straight"``
    (:func:`lead_in_curve`). Raises :class:`Unreachable` naming the sample and point.

    ``plant`` (the profile's ``plant:`` block, a :class:`~snakecli.core.plant.Plant`): the plan
    compensates for it (:func:`compensate_plan`). ``correction``: the task offsets of iterative
    learning, a function of the task samples giving (N, 3) mm (:func:`corrected_task`); the joints
    are solved for the desired tip plus these offsets, ``/plan/task`` keeps the desired tip and
    ``info["correction"]`` the commanded tip's peak speed and acceleration.
    Raises :class:`~snakecli.errors.CompensationError` (a sample needs a slack cable, a tension
    above the limit, or buckles), :class:`~snakecli.errors.LimitViolation` (the corrected path
    cannot keep the tip limits)."""
    check_reach(robot, path)
    offsets = None
    if correction is None:
        task = sample_task(robot, path, lead_in, bounds=bounds)
    else:
        task, offsets, corr_info = corrected_task(robot, path, lead_in, correction, bounds=bounds)
    target = task.position if offsets is None else task.position + offsets
    N = task.t.shape[0]
    # the compiled solve where it pays for starting numba (~30 µs a sample saved, README "Speed")
    solver = DLSSolver(robot.geometry, robot.ik, compiled=None if kernels.worth(N * IK_NUMPY_S) else False)
    theta = robot.start_theta.copy()
    solver.reset(theta)

    def what(k: int) -> str:
        return f"sample {k} (t = {task.t[k]:.3f} s) on the way to {_seg_where(path, task, int(task.segment[k]))}"

    # Each sample starts from θₖ₋₁ + c·(θₖ₋₁ − θₖ₋₂), clamped to the limits: the task moves smoothly on
    # the grid, so this is much closer to the solution than θₖ₋₁ and most samples converge in one
    # DLS step instead of two (square at T = 10 ms: 1.17 instead of 1.86 iterations). c < 1 on
    # purpose: with c = 1 the null-space part of the motion is carried on forever and drifts (the
    # square fails at sample 4092); with c = 0.8 it decays geometrically.
    try:
        thetas, weights, residual, iters = solver.track(theta, target, task.rotation, extrapolation=_EXTRAPOLATION,
                                                        what=what, progress=progress)
    except Unreachable as exc:
        exc.point = int(task.point_index[int(task.segment[exc.sample])])
        raise
    # velocity-level inverse with each sample's own W: the redundancy is resolved as in the
    # position steps, so θ̇ is the derivative of the planned joint path (batched over N)
    velocity = task.velocity if offsets is None else task.velocity + _rate(offsets, task.t)
    theta_dot = solver.joint_velocities(thetas, task.omega, velocity, weights)
    info = {
        "segment_durations_s": task.grid_durations.tolist(),
        "segment_optimal_durations_s": task.durations.tolist(),
        "segment_branches": [p.branch for p in task.profiles],
        "ik_iterations_mean": float(iters.mean()),
        "ik_iterations_max": int(iters.max()),
        "lead_in_kind": lead_in,
    }
    if task.lead_in_path is not None:
        # the desired lead-in is a curve, not the chord waypoints[0] → waypoints[1]: contour errors
        # (simulate) measure the lead-in against this polyline
        info["lead_in_path_mm"] = np.round(task.lead_in_path, 6).tolist()
    if offsets is not None:  # the cumulative offsets of every sample (io.trial writes them as correction.csv)
        info["correction"] = {**corr_info, "offsets_mm": np.round(offsets, 6).tolist()}
    comp = None
    if plant is not None and not plant.ideal:
        target, velocity = _from_plant_start(robot, plant, task, target, velocity)
        thetas, theta_dot, comp = compensate_plan(robot, plant, thetas, theta_dot, target, task.rotation,
                                                  velocity, task.omega)
        info["compensation"] = {"plant": plant.name, **comp.summary()}
    plan = build_plan(
        robot, method="two-level", t=task.t, position=task.position, velocity=task.velocity,
        acceleration=task.acceleration, orientation=quat_from_matrix(task.rotation), segment=task.segment,
        lead_in=task.lead_in, theta=thetas, theta_dot=theta_dot, waypoints=task.waypoints,
        ik_residual=residual, info=info,
    )
    if comp is not None:
        plan = with_cable_correction(plan, robot, comp.correction, comp.correction_rate)
    return plan


def _from_plant_start(robot: Robot, plant, task: TaskSamples, target: np.ndarray,
                      velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's tip at the start pose is not the profile's (pitch and tool errors; at the straight
    pose it cannot be moved along the robot's axis): a lead-in then starts from the plant's own
    start tip and blends (smoothstep over the lead-in's duration) into the desired lead-in, so the
    path itself is unchanged. Without a lead-in the targets are kept."""
    from snakecli.core import plant_kinematics as pk
    from snakecli.core.plant_model import PlantModel

    if not task.lead_in:
        return target, velocity
    pm = PlantModel.of(robot, plant)
    d = pk.frames(pm, robot.start_theta[None]).tool[0] - task.position[0]
    sel = task.segment == 0
    t1 = float(task.t[sel].max())
    x = np.clip(task.t / t1, 0.0, 1.0) if t1 > 0 else np.ones_like(task.t)
    w = np.where(sel, 1.0 - x * x * (3.0 - 2.0 * x), 0.0)
    wd = np.where(sel & (x < 1.0), -6.0 * x * (1.0 - x) / max(t1, 1e-300), 0.0)
    return target + w[:, None] * d, velocity + wd[:, None] * d


def compensate_plan(robot: Robot, plant, theta: np.ndarray, theta_dot: np.ndarray, position: np.ndarray,
                    rotation: np.ndarray, velocity: np.ndarray, omega: np.ndarray):
    """The compensation for a known plant (README, "Physical plant", "Compensation"): the joints
    re-solved on the plant's geometry (:func:`snakecli.core.plant_ik.refine_on_plant`, the rates
    by :func:`~snakecli.core.plant_ik.refine_rates`), then the tensions that hold them with the
    pretension kept and the stretched lengths (:func:`snakecli.core.compensation.compensate`).
    Returns θ (N, 2n), θ̇ (N, 2n) and the :class:`~snakecli.core.compensation.Compensation`."""
    from snakecli.core.compensation import compensate
    from snakecli.core.plant_ik import refine_on_plant, refine_rates

    th = refine_on_plant(robot, plant, theta, position, rotation)
    thd = refine_rates(robot, plant, th, theta_dot, velocity, omega)
    return th, thd, compensate(robot, plant, th, thd)


def with_cable_correction(plan: Plan, robot: Robot, correction: np.ndarray, rate: np.ndarray) -> Plan:
    """``plan`` with every cable's commanded length changed by ``correction`` (N, 3n) mm at the rate
    ``rate`` (N, 3n) mm/s: the cable records and the motor records made from them again."""
    from snakecli.core.actuators import motor_counts, motor_rpm
    from snakecli.core.cables import CableModel, cable_changes

    cm = CableModel.of(robot.geometry, robot.cables)
    L = plan.cable_length + correction
    Ld = plan.cable_velocity + rate
    return replace(plan, cable_length=L, cable_change=cable_changes(L), cable_velocity=Ld,
                   motor_position=motor_counts(L, cm.straight_lengths, robot.actuation),
                   motor_velocity=motor_rpm(Ld, robot.actuation))


def _rate(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """d x/dt (N, ...) on the grid t (central differences, one-sided at the ends)."""
    return np.gradient(x, t, axis=0) if t.size > 1 else np.zeros_like(x)


def progress_coordinate(t: np.ndarray, segment: np.ndarray, position: np.ndarray | None = None) -> np.ndarray:
    """u (N,) = k + the fraction of segment k at each sample (0 at the start, k + 1 at segment k's
    end vertex): where on the path a sample is, whatever the segments' durations.

    With ``position`` (N, 3), the desired tip: the fraction of the segment's arc length covered
    (a segment lengthened in time need not be a time-scaled copy of the original: its double-S
    may cruise slower or accelerate longer, so the same fraction of its duration is another place
    on the path); without, the fraction of its duration. A segment the tip does not move along
    falls back to the fraction of its duration."""
    t = np.asarray(t, dtype=float)
    seg = np.asarray(segment, dtype=np.int64)
    u = np.zeros(t.size)
    step = None
    if position is not None:
        p = np.asarray(position, dtype=float)
        step = np.concatenate([[0.0], np.linalg.norm(np.diff(p, axis=0), axis=1)])
    for k in np.unique(seg):
        idx = np.nonzero(seg == k)[0]
        t_end = t[idx[-1]]
        t_begin = t[idx[0] - 1] if idx[0] > 0 else t[idx[0]]
        span = t_end - t_begin
        if step is not None:
            s = np.cumsum(step[idx] if idx[0] > 0 else np.concatenate([[0.0], step[idx[1:]]]))
            if s[-1] > 1e-9:
                u[idx] = k + s / s[-1]
                continue
        u[idx] = k + ((t[idx] - t_begin) / span if span > 0 else 1.0)
    return u


#: A corrected segment is stretched this many times at most to keep the tip limits.
CORRECTION_STRETCHES = 8


def corrected_task(robot: Robot, path: PathSpec, lead_kind: str, correction,
                   bounds: TrialBounds | None = None) -> tuple[TaskSamples, np.ndarray, dict]:
    """The task samples and offsets (N, 3) mm of a corrected path whose commanded tip (desired +
    offsets, with the offsets' rates) keeps v_max and a_max: a segment where it would not is
    lengthened by whole control periods (its offsets, a function of where on the path a sample
    is, :func:`progress_coordinate`, then change more slowly too) until it does.

    Raises :class:`~snakecli.errors.LimitViolation` if that does not settle."""
    from snakecli.errors import LimitViolation

    lim = robot.limits
    periods = None
    for _ in range(CORRECTION_STRETCHES + 1):
        task = sample_task(robot, path, lead_kind, periods, bounds)
        off = np.asarray(correction(task), dtype=float)
        v = task.velocity + _rate(off, task.t)
        a = task.acceleration + _rate(_rate(off, task.t), task.t)
        speed, acc = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
        S = task.grid_durations.size
        m = np.rint(task.grid_durations / lim.control_period).astype(np.int64)
        grow = np.ones(S)
        for k in range(S):
            sel = task.segment == k
            rv = speed[sel].max() / lim.v_max if sel.any() else 0.0
            ra = acc[sel].max() / lim.a_max if sel.any() else 0.0
            grow[k] = max(rv, np.sqrt(ra))
        if np.all(grow <= 1.0 + 1e-9):
            info = {"commanded_peak_tip_speed_mm_s": float(speed.max()),
                    "commanded_peak_tip_acceleration_mm_s2": float(acc.max()),
                    "offset_max_mm": float(np.linalg.norm(off, axis=1).max()),
                    "stretched_segments": [int(k) for k in range(S) if periods is not None and m[k] > grid_duration(task.durations[k], lim.control_period)]}
            return task, off, info
        periods = np.where(grow > 1.0 + 1e-9, np.ceil(m * np.minimum(grow, 1.5) * 1.01 + 1), m).astype(np.int64)
    raise LimitViolation(f"the corrected path cannot keep v_max {lim.v_max:g} mm/s and a_max {lim.a_max:g} mm/s² "
                         f"after {CORRECTION_STRETCHES} stretches of its segments: the correction changes too fast")


def _seg_where(path: PathSpec, task: TaskSamples, seg: int) -> str:
    i = int(task.point_index[seg])
    return f"point {i + 1} ({path.where(i)})"
