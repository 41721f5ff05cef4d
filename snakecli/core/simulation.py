"""Simulation of a planned trial through the actuator space (pure numpy).

What ``snake simulate`` does with a :class:`~snakecli.core.plan.Plan`:

1. **PVT playback as an EPOS2 does it** (:func:`pvt_playback`): between two records the drive
   follows the cubic Hermite polynomial through (position, velocity) at both ends over the
   record's segment time; it is sampled at the drive's 1 ms interpolation rate and the position
   is quantised to whole encoder counts. Velocity and acceleration are the polynomial's
   derivatives (the drive's demand; a finite difference of whole counts at 1 ms would be noise).
2. **Motors → cables**: cable length from the quantised counts (inverse of
   :func:`~snakecli.core.actuators.motor_counts`), cable velocity and acceleration (CLCS rate).
3. **Cables → joints** (:func:`joints_from_cables`), section by section: the three cables of
   section k cross joints 1..k; the crossings of joints 1..k−1 are known from the earlier
   sections and are subtracted, leaving three crossing lengths of joint k for two angles, solved
   by Gauss–Newton least squares for all samples at once. Joint velocities and accelerations come
   from the same block-triangular system differentiated once and twice (cable Jacobian and its
   second-order term), not from differences of quantised positions.
4. **Joints → tip** by forward kinematics, tip velocity J_h·θ̇.
5. **Metrics** (:func:`summarize_simulation`): contour error against the desired polyline (total,
   in-plane and out-of-plane parts), error at the via points, peak and RMS velocity and
   acceleration of motors (deg/s, deg/s² at the motor shaft), joints (deg/s, deg/s²) and CLCS
   (mm/s, mm/s²), time to complete; :func:`compare` gives the ratios the paper quotes.

One crossing length (joint with angles α, β; a cable hole at (x, y) = r(cos δ, sin δ)) is
ℓ² = 2r² + d₁² + d₂² − 2q, q = u⁻ᵀ Ry(α)Rx(β) u⁺ = cos α·A(β) + sin α·B(β) + C(β) with
g = y sin β + d₂ cos β, A = x² − d₁g, B = x(g + d₁), C = y² cos β − y d₂ sin β (DESIGN.md's
cable model, the same closed form as :mod:`snakecli.core.cables`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from snakecli.core.cables import CableModel
from snakecli.core.evaluation.polyline import point_to_polyline
from snakecli.core.model import Geometry, Robot
from snakecli.core.plan import Plan
from snakecli.errors import PlanningError, TrialFormatError

#: Gauss–Newton of the per-section inverse: stop when every angle step is below this (rad).
INVERSE_STEP_TOLERANCE = 1e-13
#: ... or after this many iterations (then the residual decides; see ``max_residual``).
INVERSE_MAX_ITERATIONS = 25
#: Largest least-squares residual of the three lengths of a section that counts as consistent, mm.
INVERSE_MAX_RESIDUAL = 1e-3


class SimulationError(PlanningError):
    """The motor records cannot be played back or do not correspond to joint angles of the model."""


# --------------------------------------------------------------------------------------------
# 1. PVT playback
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Playback:
    """Motor trajectories at the interpolation rate.

    t (M,) s; position (M, m) int64 qc (whole counts); velocity (M, m) qc/s; acceleration (M, m)
    qc/s²; record (M,) int index of the record that starts the segment holding each sample.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    record: np.ndarray


