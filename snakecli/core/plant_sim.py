"""The plant driven by motor records: a quasi-static equilibrium at every drive sample.

:func:`plant_motion` takes the commanded cable displacements Δ(t) at the drive's interpolation
samples (what the motor counts say, see :func:`cable_displacements`) and returns the plant's
joints, tip and tensions at every sample (see README, "Physical plant"):

1. **Coarse grid.** A sparse spine of samples (≥ 1 s apart) is solved one after the other by
   Newton from the previous equilibrium moved as the rigid model moves in between (quasi-static
   continuation, :func:`snakecli.core.equilibrium.solve`); the rest of the coarse grid (the PVT
   records) batched, from the spine's cubic Hermite interpolant. The Hessian at every coarse
   pose must be positive definite (else :class:`~snakecli.errors.Buckling`); the rate of each
   follows from the implicit function theorem: H θ̇ = J_fᵀ K Δ̇.
2. **Every sample, batched.** Between two coarse poses θ(t) is started from the cubic Hermite
   interpolant of (θ, θ̇) at both ends and corrected by chord-Newton steps δθ = −H⁻¹F(θ) with H⁻¹
   interpolated between the coarse neighbours until the step is below the tolerance — the force balance is met at
   every sample, not interpolated. Samples that do not converge so (a cable going slack, a
   reversal with friction) get the full Newton method; samples whose set of slack cables
   differs from their coarse neighbours' get their own stability check.
3. **Backlash** (a play operator of the backlash width on every joint, in sequence) and forward
   kinematics on the plant's geometry.

Without friction the equilibrium has no memory, so step 2 is exact whatever the coarse grid;
with friction the sliding state of each cable follows the motor's motion
(:func:`~snakecli.core.plant_model.friction_directions`). Rigid cables (no stiffness): the joints
are the least-squares fit of the cable lengths on the plant geometry: the rigid model's inverse
when the lengths fit a pose exactly, else the equilibrium of bilateral unit springs
(:meth:`~snakecli.core.plant_model.PlantModel.least_squares_of`).

**Compiled.** The per-sample work — the Newton solves, the chord steps, the statics of the
stability checks and rates, the tip — runs in the compiled kernels of
:mod:`snakecli.core.kernels.plant` when numba runs (``compiled=None``: when it pays,
:func:`snakecli.core.kernels.worth`); the numpy code of this module and of
:mod:`~snakecli.core.equilibrium` / :mod:`~snakecli.core.statics` is their oracle in the tests and
the fallback. The algorithm and every decision (which samples fall back, are re-checked or
redone) are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from snakecli.core import equilibrium as eqm
from snakecli.core import kernels
from snakecli.core import plant_kinematics as pk
from snakecli.core.cables import CableModel
from snakecli.core.model import Actuation, Robot
from snakecli.core.plant import Plant
from snakecli.core.plant_model import PlantModel, friction_directions
from snakecli.core.statics import statics, symmetric_part
from snakecli.errors import EquilibriumError

#: Chord-Newton stops when its step is below this in every joint, rad.
CHORD_TOLERANCE = 1e-10
#: Chord-Newton steps before a sample gets the full Newton method.
CHORD_ITERATIONS = 8
#: The coarse samples solved one after the other are at least this far apart, s (the rest of the
#: coarse grid is solved batched from their interpolant).
SEQUENTIAL_SPACING = 1.0
#: A batched coarse solve whose change from its neighbour differs from the rigid model's by more
#: than this (rad) may have found another equilibrium branch: the grid is redone in sequence.
BRANCH_JUMP = 1e-3
#: Between two drive samples the pose may not differ from θ̇·dt by more than this (rad): else the
#: samples from there on are redone in sequence (and a jump that stays is a snap-through).
SAMPLE_JUMP = 1e-4
#: Samples per batched evaluation (memory ~ 100 kB a sample).
CHUNK = 2048
#: CPU seconds per drive sample the compiled kernels save over the numpy code (≈ 45 µs against
#: ≈ 5 µs, the square on a random plant: ``tests/benchmarks/bench_plant.py``), for ``kernels.worth``.
PLANT_NUMPY_S = 40e-6
#: The compiled kernels of :mod:`snakecli.core.kernels.plant` that a run uses.
KERNELS = ("newton", "chord", "statics_h", "tip_motion")


@dataclass(frozen=True)
class _Compiled:
    """The compiled kernels (name → function) and the plant packed for them."""

    model: tuple
    fn: dict


def _compiled_for(pm: PlantModel, compiled: bool | None, samples: int) -> _Compiled | None:
    """The kernels for this run: None for the numpy path (``compiled`` False, or None and not worth
    it, or the kernels are off); ``compiled=True`` and the kernels off is a RuntimeError."""
    if compiled is False or (compiled is None and not kernels.worth(samples * PLANT_NUMPY_S)):
        return None
    fns = {name: kernels.compiled("plant", name) for name in KERNELS}
    if any(f is None for f in fns.values()):
        if compiled:
            raise RuntimeError(f"the compiled kernels are off: {kernels.status()['reason']}")
        return None
    from snakecli.core.kernels.plant import pack

    return _Compiled(model=pack(pm), fn=fns)


def _solve(pm: PlantModel, kn: _Compiled | None, delta, theta0, direction=None) -> eqm.Equilibrium:
    return eqm.solve(pm, delta, theta0, direction=direction, compiled=kn is not None,
                     model=None if kn is None else kn.model)


def _hessian_statics(pm: PlantModel, kn: _Compiled | None, theta, delta, direction=None, rate=None):
    """Statics with the Hessian at solved poses (tension, force, taut, Hessian; with ``rate`` the
    response): :func:`~snakecli.core.statics.statics`, or the compiled ``statics_h``."""
    if kn is None:
        return statics(pm, theta, delta, direction=direction, hessian=True)
    from snakecli.core.kernels.plant import c64
    from snakecli.core.statics import Statics

    M, n2 = np.shape(theta)
    m = pm.cables
    T, F, H = np.empty((M, m)), np.empty((M, n2)), np.empty((M, n2, n2))
    resp = np.empty((M, n2))
    taut = np.empty((M, m), dtype=bool)
    dirs = np.zeros((M, m)) if direction is None else c64(direction)
    kn.fn["statics_h"](kn.model, c64(theta), c64(delta), dirs, np.zeros((M, m)) if rate is None else c64(rate),
                       rate is not None, T, taut, F, H, resp)
    return Statics(tension=T, stretch=None, force=F, energy=None, hessian=H, jac_l=None, frames=None, factors=None,
                   response=None if rate is None else resp, taut=taut)


@dataclass(frozen=True)
class PlantMotion:
    """The plant's response at M drive samples (n sections, m = 3n cables).

    t (M,) s; theta (M, 2n) rad (after backlash); theta_dot (M, 2n) rad/s; tip (M, 3) mm and
    tip_velocity (M, 3) mm/s on the plant's geometry; tension (M, m) N (None for rigid cables);
    slack (M, m) bool; coarse (G,) indices of the coarse samples and coarse_min_eigenvalue (G,)
    N·mm/rad² of their Hessians; info: solver figures (iterations, fallbacks, stability checks).
    """

    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    tip: np.ndarray
    tip_velocity: np.ndarray
    tension: np.ndarray | None
    slack: np.ndarray
    coarse: np.ndarray
    coarse_min_eigenvalue: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


def cable_displacements(counts: np.ndarray, act: Actuation) -> np.ndarray:
    """Motor positions (..., m) qc → commanded cable displacement Δ (..., m) mm (sign · qc / (qc/mm))."""
    return np.asarray(act.sign, dtype=float) * np.asarray(counts, dtype=float) / act.counts_per_mm


def _hermite(t: np.ndarray, t0: np.ndarray, t1: np.ndarray, p0, p1, v0, v1) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite value and derivative at t (K,) between (t0, p0, v0) and (t1, p1, v1) (rows)."""
    h = (t1 - t0)[:, None]
    s = ((t - t0) / np.where(t1 > t0, t1 - t0, 1.0))[:, None]
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    p = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    hs = np.where(h > 0, h, 1.0)
    v = (d00 * p0 + d01 * p1) / hs + d10 * v0 + d11 * v1
    return p, v


