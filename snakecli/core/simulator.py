"""Simulation of a planned trial through the actuator space (pure numpy): :func:`simulate`.

What ``snake simulate`` does with a :class:`~snakecli.core.plan.Plan`:

1. **PVT playback as an EPOS2 does it** (:func:`snakecli.core.pvt.pvt_playback`): the cubic
   Hermite between records at the drive's 1 ms interpolation rate, positions quantised to whole
   encoder counts.
2. **Motors → cables** (:func:`snakecli.core.actuators.cable_from_counts`): cable length from the
   counts, cable velocity and acceleration (CLCS rate) from the cubic's derivatives.
3. **Cables → joints** (:func:`snakecli.core.cable_inverse.joints_from_cables`), section by
   section, with joint rates and accelerations.
4. **Joints → tip** (:func:`snakecli.core.kinematics.tip_motion`): forward kinematics, tip
   velocity J_h·θ̇.
5. **Errors and figures**: the contour error against the desired polyline with its in-plane and
   out-of-plane parts (:func:`snakecli.core.evaluation.polyline.contour_error`), the via-point
   errors and the summary (:mod:`snakecli.core.metrics`).

The result is a :class:`snakecli.core.simulation.Simulation`. With a physical plant
(``plant=``, README "Physical plant") steps 3–4 are the plant's instead: the commanded cable
displacements of the counts drive :func:`snakecli.core.plant_sim.plant_motion` (a quasi-static
equilibrium at every drive sample, the PVT records thinned to ≥ 50 ms as its coarse grid), which
gives the joints, the tip and the cable tensions; the rigid model's tip is kept for the tip's
deviation from it (``summary["plant"]``, :func:`snakecli.core.plant_sim.summarize_plant`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from snakecli.core.actuators import cable_from_counts, counts_to_mm
from snakecli.core.cable_inverse import joints_from_cables
from snakecli.core.cables import CableModel
from snakecli.core.evaluation.polyline import contour_error, cumulative_length
from snakecli.core.evaluation.rigid import fit_plane
from snakecli.core.kinematics import tip_motion
from snakecli.core.metrics import cable_figures, joint_figures, motor_figures, summarize_simulation, summary_keep, via_errors
from snakecli.core.model import Robot
from snakecli.core.plan import Plan, desired_polyline
from snakecli.core.pvt import pvt_playback
from snakecli.core.simulation import Simulation
from snakecli.errors import SimulationError, TrialFormatError


def path_plane_normal(points: np.ndarray, *, rel_tol: float = 1e-9) -> np.ndarray | None:
    """Unit normal (3,) of the plane fitted to ``points`` (K, 3) (:func:`~snakecli.core.evaluation.rigid.fit_plane`),
    or None if they are collinear or do not lie in one plane (their spread off the plane is not
    ≪ the spread within it)."""
    P = np.asarray(points, dtype=float)
    if P.shape[0] < 3:
        return None
    plane = fit_plane(P)
    if plane.spread[1] <= rel_tol * max(plane.spread[0], 1e-300) or not plane.is_planar(1e-6):
        return None
    return plane.normal


def _is_calibration(plan: Plan) -> bool:
    """Whether ``plan`` is a calibration trial (``snake calibrate plan``: method ``calibration``, one
    move and one hold segment per pose)."""
    wp = np.asarray(plan.waypoints)
    return (plan.method == "calibration" and wp.ndim == 2
            and int(np.max(plan.segment, initial=-1)) + 1 == 2 * (wp.shape[0] - 1))


def _planned_tip_path(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """The planned tip path as a polyline (P, 3) mm, each run of equal points (a hold) kept once,
    and the arc length (N,) mm of every plan sample along it."""
    pos = np.asarray(plan.position, dtype=float)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    moves = np.concatenate([[True], step > 1e-9])
    arc = np.concatenate([[0.0], np.cumsum(np.where(moves[1:], step, 0.0))])
    poly = pos[moves]
    if poly.shape[0] < 2:  # nothing moves: a degenerate segment of one point
        poly = np.vstack([poly[:1], poly[:1]])
    return poly, arc


#: The PVT records the plant's coarse equilibria are solved at are at least this far apart, s.
PLANT_COARSE_SPACING = 0.05


def simulate(plan: Plan, robot: Robot, *, rate: float = 1e-3, quantise: bool = True, plant=None,
             keep_every: tuple[int, ...] | None = None) -> Simulation:
    """Simulate ``plan`` on ``robot`` through motors → cables → joints → tip (see the module docstring).

    Args:
        plan: the trial's plan (motor records, segment times, waypoints).
        robot: the robot model (the trial's attached profile).
        rate: interpolation period s (EPOS2: 1 ms).
        quantise: encoder quantisation to whole counts.
        plant: a :class:`~snakecli.core.plant.Plant` to play the motors through (None: the rigid model).
        keep_every: keep the per-axis arrays (motors, cables, joints) only at the samples these
            periods (in samples) record (:func:`axis_rows`, ``Simulation.axis_index``); the summary
            is still of every sample. None: keep every sample.

    Raises:
        Buckling, EquilibriumError: the plant has no stable equilibrium at a sample (``plant``).
        SimulationError: records that cannot be played or inverted.
        TrialFormatError: records inconsistent with the profile.
    """
    act = robot.actuation
    n = robot.geometry.sections
    if plan.motor_position.shape[1] != 3 * n or plan.motor_velocity.shape != plan.motor_position.shape:
        raise TrialFormatError(f"motor records have {plan.motor_position.shape[1]} axes, the profile {3 * n}")
    seg_ms = np.asarray(plan.segment_ms, dtype=np.int64)
    if plan.samples < 2:
        raise SimulationError("a trial needs at least 2 motor records to play back")
    if np.any(seg_ms[:-1] < 1) or np.any(seg_ms[:-1] > 255):
        k = int(np.nonzero((seg_ms[:-1] < 1) | (seg_ms[:-1] > 255))[0][0])
        raise SimulationError(f"record {k}: segment time {int(seg_ms[k])} ms is outside the EPOS2's 1–255 ms")
    t_rec = np.concatenate([[0.0], np.cumsum(seg_ms[:-1]) / 1000.0])
    pb = pvt_playback(t_rec, plan.motor_position, plan.motor_velocity, act.counts_per_turn, rate=rate, quantise=quantise)
    M = pb.t.shape[0]
    rows = None if keep_every is None else axis_rows(M, keep_every)
    thin = (lambda a: a) if rows is None else (lambda a: None if a is None else np.ascontiguousarray(a[rows]))
    segment = np.asarray(plan.segment, dtype=np.int64)[pb.record]
    segment[-1] = int(plan.segment[-1])
    keep = summary_keep(segment, bool(plan.lead_in))
    cm = CableModel.of(robot.geometry, robot.cables)
    L = cable_from_counts(pb.position, cm.straight_lengths, act)
    Ld = counts_to_mm(pb.velocity, act)
    Ldd = counts_to_mm(pb.acceleration, act)
    t = pb.t
    tension, plant_summary = None, None
    if plant is None:
        # each per-axis array's figures at the full rate as soon as it is made, then only the rows
        # kept: the full-rate arrays are never all alive at once (README, "Speed")
        motor_vel_rpm, motor_acc = _motor_units(pb, act)
        axes = motor_figures(motor_vel_rpm, motor_acc, keep)
        motor_pos, motor_vel_rpm, motor_acc = thin(pb.position), thin(motor_vel_rpm), thin(motor_acc)
        del pb
        jm = joints_from_cables(cm, L, Ld, Ldd)
        axes.update(cable_figures(Ld, Ldd, keep))
        L, Ld, Ldd = thin(L), thin(Ld), thin(Ldd)
        tip, tip_vel = tip_motion(jm.angle, jm.velocity, robot.geometry)
        axes.update(joint_figures(jm.velocity, jm.acceleration, keep))
        angle, ang_vel, ang_acc, residual = thin(jm.angle), thin(jm.velocity), thin(jm.acceleration), jm.residual
        del jm
    else:  # the rigid model's pose for the deviation: a compensated plan's stretched lengths fit no pose exactly
        from snakecli.core.plant_sim import RIGID_MAX_RESIDUAL, cable_displacements, plant_motion, summarize_plant

        jm = joints_from_cables(cm, L, Ld, Ldd, max_residual=RIGID_MAX_RESIDUAL)
        tip, tip_vel = tip_motion(jm.angle, jm.velocity, robot.geometry)
        residual = jm.residual
        del jm
        delta = cable_displacements(pb.position, act)
        delta_rate = cable_displacements(pb.velocity, act)  # qc/s → mm/s
        rec = np.searchsorted(pb.t, t_rec - 1e-9)
        keep_rec = [int(rec[0])]
        for r in rec[1:]:
            if pb.t[r] - pb.t[keep_rec[-1]] >= PLANT_COARSE_SPACING - 1e-12:
                keep_rec.append(int(r))
        motion = plant_motion(robot, plant, pb.t, delta, delta_rate, coarse=np.array(keep_rec))
        del delta, delta_rate
        plant_summary = summarize_plant(motion, tip)
        angle, ang_vel, tension = motion.theta, motion.theta_dot, motion.tension
        ang_acc = np.gradient(ang_vel, pb.t, axis=0) if pb.t.size > 1 else np.zeros_like(ang_vel)
        tip, tip_vel = motion.tip, motion.tip_velocity
        del motion
        motor_vel_rpm, motor_acc = _motor_units(pb, act)
        axes = {**motor_figures(motor_vel_rpm, motor_acc, keep), **joint_figures(ang_vel, ang_acc, keep),
                **cable_figures(Ld, Ldd, keep)}
        motor_pos, motor_vel_rpm, motor_acc = thin(pb.position), thin(motor_vel_rpm), thin(motor_acc)
        del pb
        L, Ld, Ldd, angle, ang_vel, ang_acc, tension = (thin(a) for a in (L, Ld, Ldd, angle, ang_vel, ang_acc, tension))
    wp = np.asarray(plan.waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[0] < 2:
        raise TrialFormatError("the plan has no desired path (metadata waypoints)")
    if _is_calibration(plan):
        # a calibration trial (``snake calibrate plan``) moves in joint space from held pose to held
        # pose: its desired path is the planned tip path itself (not the chords between the poses),
        # and its via points are the poses at the end of their holds (segment 2k is the move to
        # pose k, 2k + 1 its hold)
        polyline, plan_arc = _planned_tip_path(plan)
        normal = None
        ce = contour_error(tip, polyline, normal)
        cp = ce.closest
        ends = 2 * np.arange(wp.shape[0] - 1) + 1
        via_err, via_close, via_t = via_errors(tip, segment, t, wp, t_rec, np.asarray(plan.segment),
                                               ends=ends, around=(-1, 0))
        last = np.searchsorted(np.asarray(plan.segment), ends, side="right") - 1
        via_arc = plan_arc[np.clip(last, 0, plan_arc.size - 1)]
    else:
        normal = path_plane_normal(wp[1:] if plan.lead_in else wp)
        polyline = desired_polyline(plan)
        ce = contour_error(tip, polyline, normal)
        cp = ce.closest
        # via point j ≥ 1 is vertex j of the waypoints, vertex (P − S) + (j − 1) of the polyline
        via_arc = cumulative_length(polyline)[polyline.shape[0] - (wp.shape[0] - 1):]
        via_err, via_close, via_t = via_errors(tip, segment, t, wp, t_rec, np.asarray(plan.segment))
    sim = Simulation(
        method=plan.method, rate=float(rate), t=t, motor_position=np.asarray(motor_pos),
        motor_velocity_rpm=motor_vel_rpm, motor_acceleration_deg_s2=motor_acc,
        cable_length=L, cable_velocity=Ld, cable_acceleration=Ldd,
        joint_angle=angle, joint_velocity=ang_vel, joint_acceleration=ang_acc,
        tip=tip, tip_velocity=tip_vel, desired=cp.point, contour_error=cp.distance, in_plane_error=ce.in_plane,
        out_of_plane_error=ce.out_of_plane, arc_length=cp.arc_length, segment=segment, waypoints=wp,
        via_points=wp[1:], via_errors=via_err, via_closest=via_close, via_times=via_t, via_arc_length=via_arc,
        plane_normal=normal, inverse_residual=residual,
        lead_in=bool(plan.lead_in), desired_path=polyline, cable_tension=tension, axis_index=rows,
    )
    summary = summarize_simulation(sim, plan, axes)
    if plant_summary is not None:
        summary["plant"] = plant_summary
    return replace(sim, summary=summary)


def _motor_units(pb, act) -> tuple[np.ndarray, np.ndarray]:
    """qc/s → rpm and qc/s² → deg/s² in the playback's own arrays (each 20 MB for the square at 1 ms)."""
    return (np.multiply(pb.velocity, 60.0 / act.counts_per_turn, out=pb.velocity),
            np.multiply(pb.acceleration, 360.0 / act.counts_per_turn, out=pb.acceleration))


def axis_rows(m: int, every: tuple[int, ...] | list[int]) -> np.ndarray:
    """The samples of ``m`` that the periods ``every`` (samples, each ≥ 1) record: 0, k, 2k, … and
    the last, for each k, merged (what a simulation file writes, :func:`snakecli.io.mcapfile.every`)."""
    if m < 1 or not every or min(int(k) for k in every) < 1:
        raise ValueError("axis_rows needs samples and periods >= 1")
    rows = [np.arange(0, m, min(int(k), m)) for k in every] + [np.array([m - 1])]
    return np.unique(np.concatenate(rows)).astype(np.int64)