def hermite_coefficients(p: np.ndarray, v: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Cubic Hermite coefficients of every segment: (4, N−1, m) with p(τ) = c₀ + c₁τ + c₂τ² + c₃τ³.

    p (N, m) positions, v (N, m) velocities (per second), h (N−1,) segment durations s.
    """
    p = np.asarray(p, dtype=float)
    v = np.asarray(v, dtype=float)
    h = np.asarray(h, dtype=float)[:, None]
    dp = p[1:] - p[:-1]
    v0, v1 = v[:-1], v[1:]
    c2 = (3.0 * dp / h - 2.0 * v0 - v1) / h
    c3 = (-2.0 * dp / h + v0 + v1) / (h * h)
    return np.stack([p[:-1], v0, c2, c3])


def pvt_playback(t_rec: np.ndarray, position_qc: np.ndarray, velocity_rpm: np.ndarray, counts_per_turn: float,
                 *, rate: float = 1e-3, quantise: bool = True) -> Playback:
    """Play PVT records as an EPOS2 in PVT mode: cubic Hermite between records, sampled every ``rate``.

    Args:
        t_rec: (N,) record times s, increasing (t_rec[0] = 0).
        position_qc: (N, m) record positions, qc.
        velocity_rpm: (N, m) record velocities, motor rpm.
        counts_per_turn: qc per motor turn (rpm → qc/s = rpm·counts/60).
        rate: interpolation period s (the EPOS2: 1 ms).
        quantise: round the position to whole counts (the encoder).

    The samples are t = j·rate up to the last record (which is always included).
    """
    t_rec = np.asarray(t_rec, dtype=float)
    N = t_rec.shape[0]
    if N < 2:
        raise SimulationError("a trial needs at least 2 motor records to play back")
    h = np.diff(t_rec)
    if np.any(h <= 0):
        raise SimulationError("record times must increase")
    if not rate > 0:
        raise ValueError("rate must be > 0")
    vel = np.asarray(velocity_rpm, dtype=float) * (counts_per_turn / 60.0)
    c = hermite_coefficients(position_qc, vel, h)
    end = t_rec[-1]
    M = int(np.floor(end / rate + 1e-9)) + 1
    t = np.arange(M) * rate
    if end - t[-1] > 1e-9:
        t = np.append(t, end)
    k = np.clip(np.searchsorted(t_rec, t, side="right") - 1, 0, N - 2)
    tau = (t - t_rec[k])[:, None]
    c0, c1, c2, c3 = np.take(c, k, axis=1)
    pos = c3 * tau
    pos += c2
    pos *= tau
    pos += c1
    pos *= tau
    pos += c0
    velo = c3 * (3.0 * tau)
    velo += 2.0 * c2
    velo *= tau
    velo += c1
    acc = c3 * (6.0 * tau)
    acc += 2.0 * c2
    # the last sample sits on the last record: take it exactly (velocity from the record)
    pos[-1] = np.asarray(position_qc, dtype=float)[-1]
    velo[-1] = vel[-1]
    out_pos = np.rint(pos).astype(np.int64) if quantise else pos
    return Playback(t=t, position=out_pos, velocity=velo, acceleration=acc, record=k)


# --------------------------------------------------------------------------------------------
# 3. cables → joints
# --------------------------------------------------------------------------------------------
def _rotation_parts(sa: np.ndarray, ca: np.ndarray, sb: np.ndarray, cb: np.ndarray, order: int) -> list[np.ndarray]:
    """R = Ry(α)Rx(β) and its partial derivatives, each flattened row-major to (9, M) (entry, sample).

    order 0: [R]; 1: [R, R_α, R_β]; 2: [R, R_α, R_β, R_αα, R_αβ, R_ββ]. Inputs (M,).
    """
    M = sa.shape[0]
    sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
    cols = [(ca, sasb, sacb, None, cb, -sb, -sa, casb, cacb)]
    if order >= 1:
        cols.append((-sa, casb, cacb, None, None, None, -ca, -sasb, -sacb))
        cols.append((None, sacb, -sasb, None, -sb, -cb, None, cacb, -casb))
    if order >= 2:
        cols.append((-ca, -sasb, -sacb, None, None, None, sa, -casb, -cacb))
        cols.append((None, cacb, -casb, None, None, None, None, -sacb, sasb))
        cols.append((None, -sasb, -sacb, None, -cb, sb, None, -casb, -cacb))
    out = []
    for entries in cols:
        m = np.zeros((9, M))
        for j, e in enumerate(entries):
            if e is not None:
                m[j] = e
        out.append(m)
    return out


def crossing_forms(model: CableModel) -> tuple[np.ndarray, float]:
    """W (9, 3n) with q_c = vec(R)·W[:, c] = u⁻_cᵀ R u⁺_c for every cable c, and K = 2r² + d₁² + d₂²,
    so one crossing length is ℓ = √(K − 2q) (mm)."""
    r = model.layout.radius
    g = model.geometry
    x, y = r * np.cos(model.angles), r * np.sin(model.angles)
    um = np.stack([x, y, np.full_like(x, -g.proximal_hole_offset)])  # (3, 3n)
    up = np.stack([x, y, np.full_like(x, g.distal_hole_offset)])
    W = (um[:, None, :] * up[None, :, :]).reshape(9, -1)
    return W, 2.0 * r * r + g.proximal_hole_offset**2 + g.distal_hole_offset**2


@dataclass(frozen=True)
class JointMotion:
    """Joint trajectories recovered from cable lengths: angle (M, 2n) rad, velocity rad/s,
    acceleration rad/s² (zeros when not asked for), and the worst least-squares residual per
    section (n,) mm."""

    angle: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    residual: np.ndarray


def _solve2(ja: np.ndarray, jb: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of the 3×2 systems with columns ja, jb (3, M) each, right side b (3, M)."""
    a11 = ja[0] * ja[0] + ja[1] * ja[1] + ja[2] * ja[2]
    a12 = ja[0] * jb[0] + ja[1] * jb[1] + ja[2] * jb[2]
    a22 = jb[0] * jb[0] + jb[1] * jb[1] + jb[2] * jb[2]
    r1 = ja[0] * b[0] + ja[1] * b[1] + ja[2] * b[2]
    r2 = jb[0] * b[0] + jb[1] * b[1] + jb[2] * b[2]
    det = a11 * a22 - a12 * a12
    return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det


def joints_from_cables(model: CableModel, length: np.ndarray, length_rate: np.ndarray | None = None,
                       length_accel: np.ndarray | None = None, *, step_tolerance: float = INVERSE_STEP_TOLERANCE,
                       max_iterations: int = INVERSE_MAX_ITERATIONS,
                       max_residual: float = INVERSE_MAX_RESIDUAL) -> JointMotion:
    """Invert the cable model section by section, vectorised over samples.

    Section k's cables cross joints 1..k. Once joint i is solved, its crossings ℓ, ℓ̇ = −q̇/ℓ and
    ℓ̈ = −q̈/ℓ − q̇²/ℓ³ (q̇ = vec(Ṙ)·w, q̈ = vec(R̈)·w) are subtracted from every later cable's length,
    rate and acceleration at once; joint k then solves its three cables for (α, β) by Gauss–Newton
    (started from the linearisation at the straight pose), and (α̇, β̇), (α̈, β̈) by least squares
    of the same 3×2 Jacobian (the block lower-triangular L̇ = J θ̇, L̈ = J θ̈ + θ̇ᵀHθ̇).

    Args:
        model: the robot's cable model.
        length: (M, 3n) cable lengths, mm.
        length_rate, length_accel: (M, 3n) mm/s, mm/s² (optional; rates need both for accelerations).
        step_tolerance, max_iterations: Gauss–Newton stop rule (rad, count).
        max_residual: largest RMS length residual of a section accepted, mm.

    Raises:
        SimulationError: the lengths of a section fit no joint angles (residual too large or no
            convergence), naming the section and sample.
    """
    L = np.asarray(length, dtype=float)
    M = L.shape[0]
    g = model.geometry
    n = g.sections
    W, K = crossing_forms(model)
    WT = np.ascontiguousarray(W.T)  # (3n, 9)
    fixed = g.pitch - g.proximal_hole_offset - g.distal_hole_offset
    want_rate = length_rate is not None
    want_acc = want_rate and length_accel is not None
    # everything in (cable, sample) layout: rows are contiguous
    target = np.ascontiguousarray(L.T) - ((model.section_of + 1) * fixed)[:, None]
    rhs_v = np.array(np.asarray(length_rate, dtype=float).T, order="C") if want_rate else None
    rhs_a = np.array(np.asarray(length_accel, dtype=float).T, order="C") if want_acc else None
    angle = np.empty((2 * n, M))
    rate = np.zeros((2 * n, M))
    acc = np.zeros((2 * n, M))
    worst = np.zeros(n)
    one, zero = np.ones(1), np.zeros(1)
    R0, Ra0, Rb0 = _rotation_parts(zero, one, zero, one, 1)
    for k in range(n):
        sl = slice(3 * k, 3 * k + 3)
        Wk = WT[sl]  # (3, 9)
        tk = target[sl]
        # linear start at the straight pose
        l0 = np.sqrt(K - 2.0 * (Wk @ R0))
        a, b = _solve2(np.broadcast_to(-(Wk @ Ra0) / l0, tk.shape), np.broadcast_to(-(Wk @ Rb0) / l0, tk.shape), tk - l0)
        converged = False
        for _it in range(max_iterations):
            R, Ra, Rb = _rotation_parts(np.sin(a), np.cos(a), np.sin(b), np.cos(b), 1)
            ell = np.sqrt(np.maximum(K - 2.0 * (Wk @ R), 1e-300))
            da, db = _solve2(-(Wk @ Ra) / ell, -(Wk @ Rb) / ell, tk - ell)
            a = a + da
            b = b + db
            if max(float(np.max(np.abs(da))), float(np.max(np.abs(db)))) <= step_tolerance:
                converged = True
                break
        parts = _rotation_parts(np.sin(a), np.cos(a), np.sin(b), np.cos(b), 2 if want_acc else 1)
        R, Ra, Rb = parts[:3]
        ell = np.sqrt(np.maximum(K - 2.0 * (Wk @ R), 1e-300))
        res = np.sqrt(np.mean((tk - ell) ** 2, axis=0))
        worst[k] = float(res.max()) if M else 0.0
        if not np.all(np.isfinite(res)) or worst[k] > max_residual:
            j = int(np.argmax(np.where(np.isfinite(res), res, np.inf)))
            raise SimulationError(f"section {k + 1}: the cable lengths at sample {j} fit no joint angles "
                                  f"(least-squares residual {res[j]:.3g} mm > {max_residual:g} mm)")
        if not converged and worst[k] > 1e-6:
            raise SimulationError(f"section {k + 1}: the per-section inverse did not converge in "
                                  f"{max_iterations} iterations (residual {worst[k]:.3g} mm)")
        angle[2 * k] = a
        angle[2 * k + 1] = b
        if want_rate:
            ja, jb = -(Wk @ Ra) / ell, -(Wk @ Rb) / ell
            ad, bd = _solve2(ja, jb, rhs_v[sl])
            rate[2 * k], rate[2 * k + 1] = ad, bd
            Rdot = Ra * ad + Rb * bd
            if want_acc:
                Raa, Rab, Rbb = parts[3:]
                second = Raa * (ad * ad) + Rab * (2.0 * ad * bd) + Rbb * (bd * bd)
                qd = Wk @ Rdot
                extra = -(Wk @ second) / ell - qd * qd / ell**3  # θ̇ᵀHθ̇ of joint k's own crossings
                add, bdd = _solve2(ja, jb, rhs_a[sl] - extra)
                acc[2 * k], acc[2 * k + 1] = add, bdd
                Rdd = second + Ra * add + Rb * bdd
        # subtract joint k's crossings from every later cable
        if k < n - 1:
            later = slice(3 * (k + 1), 3 * n)
            Wl = WT[later]
            ell_l = np.sqrt(np.maximum(K - 2.0 * (Wl @ R), 1e-300))
            target[later] -= ell_l
            if want_rate:
                qd = Wl @ Rdot
                inv = 1.0 / ell_l
                qd *= inv
                rhs_v[later] += qd
                if want_acc:
                    qdd = Wl @ Rdd
                    qdd *= inv
                    qd *= qd
                    qd *= ell_l ** -1  # (q̇/ℓ)²/ℓ = q̇²/ℓ³
                    rhs_a[later] += qdd
                    rhs_a[later] += qd
    return JointMotion(angle=angle.T, velocity=rate.T, acceleration=acc.T, residual=worst)


def tip_motion(theta: np.ndarray, theta_dot: np.ndarray, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Tip position (M, 3) mm and velocity (M, 3) mm/s of joint trajectories θ (M, 2n) rad, θ̇ rad/s.

    The recursion of :mod:`snakecli.core.kinematics` (Cᵢ = Cᵢ₋₁ Ry(αᵢ)Rx(βᵢ),
    tip = c₁ + p·Σ_{i<n} Cᵢe_z + t·Cₙe_z) and its time derivative Ċᵢ = Ċᵢ₋₁Rᵢ + Cᵢ₋₁Ṙᵢ, in one pass.
    """
    theta = np.asarray(theta, dtype=float)
    theta_dot = np.asarray(theta_dot, dtype=float)
    M = theta.shape[0]
    n = geometry.sections
    C = np.broadcast_to(np.eye(3), (M, 3, 3))
    Cd = np.zeros((M, 3, 3))
    tip = np.zeros((M, 3))
    tip_d = np.zeros((M, 3))
    tip[:, 2] = geometry.base_to_first_joint
    for i in range(n):
        a, b = theta[:, 2 * i], theta[:, 2 * i + 1]
        R, Ra, Rb = _rotation_parts(np.sin(a), np.cos(a), np.sin(b), np.cos(b), 1)
        Rd = Ra * theta_dot[:, 2 * i] + Rb * theta_dot[:, 2 * i + 1]
        R = R.T.reshape(M, 3, 3)
        Rd = Rd.T.reshape(M, 3, 3)
        Cd = Cd @ R + C @ Rd
        C = C @ R
        arm = geometry.pitch if i < n - 1 else geometry.tool_offset
        tip += arm * C[:, :, 2]
        tip_d += arm * Cd[:, :, 2]
    return tip, tip_d


# --------------------------------------------------------------------------------------------
# 4.–5. the whole simulation and its metrics
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Simulation:
    """A simulated trial at the interpolation rate (M samples, n sections).

    Attributes (units in the names where not mm, rad, s):
        method: the plan's method; rate: interpolation period s.
        t: (M,) s.
        motor_position: (M, 3n) int64 qc (whole counts); motor_velocity_rpm (M, 3n);
        motor_acceleration_deg_s2 (M, 3n) at the motor shaft.
        cable_length (M, 3n) mm, cable_velocity mm/s, cable_acceleration mm/s² (CLCS rate and its rate).
        joint_angle (M, 2n) rad, joint_velocity rad/s, joint_acceleration rad/s².
        tip (M, 3) mm, tip_velocity (M, 3) mm/s.
        desired (M, 3) mm: the closest point of the desired polyline; contour_error (M,) mm;
        in_plane_error (M,) mm ≥ 0; out_of_plane_error (M,) mm signed along the path plane's
        normal (NaN when the path has no plane); arc_length (M,) mm of ``desired`` along the path.
        segment (M,) the plan's segment of each sample; waypoints (S+1, 3) the desired polyline.
        via_points (V, 3); via_errors (V,) mm: distance of each via point to the tip where the
        motion turns toward the next point; via_closest (V,) mm: closest approach of the tip path;
        via_times (V,) s of the turn (see :func:`_via_errors`).
        plane_normal (3,) or None. summary: :func:`summarize_simulation`'s figures.
        lead_in: segment 0 is the lead-in from the start pose to the first path point.
    """

    method: str
    rate: float
    t: np.ndarray
    motor_position: np.ndarray
    motor_velocity_rpm: np.ndarray
    motor_acceleration_deg_s2: np.ndarray
    cable_length: np.ndarray
    cable_velocity: np.ndarray
    cable_acceleration: np.ndarray
    joint_angle: np.ndarray
    joint_velocity: np.ndarray
    joint_acceleration: np.ndarray
    tip: np.ndarray
    tip_velocity: np.ndarray
    desired: np.ndarray
    contour_error: np.ndarray
    in_plane_error: np.ndarray
    out_of_plane_error: np.ndarray
    arc_length: np.ndarray
    segment: np.ndarray
    waypoints: np.ndarray
    via_points: np.ndarray
    via_errors: np.ndarray
    via_closest: np.ndarray
    via_times: np.ndarray
    plane_normal: np.ndarray | None
    inverse_residual: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)
    lead_in: bool = False


def path_plane_normal(points: np.ndarray, *, rel_tol: float = 1e-9) -> np.ndarray | None:
    """Unit normal (3,) of the plane through ``points`` (K, 3) by SVD, or None if they are collinear
    (or not planar: the smallest singular value is not ≪ the second)."""
    P = np.asarray(points, dtype=float)
    if P.shape[0] < 3:
        return None
    s_vals, vt = np.linalg.svd(P - P.mean(axis=0), full_matrices=False)[1:]
    if s_vals[1] <= rel_tol * max(s_vals[0], 1e-300):
        return None
    if s_vals[2] > 1e-6 * s_vals[1]:
        return None
    nrm = vt[2]
    return nrm / np.linalg.norm(nrm)


def desired_polyline(plan: Plan) -> np.ndarray:
    """The desired path as a polyline (P, 3) mm: the plan's waypoints, with a curved lead-in
    (``info["lead_in_path_mm"]``, :mod:`snakecli.core.lead_in`) in place of its chord."""
    wp = np.asarray(plan.waypoints, dtype=float)
    lead = plan.info.get("lead_in_path_mm") if plan.lead_in else None
    if lead is None:
        return wp
    return np.vstack([np.asarray(lead, dtype=float), wp[2:]])


def _via_errors(tip: np.ndarray, segment: np.ndarray, t: np.ndarray, waypoints: np.ndarray, t_rec: np.ndarray,
                rec_segment: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors at the via points waypoints[j], j ≥ 1.

    Returns (turn, closest, times): ``turn`` (V,) mm is the distance from the via point to the
    tip at the record that ends segment j−1 (where the motion turns toward the next point: a
    vertex of the two-level method, the record where the iterative method's tolerance test
    passed) — the error the tolerance leaves; ``closest`` (V,) mm the closest approach of the tip
    path over segments j−1 and j (an overshooting robot passes near the point and still turns
    beyond it, Fig. 3(b)); ``times`` (V,) s of the turn.
    """
    turn, closest, times = [], [], []
    for j in range(1, len(waypoints)):
        recs = np.nonzero(rec_segment == j - 1)[0]
        tk = float(t_rec[recs[-1]]) if recs.size else float(t[-1])
        i_turn = min(int(np.searchsorted(t, tk - 1e-9)), tip.shape[0] - 1)
        turn.append(float(np.linalg.norm(tip[i_turn] - waypoints[j])))
        times.append(float(t[i_turn]))
        sel = np.nonzero((segment == j - 1) | (segment == j))[0]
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


def simulate(plan: Plan, robot: Robot, *, rate: float = 1e-3, quantise: bool = True) -> Simulation:
    """Simulate ``plan`` on ``robot`` through motors → cables → joints → tip (module docstring).

    Args:
        plan: the trial's plan (motor records, segment times, waypoints).
        robot: the robot model (the trial's attached profile).
        rate: interpolation period s (EPOS2: 1 ms).
        quantise: encoder quantisation to whole counts.

    Raises:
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
    cm = CableModel.of(robot.geometry, robot.cables)
    sign = np.asarray(act.sign, dtype=float)
    L = cm.straight_lengths + sign * pb.position / act.counts_per_mm
    Ld = sign * pb.velocity / act.counts_per_mm
    Ldd = sign * pb.acceleration / act.counts_per_mm
    jm = joints_from_cables(cm, L, Ld, Ldd)
    tip, tip_vel = tip_motion(jm.angle, jm.velocity, robot.geometry)
    segment = np.asarray(plan.segment, dtype=np.int64)[pb.record]
    segment[-1] = int(plan.segment[-1])
    wp = np.asarray(plan.waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[0] < 2:
        raise TrialFormatError("the plan has no desired path (metadata waypoints)")
    cp = point_to_polyline(tip, desired_polyline(plan))
    evec = tip - cp.point
    path_pts = wp[1:] if plan.lead_in else wp
    normal = path_plane_normal(path_pts)
    if normal is not None:
        out = evec @ normal
        inp = np.linalg.norm(evec - out[:, None] * normal, axis=1)
    else:
        out = np.full(tip.shape[0], np.nan)
        inp = np.full(tip.shape[0], np.nan)
    via_err, via_close, via_t = _via_errors(tip, segment, pb.t, wp, t_rec, np.asarray(plan.segment))
    motor_vel_rpm = pb.velocity * 60.0 / act.counts_per_turn
    motor_acc = pb.acceleration * 360.0 / act.counts_per_turn
    sim = Simulation(
        method=plan.method, rate=float(rate), t=pb.t, motor_position=np.asarray(pb.position),
        motor_velocity_rpm=motor_vel_rpm, motor_acceleration_deg_s2=motor_acc,
        cable_length=L, cable_velocity=Ld, cable_acceleration=Ldd,
        joint_angle=jm.angle, joint_velocity=jm.velocity, joint_acceleration=jm.acceleration,
        tip=tip, tip_velocity=tip_vel, desired=cp.point, contour_error=cp.distance, in_plane_error=inp,
        out_of_plane_error=out, arc_length=cp.arc_length, segment=segment, waypoints=wp,
        via_points=wp[1:], via_errors=via_err, via_closest=via_close, via_times=via_t, plane_normal=normal, inverse_residual=jm.residual,
        lead_in=bool(plan.lead_in),
    )
    summary = summarize_simulation(sim, plan)
    return Simulation(**{**sim.__dict__, "summary": summary})


def _stats(x: np.ndarray) -> dict[str, float]:
    a = np.abs(np.asarray(x, dtype=float))
    if a.size == 0:
        return {"peak": float("nan"), "rms": float("nan")}
    peak = float(a.max())
    if np.isfinite(peak):
        return {"peak": peak, "rms": float(np.sqrt(np.vdot(a.ravel(), a.ravel()) / a.size))}
    if np.all(np.isnan(a)):
        return {"peak": float("nan"), "rms": float("nan")}
    return {"peak": float(np.nanmax(a)), "rms": float(np.sqrt(np.nanmean(a * a)))}


def _per_section(x: np.ndarray, per: int) -> list[float]:
    a = np.abs(x).max(axis=0)
    return [float(v) for v in a.reshape(-1, per).max(axis=1)]


def summarize_simulation(sim: Simulation, plan: Plan) -> dict[str, Any]:
    """The figures of the report, JSON-serialisable, units in the key names.

    Motor figures are at the motor shaft (deg/s = rpm·6, deg/s²); joints in deg/s, deg/s²; CLCS in
    mm/s, mm/s². ``*_per_section`` lists the peak of each section (1-based order).
    """
    e = sim.contour_error
    deg = np.degrees
    mv = _stats(sim.motor_velocity_rpm * 6.0)
    ma = _stats(sim.motor_acceleration_deg_s2)
    jv = _stats(deg(sim.joint_velocity))
    ja = _stats(deg(sim.joint_acceleration))
    cv = _stats(sim.cable_velocity)
    ca = _stats(sim.cable_acceleration)
    speed = np.linalg.norm(sim.tip_velocity, axis=1)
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
        "in_plane_rmse_mm": _stats(sim.in_plane_error)["rms"],
        "in_plane_max_mm": _stats(sim.in_plane_error)["peak"],
        "out_of_plane_rmse_mm": _stats(sim.out_of_plane_error)["rms"],
        "out_of_plane_max_mm": _stats(sim.out_of_plane_error)["peak"],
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
        "motor_peak_acceleration_deg_s2_per_section": _per_section(sim.motor_acceleration_deg_s2, 3),
        "joint_peak_acceleration_deg_s2_per_section": _per_section(deg(sim.joint_acceleration), 2),
        "cable_peak_acceleration_mm_s2_per_section": _per_section(sim.cable_acceleration, 3),
        "cable_inverse_residual_mm": float(sim.inverse_residual.max()),
    }
    # the same smoothness and error figures on the path proper, without the lead-in from the
    # start pose (which leaves the straight, singular pose: its joint rates grow like √t there)
    keep = sim.segment != 0 if plan.lead_in else np.ones(sim.t.shape[0], dtype=bool)
    if not keep.any():
        keep = np.ones(sim.t.shape[0], dtype=bool)
    ep = e[keep]
    out.update({
        "path_contour_rmse_mm": float(np.sqrt(np.mean(ep * ep))),
        "path_contour_max_mm": float(ep.max()),
        "path_motor_peak_acceleration_deg_s2": _stats(sim.motor_acceleration_deg_s2[keep])["peak"],
        "path_motor_rms_acceleration_deg_s2": _stats(sim.motor_acceleration_deg_s2[keep])["rms"],
        "path_motor_peak_velocity_deg_s": _stats(sim.motor_velocity_rpm[keep] * 6.0)["peak"],
        "path_joint_peak_acceleration_deg_s2": _stats(deg(sim.joint_acceleration[keep]))["peak"],
        "path_joint_rms_acceleration_deg_s2": _stats(deg(sim.joint_acceleration[keep]))["rms"],
        "path_cable_peak_acceleration_mm_s2": _stats(sim.cable_acceleration[keep])["peak"],
    })
    if "tolerance_mm" in plan.info:
        out["tolerance_mm"] = float(plan.info["tolerance_mm"])
    return out


#: The figures compared between trials: (key, label, unit) — ratios are other / baseline.
COMPARED = (
    ("motor_peak_acceleration_deg_s2", "max motor acceleration", "deg/s²"),
    ("motor_rms_acceleration_deg_s2", "RMS motor acceleration", "deg/s²"),
    ("motor_peak_velocity_deg_s", "max motor velocity", "deg/s"),
    ("joint_peak_acceleration_deg_s2", "max joint acceleration", "deg/s²"),
    ("joint_rms_acceleration_deg_s2", "RMS joint acceleration", "deg/s²"),
    ("cable_peak_acceleration_mm_s2", "max CLCS acceleration", "mm/s²"),
    ("path_motor_peak_acceleration_deg_s2", "max motor acceleration, path without lead-in", "deg/s²"),
    ("path_joint_peak_acceleration_deg_s2", "max joint acceleration, path without lead-in", "deg/s²"),
    ("path_cable_peak_acceleration_mm_s2", "max CLCS acceleration, path without lead-in", "mm/s²"),
    ("contour_rmse_mm", "contour RMSE", "mm"),
    ("contour_max_mm", "contour max", "mm"),
    ("via_point_max_mm", "via-point error max", "mm"),
    ("time_to_complete_s", "time to complete", "s"),
)


def compare(summaries: list[dict[str, Any]], *, sections: tuple[int, ...] = ()) -> dict[str, Any]:
    """Ratios between trials, as the paper quotes them (two-level as a fraction of iterative).

    The baseline is the first ``iterative`` trial (else the first trial); every other trial gets
    ``ratios[key] = other / baseline`` for :data:`COMPARED`, the joint-acceleration
    ``reduction`` = 1 − ratio (the paper: 78.7 %), and the same ratios restricted to ``sections``
    (1-based) when given.
    """
    if len(summaries) < 2:
        return {"baseline": 0, "pairs": []}
    base = next((i for i, s in enumerate(summaries) if s.get("method") == "iterative"), 0)
    b = summaries[base]
    pairs = []
    for i, s in enumerate(summaries):
        if i == base:
            continue
        ratios = {k: _ratio(s.get(k), b.get(k)) for k, _l, _u in COMPARED}
        entry: dict[str, Any] = {"trial": i, "baseline": base, "ratios": ratios,
                                 "joint_acceleration_reduction": (None if ratios["joint_peak_acceleration_deg_s2"] is None
                                                                  else 1.0 - ratios["joint_peak_acceleration_deg_s2"])}
        if sections:
            sec = {}
            for key in ("motor_peak_acceleration_deg_s2_per_section", "joint_peak_acceleration_deg_s2_per_section",
                        "cable_peak_acceleration_mm_s2_per_section"):
                mine = max(s[key][k - 1] for k in sections)
                theirs = max(b[key][k - 1] for k in sections)
                sec[key.replace("_per_section", "")] = {"trial": mine, "baseline": theirs, "ratio": _ratio(mine, theirs)}
            entry["sections"] = {"sections": list(sections), **sec}
        pairs.append(entry)
    return {"baseline": base, "pairs": pairs}


def _ratio(a: Any, b: Any) -> float | None:
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return None
    if not np.isfinite(a) or not np.isfinite(b) or b == 0:
        return None
    return a / b
