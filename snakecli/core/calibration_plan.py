"""``snake calibrate plan``: static poses chosen for identifiability, visited and held (see
README, "snake calibrate").

1. **Candidates**: smooth bends — each joint axis follows a random low-order curve along the
   arm (a constant-curvature arc, an S, a twist), within ``fraction`` of the joint limits (so
   the straight joint-space moves from the straight pose and between poses stay within them),
   stable under the prior plant.
2. **Selection** (greedy D-optimal): the identification Jacobian
   (:mod:`snakecli.core.identification`) of every candidate at the prior, columns scaled by the
   prior's standard deviations (frames by 1 mrad and 1 mm), and poses added one at a time to
   maximise log det(JᵀJ + the priors' information); then ordered by a nearest-neighbour tour from
   the straight pose. The condition number reported is that of the selected poses' scaled
   Jacobian without the mass columns (the masses come from the CAD: scaled together with the
   tensions and the stiffness they leave every pose unchanged, which only their priors hold).
3. **Trial**: joint-space moves along straight lines, each a time-optimal double-S
   (:class:`~snakecli.core.trajectory.DoubleS`) whose limits keep the tip within the profile's
   v_max, a_max and j_max (the tip's speed per unit joint-space speed is measured along the move),
   stretched to whole control periods; each pose is held ``hold_s``; then cables and motors as
   for any plan (:func:`snakecli.core.lower_level.build_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core import equilibrium as eqm
from snakecli.core.cables import CableModel
from snakecli.core.identification import FRAME_SCALE, IdentificationModel
from snakecli.core.kinematics import forward_kinematics, velocity_jacobian
from snakecli.core.lower_level import build_plan
from snakecli.core.model import Robot
from snakecli.core.plan import Plan
from snakecli.core.plant import Plant
from snakecli.core.plant_model import PlantModel
from snakecli.core.so3 import quat_from_matrix
from snakecli.core.trajectory import DoubleS, TrialBounds, grid_duration
from snakecli.errors import Buckling, EquilibriumError

#: Candidate poses drawn per selected pose.
CANDIDATES_PER_POSE = 8
#: Fraction of the joint limit the poses may use.
POSE_FRACTION = 0.7
#: Least cable tension of a pose under the prior plant, N: a margin for the unknown zero offsets
#: (a cable slack at a hold tells nothing about its offset and kinks the fit).
POSE_MIN_TENSION = 10.0
#: Points along a move where the tip's speed per unit joint speed is measured.
MOVE_PROBES = 17
#: Margin on the measured gain (the tip's speed between the probes may be a little higher).
MOVE_MARGIN = 1.03


def smooth_pose(rng: np.random.Generator, sections: int, limit: float) -> np.ndarray:
    """A smooth bend (2n,) rad: per axis a0 + a1·s + a2·cos(πs·w + φ) along s ∈ [0, 1], within ±limit."""
    s = np.linspace(0.0, 1.0, sections)
    out = np.empty(2 * sections)
    for axis in range(2):
        a = rng.uniform(-1, 1, 3) * limit
        w = rng.uniform(0.5, 2.0)
        ph = rng.uniform(0, 2 * np.pi)
        curve = a[0] * 0.5 + a[1] * 0.5 * s + a[2] * 0.6 * np.cos(np.pi * w * s + ph)
        out[axis::2] = np.clip(curve + rng.normal(0, 0.1 * limit, sections), -limit, limit)
    return out


def _held(robot: Robot, prior: Plant | None, poses: np.ndarray) -> np.ndarray:
    """(P,) bool: the prior plant holds each pose under its rigid command (stable, converged, every
    cable at ``POSE_MIN_TENSION`` or more)."""
    if prior is None or not prior.elastic:
        return np.ones(poses.shape[0], dtype=bool)
    pm = PlantModel.of(robot, prior)
    cm = CableModel.of(robot.geometry, robot.cables)
    ok = np.zeros(poses.shape[0], dtype=bool)
    for i, th in enumerate(poses):
        try:
            eq = eqm.solve(pm, (cm.lengths(th) - cm.straight_lengths)[None], th[None])
            eqm.require_stable(eq)
            ok[i] = bool(eq.tension.min() >= POSE_MIN_TENSION)
        except (Buckling, EquilibriumError):
            pass
    return ok


#: The standard error of one averaged hold that the selection assumes, mm (AT960, 2 s hold).
NOISE_MM = 0.005


def _scaled_blocks(robot: Robot, prior: Plant | None, poses: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    cm = CableModel.of(robot.geometry, robot.cables)
    model = IdentificationModel(robot, prior, cm.lengths(poses) - cm.straight_lengths)
    L = model.layout
    phi = model.initial()
    _pred, J = model.jacobian(phi)
    _mean, sig = model.prior_of()
    scale = np.concatenate([sig, np.tile(FRAME_SCALE, L.recordings)])
    keep = np.ones(L.size, dtype=bool)
    if L.massive:
        keep[L.masses] = False
    return J * scale / NOISE_MM, L.model, keep


def condition_number(J: np.ndarray, keep: np.ndarray | None = None) -> float:
    """Condition number of the identification Jacobian J (…, P) (scaled columns), over the
    parameter columns ``keep`` (default all)."""
    A = J.reshape(-1, J.shape[-1])
    if keep is not None:
        A = A[:, keep]
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@dataclass(frozen=True)
class PoseSet:
    """Selected poses (P, 2n) rad in visiting order, their condition number, candidates drawn."""

    poses: np.ndarray
    condition: float
    candidates: int


def choose_poses(robot: Robot, prior: Plant | None, count: int, seed: int, *, fraction: float = POSE_FRACTION) -> PoseSet:
    """Select ``count`` well-spread, identifiable, held poses (module docstring)."""
    rng = np.random.default_rng(seed)
    n = robot.geometry.sections
    lim = robot.geometry.joint_limit * fraction
    cand = np.stack([smooth_pose(rng, n, lim) for _ in range(max(CANDIDATES_PER_POSE * count, 4 * count))])
    cand = cand[_held(robot, prior, cand)]
    if cand.shape[0] < count:
        raise Buckling(f"only {cand.shape[0]} of the candidate poses are held by the prior plant; need {count}")
    blocks, n_model, keep = _scaled_blocks(robot, prior, cand)  # (C, 3, P)
    P = blocks.shape[2]
    info = np.diag(np.r_[np.ones(n_model), np.full(P - n_model, 1e-6)])  # the priors' information
    chosen: list[int] = []
    left = list(range(cand.shape[0]))
    for _ in range(count):
        G = np.einsum("cki,ckj->cij", blocks[left], blocks[left])
        _sign, logdet = np.linalg.slogdet(info[None] + G)
        best = left[int(np.argmax(logdet))]
        chosen.append(best)
        info = info + blocks[best].T @ blocks[best]
        left.remove(best)
    poses = cand[chosen]
    # a nearest-neighbour tour from the straight pose
    order, here, rest = [], np.zeros(2 * n), list(range(count))
    while rest:
        j = min(rest, key=lambda i: float(np.linalg.norm(poses[i] - here)))
        order.append(j)
        here = poses[j]
        rest.remove(j)
    poses = poses[order]
    return PoseSet(poses=poses, condition=condition_number(blocks[np.array(chosen)[order]] * NOISE_MM, keep),
                   candidates=int(cand.shape[0]))


def _move(robot: Robot, a: np.ndarray, b: np.ndarray, T: float, t0: float = 0.0, bounds: TrialBounds | None = None):
    """Samples (after the start) of a jerk-limited straight joint-space move a → b on the grid of T;
    the trial up to its end (``t0`` before it) is checked against ``bounds`` before its samples are made."""
    d = b - a
    h = float(np.linalg.norm(d))
    if h < 1e-12:
        return np.zeros(0), np.zeros((0, a.size)), np.zeros((0, a.size)), np.zeros((0, a.size))
    u = d / h
    probes = a + np.linspace(0, 1, MOVE_PROBES)[:, None] * d
    Jp = velocity_jacobian(probes, robot.geometry)[:, 3:]
    gain = MOVE_MARGIN * float(np.max(np.linalg.norm(Jp @ u, axis=1)))  # mm of tip per rad of joint-space arc
    lim = robot.limits
    prof = DoubleS.plan(h, lim.v_max / gain, lim.a_max / gain, lim.j_max / gain)
    end = t0 + prof.duration
    (bounds or TrialBounds()).check(end, end / T, "the calibration trial")
    m = grid_duration(prof.duration, T)
    sprof = prof.scaled(m * T)
    tl = np.arange(1, m + 1) * T
    s, v, acc, _j = sprof.evaluate(tl)
    th = a + np.outer(s / h, d)
    th[-1] = b
    return tl, th, np.outer(v, u), np.outer(acc, u)


#: Directions tried for the one-sided approach: (cos ψ, sin ψ) on every section's two joints, ψ every 5°.
APPROACH_ANGLES_DEG = np.arange(0.0, 360.0, 5.0)


@dataclass(frozen=True)
class Approach:
    """The one-sided approach of every hold (``calibrate plan --approach-deg``): the last move
    into each pose runs along ``direction`` (2n,) (per section (cos ψ, sin ψ), ψ = ``angle_deg``)
    over ``step`` rad per unit, so every cable's last motion has the same sign at every hold
    (its friction state alike); ``consistent`` cables keep their sign at all poses, ``margin`` is
    the least |dL/ds| over the poses and cables, mm/rad."""

    step: float
    direction: np.ndarray
    angle_deg: float
    consistent: int
    margin: float


def one_sided_approach(robot: Robot, poses: np.ndarray, step: float) -> Approach:
    """The approach direction for ``poses`` (P, 2n): of the :data:`APPROACH_ANGLES_DEG`, the one
    whose cable rates J_L(θ)·s keep their straight-pose sign at every pose for the most cables,
    with the largest least magnitude among those."""
    cm = CableModel.of(robot.geometry, robot.cables)
    J = cm.jacobian(np.asarray(poses, dtype=float))
    J0 = cm.jacobian(np.zeros((1, robot.geometry.dof)))[0]
    best = None
    for deg in APPROACH_ANGLES_DEG:
        a = np.radians(deg)
        s = np.tile([np.cos(a), np.sin(a)], robot.geometry.sections)
        r, r0 = J @ s, J0 @ s
        same = np.all(np.sign(r) == np.sign(r0)[None], axis=0) & (np.abs(r0) > 0)
        margin = float(np.min(np.abs(r))) if r.size else 0.0
        key = (int(same.sum()), margin)
        if best is None or key > best[0]:
            best = (key, s, float(deg))
    (consistent, margin), s, deg = best
    return Approach(step=float(step), direction=s, angle_deg=deg, consistent=consistent, margin=margin)


def calibration_plan(robot: Robot, poses: np.ndarray, hold_s: float,
                     bounds: TrialBounds | None = None,
                     approach: Approach | None = None) -> tuple[Plan, list[tuple[float, float]]]:
    """The trial visiting ``poses`` (P, 2n) from the straight start and holding each ``hold_s`` s
    (no longer than ``bounds``, default :class:`~snakecli.core.trajectory.TrialBounds`, checked
    move by move before each one's samples are made). With ``approach`` each pose is reached
    from ``pose − step · direction`` (a second short move), so every hold is approached from one
    side.

    Returns the plan (segment 2k is the move to pose k, 2k+1 its hold) and the hold windows
    [(start, end)] s.
    """
    T = robot.limits.control_period
    n_hold = max(1, int(round(hold_s / T)))
    here = robot.start_theta.copy()
    ts, ths, thds, thdds, segs = [np.zeros(1)], [here[None]], [np.zeros((1, here.size))], [np.zeros((1, here.size))], [np.zeros(1, int)]
    t0 = 0.0
    holds = []
    for k, pose in enumerate(poses):
        via = [pose] if approach is None or approach.step <= 0 else [pose - approach.step * approach.direction, pose]
        for target in via:
            tl, th, thd, thdd = _move(robot, here, target, T, t0 + n_hold * T, bounds)
            ts.append(t0 + tl)
            ths.append(th)
            thds.append(thd)
            thdds.append(thdd)
            segs.append(np.full(tl.size, 2 * k))
            t0 += tl[-1] if tl.size else 0.0
            here = target
        tl = np.arange(1, n_hold + 1) * T
        ts.append(t0 + tl)
        ths.append(np.repeat(pose[None], n_hold, 0))
        thds.append(np.zeros((n_hold, here.size)))
        thdds.append(np.zeros((n_hold, here.size)))
        segs.append(np.full(n_hold, 2 * k + 1))
        holds.append((t0, t0 + n_hold * T))
        t0 += n_hold * T
        here = pose
    t = np.round(np.concatenate(ts) / T) * T
    theta, theta_dot, theta_dd = np.vstack(ths), np.vstack(thds), np.vstack(thdds)
    Tk = forward_kinematics(theta, robot.geometry)
    Jh = velocity_jacobian(theta, robot.geometry)
    vel = np.einsum("nki,ni->nk", Jh[:, 3:], theta_dot)
    eps = 1e-6  # J̇θ̇ as the derivative of J(θ + ε θ̇) θ̇ (a directional derivative, not a time difference)
    Jp = velocity_jacobian(theta + eps * theta_dot, robot.geometry)[:, 3:]
    Jm = velocity_jacobian(theta - eps * theta_dot, robot.geometry)[:, 3:]
    acc = np.einsum("nki,ni->nk", Jh[:, 3:], theta_dd) + np.einsum("nki,ni->nk", (Jp - Jm) / (2 * eps), theta_dot)
    waypoints = np.vstack([Tk[0, :3, 3], forward_kinematics(poses, robot.geometry)[:, :3, 3]])
    plan = build_plan(robot, method="calibration", t=t, position=Tk[:, :3, 3], velocity=vel, acceleration=acc,
                      orientation=quat_from_matrix(Tk[:, :3, :3]), segment=np.concatenate(segs), lead_in=False,
                      theta=theta, theta_dot=theta_dot, waypoints=waypoints, ik_residual=np.zeros(t.size),
                      info={})
    return plan, holds