def equilibrium_rates(st, pm: PlantModel, delta_rate: np.ndarray) -> np.ndarray:
    """θ̇ = H⁻¹ J_fᵀ K Δ̇ at solved poses (statics with Hessian ``st``), (M, 2n) rad/s (J_fᵀ K Δ̇: the
    statics' response when it has it, for this ``delta_rate``)."""
    if st.response is not None:
        rhs = st.response
    else:
        kt = np.where(st.taut, pm.stiffness, 0.0)
        Jf = st.jac_l if pm.mu == 0 else st.jac_l * np.repeat(np.swapaxes(st.factors, 1, 2), 2, axis=2)
        rhs = np.einsum("mci,mc->mi", Jf, kt * delta_rate)
    return np.linalg.solve(st.hessian, rhs[:, :, None])[:, :, 0]


def _play(theta: np.ndarray, width: float) -> np.ndarray:
    """Play (backlash) operator of total ``width`` rad on every column of θ (M, 2n), in sequence."""
    if width <= 0:
        return theta
    out = np.empty_like(theta)
    half = 0.5 * width
    cur = theta[0].copy()
    out[0] = cur
    for i in range(1, theta.shape[0]):
        np.clip(cur, theta[i] - half, theta[i] + half, out=cur)
        out[i] = cur
    return out


#: Rigid cables whose lengths disagree (zero offsets) by more than this RMS per section, mm, are an error.
RIGID_MAX_RESIDUAL = 5.0


def _rigid_motion(robot: Robot, lengths: np.ndarray, rate: np.ndarray,
                  max_residual: float = RIGID_MAX_RESIDUAL) -> tuple[np.ndarray, np.ndarray]:
    """Joints of inextensible cables of the given lengths (M, m): the rigid model's least-squares inverse
    (lengths that fit no pose within ``max_residual`` mm RMS per section are an error)."""
    from snakecli.core.cable_inverse import joints_from_cables

    cm = CableModel.of(robot.geometry, robot.cables)
    jm = joints_from_cables(cm, lengths, rate, max_residual=max_residual)
    return jm.angle, jm.velocity


def _continuation(pm: PlantModel, kn, rows: np.ndarray, delta, direction, t, rigid: np.ndarray, theta: np.ndarray,
                  rigid_before: np.ndarray | None) -> tuple[np.ndarray, int]:
    """Solve ``rows`` one after the other, each from the last equilibrium moved by the rigid model's
    motion (``rigid`` (R, 2n) at the rows; ``rigid_before`` at the pose ``theta`` solved before them,
    None when ``theta`` is only a start). A solution farther than ``MAX_EXCURSION`` from its
    prediction snapped through (:class:`Buckling`)."""
    out = np.empty((rows.size, pm.dof))
    iters = 0
    prev_rigid = rigid_before
    for j, i in enumerate(rows):
        guess = theta if prev_rigid is None else theta + (rigid[j] - prev_rigid)
        d_i = None if direction is None else direction[i:i + 1]
        try:
            eq = _solve(pm, kn, delta[i:i + 1], guess[None], d_i)
        except EquilibriumError as exc:
            try:  # the first solve, from the rigid pose only: reach it from the motors' zero instead
                if prev_rigid is not None:
                    raise
                eq = _from_zero(pm, kn, delta[i], d_i)
            except EquilibriumError:
                raise EquilibriumError(f"{exc} at sample {i} (t = {t[i]:.3f} s)", sample=int(i)) from None
        eqm.require_stable(eq, samples=np.array([i]), times=t[i:i + 1],
                           max_excursion=np.inf if prev_rigid is None else eqm.MAX_EXCURSION)
        theta = eq.theta[0]
        prev_rigid = rigid[j]
        iters += int(eq.iterations[0])
        out[j] = theta
    return out, iters


#: the homotopy of :func:`_from_zero`: its first step (a fraction of the command) and the smallest
#: it may halve to before the solve is given up
HOMOTOPY_FIRST_STEP = 0.125
HOMOTOPY_MIN_STEP = 1.0 / 1024


def _from_zero(pm: PlantModel, kn, delta: np.ndarray, direction) -> eqm.Equilibrium:
    """The equilibrium for the cable displacements ``delta`` (m,) reached as the rig reaches it,
    from the motors' zero: the straight pose's equilibrium first (θ = 0 is where the cable model's
    straight lengths hold), then the command scaled by λ from 0 to 1, each solve from the last,
    the step halved where one does not converge. The first sample of a compensated plan commands
    stretched lengths that the rigid inverse (Newton's usual start) may place far from where the
    elastic plant settles.

    Raises:
        EquilibriumError: a step would have to be smaller than ``HOMOTOPY_MIN_STEP``.
    """
    theta = np.zeros((1, pm.dof))
    lam, step = 0.0, HOMOTOPY_FIRST_STEP
    eq = _solve(pm, kn, 0.0 * delta[None], theta, direction)
    while lam < 1.0:
        nxt = min(1.0, lam + step)
        try:
            eq = _solve(pm, kn, nxt * delta[None], eq.theta, direction)
        except EquilibriumError:
            step *= 0.5
            if step < HOMOTOPY_MIN_STEP:
                raise
            continue
        lam = nxt
        step = min(2 * step, HOMOTOPY_FIRST_STEP)
    return eq


def _follow_branch(pm: PlantModel, kn, G: np.ndarray, thG: np.ndarray, rigidG: np.ndarray, delta, direction, t) -> int:
    """Check the batched coarse solutions against continuation: where one changes from its
    predecessor by more than ``BRANCH_JUMP`` beyond the rigid model's change, solve it again from
    the predecessor (and go on to the next while the answers differ). Updates ``thG``; returns the
    Newton iterations spent."""
    iters = 0
    j = 1
    while j < G.size:
        pred = thG[j - 1] + (rigidG[j] - rigidG[j - 1])
        if np.max(np.abs(thG[j] - pred)) <= BRANCH_JUMP:
            j += 1
            continue
        redo, more = _continuation(pm, kn, G[j:j + 1], delta, direction, t, rigidG[j:j + 1], thG[j - 1], rigidG[j - 1])
        iters += more
        moved = np.max(np.abs(redo[0] - thG[j])) > 1e-9
        thG[j] = redo[0]
        j += 1
        while moved and j < G.size:  # the branch changed: follow it until the batched answers agree again
            redo, more = _continuation(pm, kn, G[j:j + 1], delta, direction, t, rigidG[j:j + 1], thG[j - 1],
                                       rigidG[j - 1])
            iters += more
            moved = np.max(np.abs(redo[0] - thG[j])) > 1e-9
            thG[j] = redo[0]
            j += 1
    return iters


def _repair_jumps(pm: PlantModel, kn, th, thd, tension, slack, t, delta, direction) -> np.ndarray:
    """Find samples whose pose jumps from the previous one (beyond ``SAMPLE_JUMP`` of the rate's
    prediction; a change of a friction state excused) and re-solve from there one sample after the
    other until the poses agree again. Arrays are updated in place; returns the re-solved samples."""
    dt = np.diff(t)[:, None]
    jump = np.max(np.abs(th[1:] - th[:-1] - 0.5 * (thd[1:] + thd[:-1]) * dt), axis=1) > SAMPLE_JUMP
    if direction is not None:
        jump &= ~np.any(direction[1:] != direction[:-1], axis=1)
    bad = np.nonzero(jump)[0] + 1
    done: list[int] = []
    k_end = -1
    for k in bad:
        if k <= k_end:
            continue
        i = int(k)
        while i < th.shape[0]:
            guess = th[i - 1] + thd[i - 1] * (t[i] - t[i - 1])
            d = None if direction is None else direction[i:i + 1]
            eq = _solve(pm, kn, delta[i:i + 1], guess[None], d)
            eqm.require_stable(eq, samples=np.array([i]), times=t[i:i + 1])
            same = np.max(np.abs(eq.theta[0] - th[i])) <= SAMPLE_JUMP * 1e-2
            th[i], tension[i], slack[i] = eq.theta[0], eq.tension[0], eq.slack[0]
            done.append(i)
            i += 1
            if same:
                break
        k_end = i - 1
    return np.array(done, dtype=np.int64)


def _tip_and_velocity(pm: PlantModel, theta: np.ndarray, theta_dot: np.ndarray,
                      kn: _Compiled | None = None) -> tuple[np.ndarray, np.ndarray]:
    tip = np.empty((theta.shape[0], 3))
    vel = np.empty((theta.shape[0], 3))
    if kn is not None:
        from snakecli.core.kernels.plant import c64

        kn.fn["tip_motion"](kn.model, c64(theta), c64(theta_dot), tip, vel)
        return tip, vel
    for a in range(0, theta.shape[0], CHUNK):
        sl = slice(a, a + CHUNK)
        fr = pk.frames(pm, theta[sl])
        tip[sl] = fr.tool
        vel[sl] = np.einsum("mki,mi->mk", pk.tool_jacobian(pm, fr), theta_dot[sl])
    return tip, vel


def plant_motion(robot: Robot, plant: Plant, t: np.ndarray, delta: np.ndarray, delta_rate: np.ndarray, *,
                 coarse: np.ndarray | None = None, start: np.ndarray | None = None,
                 chord_tolerance: float = CHORD_TOLERANCE, sequential_spacing: float = SEQUENTIAL_SPACING,
                 compiled: bool | None = None) -> PlantMotion:
    """The plant's quasi-static response to commanded cable displacements (module docstring).

    Args:
        robot: the profile's robot (geometry, cables).
        plant: the plant (``Plant()`` = ideal).
        t: (M,) s, increasing: the drive samples.
        delta: (M, m) mm commanded cable displacement from the motors' zero (:func:`cable_displacements`).
        delta_rate: (M, m) mm/s its rate (the drive's velocity demand).
        coarse: sorted sample indices solved by the full Newton method (default: every 100th; 0 and
            M−1 are added); those at least ``sequential_spacing`` s apart one after the other (the
            continuation), the rest batched from the interpolant of those.
        start: (2n,) rad, the start of the first Newton solve (default: the rigid inverse of sample 0).
        chord_tolerance: rad, the step below which a sample counts as solved.
        compiled: the per-sample work in the compiled kernels (True; RuntimeError if they are off),
            in numpy (False), or compiled when numba runs and it pays (None, module docstring).

    Raises:
        Buckling: the Hessian at an equilibrium is not positive definite, or the plant snapped
            through (names the sample and time).
        EquilibriumError: Newton found no equilibrium at a sample.
    """
    t = np.asarray(t, dtype=float)
    delta = np.asarray(delta, dtype=float)
    delta_rate = np.asarray(delta_rate, dtype=float)
    M = t.shape[0]
    pm = PlantModel.of(robot, plant)
    rigid = not pm.elastic
    if rigid and not np.any(pm.zero_offset):  # the lengths fit a pose exactly: the rigid model's own inverse
        straight = CableModel.of(robot.geometry, robot.cables).straight_lengths
        theta, theta_dot = _rigid_motion(robot, straight + delta, delta_rate)
        theta = _play(theta, pm.backlash)
        tip, vel = _tip_and_velocity(pm, theta, theta_dot, _compiled_for(pm, compiled, M))
        return PlantMotion(t=t, theta=theta, theta_dot=theta_dot, tip=tip, tip_velocity=vel, tension=None,
                           slack=np.zeros(delta.shape, dtype=bool), coarse=np.zeros(0, dtype=np.int64),
                           coarse_min_eigenvalue=np.zeros(0), info={"model": "rigid"})
    if rigid:  # inconsistent lengths: their least-squares pose
        pm = PlantModel.least_squares_of(robot, plant)
    kn = _compiled_for(pm, compiled, M)
    direction = friction_directions(delta_rate) if pm.mu > 0 else None
    G = np.unique(np.concatenate([[0, M - 1], np.arange(0, M, 100) if coarse is None else np.asarray(coarse, dtype=np.int64)]))
    G = G[(G >= 0) & (G < M)]
    thG, info = _coarse_equilibria(pm, kn, robot, t, delta, delta_rate, direction, G, start, sequential_spacing)
    th, thd, tension, slack, lamG, more = _every_sample(pm, kn, t, delta, delta_rate, direction, G, thG, chord_tolerance)
    info.update(more)
    # 3. backlash and the tip
    th_out = _play(th, pm.backlash)
    tip, vel = _tip_and_velocity(pm, th_out, thd, kn)
    if rigid:
        tension, slack = None, np.zeros(delta.shape, dtype=bool)
    info = {"model": "rigid (least squares)" if rigid else "elastic", **info, "samples": int(M),
            "compiled": kn is not None}
    return PlantMotion(t=t, theta=th_out, theta_dot=thd, tip=tip, tip_velocity=vel, tension=tension, slack=slack,
                       coarse=G, coarse_min_eigenvalue=lamG, info=info)


def _dirs(direction: np.ndarray | None, rows) -> np.ndarray | None:
    return None if direction is None else direction[rows]


def _check(pm: PlantModel, st, rows: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Stability of solved poses from their statics ``st`` (with Hessian): raises :class:`Buckling`;
    returns the smallest eigenvalues."""
    lam = np.linalg.eigvalsh(symmetric_part(st.hessian) if pm.mu > 0 else st.hessian)
    z = np.zeros(rows.size)
    eqm.require_stable(eqm.Equilibrium(theta=np.zeros((rows.size, pm.dof)), tension=st.tension, force=st.force,
                                       min_eigenvalue=lam[:, 0], max_eigenvalue=lam[:, -1], iterations=z,
                                       slack=~st.taut, excursion=z), samples=rows, times=t[rows])
    return lam[:, 0]


def _coarse_equilibria(pm: PlantModel, kn, robot: Robot, t, delta, delta_rate, direction, G, start,
                       sequential_spacing: float) -> tuple[np.ndarray, dict[str, Any]]:
    """Step 1: the equilibria (G, 2n) of the coarse samples G (a spine in sequence, the rest batched)."""
    spine = [0]
    for j in range(1, G.size):
        if t[G[j]] - t[G[spine[-1]]] >= sequential_spacing - 1e-12 or j == G.size - 1:
            spine.append(j)
    spine = np.array(spine)
    S = G[spine]
    # predictor: the rigid model's motion between two solves, added to the last equilibrium
    straight = CableModel.of(robot.geometry, robot.cables).straight_lengths
    # only a predictor here: lengths no rigid pose fits (a section paid out on every cable) are the
    # elastic plant's to judge (slack, buckling), not a refusal of the rigid inverse
    rigidG, rigid_rateG = _rigid_motion(robot, straight + delta[G], delta_rate[G], max_residual=np.inf)
    first = rigidG[0] if start is None else np.asarray(start, dtype=float)
    thS, iters = _continuation(pm, kn, S, delta, direction, t, rigidG[spine], first, None)
    # the rest batched: the rigid pose plus the spine's deviation from it (cubic Hermite in time);
    # a solve that lands off the branch of its neighbours is redone in sequence
    stS = _hessian_statics(pm, kn, thS, delta[S], _dirs(direction, S), delta_rate[S])
    devS = thS - rigidG[spine]
    dev_rateS = equilibrium_rates(stS, pm, delta_rate[S]) - rigid_rateG[spine]
    thG = np.empty((G.size, pm.dof))
    thG[spine] = thS
    rest = np.setdiff1d(np.arange(G.size), spine)
    if rest.size:
        rows = G[rest]
        k = np.clip(np.searchsorted(S, rows, side="right") - 1, 0, max(S.size - 2, 0))
        k1 = np.minimum(k + 1, S.size - 1)
        dev, _v = _hermite(t[rows], t[S[k]], t[S[k1]], devS[k], devS[k1], dev_rateS[k], dev_rateS[k1])
        try:
            eq = _solve(pm, kn, delta[rows], rigidG[rest] + dev, _dirs(direction, rows))
        except EquilibriumError as exc:
            i = int(rows[exc.sample or 0])
            raise EquilibriumError(f"{exc} at sample {i} (t = {t[i]:.3f} s)", sample=i) from None
        eqm.require_stable(eq, samples=rows, times=t[rows])
        thG[rest] = eq.theta
        iters += int(eq.iterations.sum())
        iters += _follow_branch(pm, kn, G, thG, rigidG, delta, direction, t)
    return thG, {"coarse_samples": int(G.size), "sequential_samples": int(S.size), "coarse_newton_iterations": int(iters)}


def _own_rates(pm: PlantModel, kn, th, thd, t, delta, delta_rate, direction, rows_all: np.ndarray) -> None:
    """θ̇ from each sample's own Hessian (implicit function theorem) and its stability check, in place."""
    for a in range(0, rows_all.size, CHUNK):
        rows = rows_all[a:a + CHUNK]
        st = _hessian_statics(pm, kn, th[rows], delta[rows], _dirs(direction, rows), delta_rate[rows])
        thd[rows] = equilibrium_rates(st, pm, delta_rate[rows])
        _check(pm, st, rows, t)


def _every_sample(pm: PlantModel, kn, t, delta, delta_rate, direction, G, thG, chord_tolerance: float):
    """Step 2: every sample from the coarse equilibria (Hermite start, chord Newton, fallbacks,
    continuity, stability). Returns θ, θ̇, tension, slack, the coarse samples' least eigenvalues
    and figures."""
    M = t.shape[0]
    stG = _hessian_statics(pm, kn, thG, delta[G], _dirs(direction, G), delta_rate[G])
    lamG = _check(pm, stG, G, t)
    rateG = equilibrium_rates(stG, pm, delta_rate[G])
    HinvG = np.linalg.inv(stG.hessian)
    slackG = ~stG.taut
    seg = np.clip(np.searchsorted(G, np.arange(M), side="right") - 1, 0, max(G.size - 2, 0))
    nxt = np.minimum(seg + 1, G.size - 1)
    th, thd = _hermite(t, t[G[seg]], t[G[nxt]], thG[seg], thG[nxt], rateG[seg], rateG[nxt])
    th[G] = thG
    thd[G] = rateG
    span = t[G[nxt]] - t[G[seg]]
    wgt = np.where(span > 0, (t - t[G[seg]]) / np.where(span > 0, span, 1.0), 0.0)
    tension = np.empty(delta.shape)
    tension[G] = stG.tension
    slack = np.empty(delta.shape, dtype=bool)
    slack[G] = slackG
    todo = np.setdiff1d(np.arange(M), G)
    chord_evals = 0
    fallback: list[np.ndarray] = []
    if kn is not None:
        chord_evals, fallback = _chord_compiled(pm, kn, th, thd, tension, slack, todo, delta, delta_rate, direction,
                                                HinvG, seg, nxt, wgt, chord_tolerance)
    for a in range(0, todo.size if kn is None else 0, CHUNK):
        rows = todo[a:a + CHUNK]
        for _k in range(CHORD_ITERATIONS):
            st = statics(pm, th[rows], delta[rows], direction=_dirs(direction, rows), hessian=False,
                         rate=delta_rate[rows], energy=False)
            chord_evals += rows.size
            tension[rows] = st.tension
            slack[rows] = ~st.taut
            w = wgt[rows, None, None]  # H⁻¹ interpolated linearly in time between the coarse neighbours
            Hi = (1.0 - w) * HinvG[seg[rows]] + w * HinvG[nxt[rows]]
            thd[rows] = np.einsum("mij,mj->mi", Hi, st.response)
            step = -np.einsum("mij,mj->mi", Hi, st.force)
            small = np.max(np.abs(step), axis=1) <= chord_tolerance
            th[rows] += step
            rows = rows[~small]
            if rows.size == 0:
                break
        if rows.size:
            fallback.append(rows)
    own = np.zeros(0, dtype=np.int64)
    if fallback:
        own = np.concatenate(fallback)
        eq = _solve(pm, kn, delta[own], th[own], _dirs(direction, own))
        eqm.require_stable(eq, samples=own, times=t[own])
        th[own], tension[own], slack[own] = eq.theta, eq.tension, eq.slack
    # own Hessian (stability check and rate) where the slack set differs from a coarse neighbour's
    # (before the continuity check, which compares each step with the rates)
    changed = np.nonzero(np.any(slack != slackG[seg], axis=1) | np.any(slack != slackG[nxt], axis=1))[0]
    changed = np.union1d(changed, own)
    _own_rates(pm, kn, th, thd, t, delta, delta_rate, direction, changed)
    # continuity in time: a sample off its neighbours' branch is redone by continuation
    repaired = _repair_jumps(pm, kn, th, thd, tension, slack, t, delta, direction)
    _own_rates(pm, kn, th, thd, t, delta, delta_rate, direction, repaired)
    changed = np.union1d(changed, repaired)
    return th, thd, tension, slack, lamG, {"chord_evaluations": int(chord_evals), "fallback_samples": int(own.size),
                                           "slack_change_checks": int(changed.size), "repaired_samples": int(repaired.size)}


def _chord_compiled(pm: PlantModel, kn: _Compiled, th, thd, tension, slack, todo, delta, delta_rate, direction, HinvG,
                    seg, nxt, wgt, chord_tolerance: float) -> tuple[int, list[np.ndarray]]:
    """The chord-Newton loop of :func:`_every_sample` in the compiled kernel (arrays updated in place);
    returns the evaluations and the samples left to the full Newton method."""
    from snakecli.core.kernels.plant import c64

    M, m = delta.shape
    dirs = np.zeros((M, m)) if direction is None else c64(direction)
    out = np.empty(todo.size, dtype=np.int64)
    evals, nf = kn.fn["chord"](kn.model, th, thd, tension, slack, c64(todo, np.int64), c64(delta), c64(delta_rate),
                               dirs, c64(HinvG), c64(seg, np.int64), c64(nxt, np.int64), c64(wgt),
                               float(chord_tolerance), CHORD_ITERATIONS, out)
    return int(evals), ([out[:nf]] if nf else [])


def summarize_plant(motion: PlantMotion, rigid_tip: np.ndarray | None = None) -> dict[str, Any]:
    """Report figures of a plant run, JSON-serialisable (units in the key names).

    peak/min tension over every cable and sample (with the sample and cable of each), slack
    events (taut → slack transitions of a cable), samples with any slack cable, the least stability
    eigenvalue, and — with ``rigid_tip`` (M, 3) — the tip's deviation from the rigid model.
    """
    out: dict[str, Any] = {"plant_model": motion.info.get("model", "")}
    if motion.tension is not None:
        T = motion.tension
        i_max = np.unravel_index(int(np.argmax(T)), T.shape)
        i_min = np.unravel_index(int(np.argmin(T)), T.shape)
        s = motion.slack
        events = int(np.count_nonzero(s[1:] & ~s[:-1]) + np.count_nonzero(s[0]))
        out.update({
            "peak_tension_n": float(T[i_max]), "peak_tension_sample": int(i_max[0]), "peak_tension_cable": int(i_max[1]) + 1,
            "min_tension_n": float(T[i_min]), "min_tension_sample": int(i_min[0]), "min_tension_cable": int(i_min[1]) + 1,
            "slack_events": events, "slack_samples": int(np.count_nonzero(np.any(s, axis=1))),
            "slack_cables": [int(c) + 1 for c in np.nonzero(np.any(s, axis=0))[0]],
            "min_stability_eigenvalue_n_mm_rad2": float(motion.coarse_min_eigenvalue.min()) if motion.coarse_min_eigenvalue.size else None,
        })
    if rigid_tip is not None:
        d = np.linalg.norm(motion.tip - np.asarray(rigid_tip, dtype=float), axis=1)
        out.update({"tip_deviation_from_rigid_max_mm": float(d.max()),
                    "tip_deviation_from_rigid_rms_mm": float(np.sqrt(np.mean(d * d))),
                    "tip_deviation_from_rigid_mean_mm": float(d.mean())})
    out.update({k: v for k, v in motion.info.items() if k != "model"})
    return out


def simulate_plant(plan, robot: Robot, plant: Plant, *, rate: float = 1e-3, quantise: bool = True,
                   coarse_spacing: float = 0.05, compiled: bool | None = None) -> PlantMotion:
    """Play a plan's motor records as the drives do (:func:`snakecli.core.pvt.pvt_playback`)
    and run the plant on them: :func:`plant_motion` with the records as the coarse grid (thinned to
    at least ``coarse_spacing`` s apart). ``plan``: a :class:`~snakecli.core.plan.Plan`."""
    from snakecli.core.pvt import pvt_playback

    act = robot.actuation
    seg_ms = np.asarray(plan.segment_ms, dtype=np.int64)
    t_rec = np.concatenate([[0.0], np.cumsum(seg_ms[:-1]) / 1000.0])
    pb = pvt_playback(t_rec, plan.motor_position, plan.motor_velocity, act.counts_per_turn, rate=rate, quantise=quantise)
    delta = cable_displacements(pb.position, act)
    rate_mm = cable_displacements(pb.velocity, act)
    rec = np.searchsorted(pb.t, t_rec - 1e-9)
    keep = [int(rec[0])]
    for r in rec[1:]:
        if pb.t[r] - pb.t[keep[-1]] >= coarse_spacing - 1e-12:
            keep.append(int(r))
    return plant_motion(robot, plant, pb.t, delta, rate_mm, coarse=np.array(keep), compiled=compiled)
