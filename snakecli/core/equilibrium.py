"""Quasi-static equilibrium of the elastic plant by a safeguarded Newton method, batched.

For each of M samples (commanded displacement Δ, start θ₀ — the previous sample's pose in a
quasi-static continuation) minimise E(θ) (:mod:`snakecli.core.statics`):

* the step solves H δ = −F with H's eigenvalues floored at their absolute values (a descent
  direction even where H is indefinite), capped at ``max_step`` per joint;
* a backtracking (Armijo) line search on E — on ‖F‖² with friction, where there is no energy —
  unless the step is already small and H positive definite (Newton's quadratic regime);
* convergence: a step shorter than ``step_tolerance`` rad (a stationary point; where H is not
  positive definite that is a saddle, which :func:`require_stable` reports).

The smallest eigenvalue of H at the solution is returned: a non-positive one means the pose is
not held (buckling, :func:`require_stable`); so does a solution far from its start (a snap
through to another, collapsed, equilibrium). Slack cables are counted, never hidden.

``solve(..., compiled=True)`` runs the same algorithm sample by sample in the compiled kernel
:func:`snakecli.core.kernels.plant.newton` (this numpy code is its oracle in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core import kernels
from snakecli.core.plant_model import PlantModel
from snakecli.core.statics import statics, symmetric_part
from snakecli.errors import Buckling, EquilibriumError

#: Newton stops when the full step is shorter than this in every joint, rad.
STEP_TOLERANCE = 1e-11
#: Iteration cap of one solve.
MAX_ITERATIONS = 60
#: Largest step per joint and iteration, rad (the trust region).
MAX_STEP = 0.05
#: Steps shorter than this (rad) with H positive definite skip the line search.
QUADRATIC_REGIME = 1e-3
#: H counts as positive definite when its smallest eigenvalue exceeds this × its largest.
STABILITY_RTOL = 1e-9
#: A solution farther than this from its start (rad, any joint) snapped through.
MAX_EXCURSION = 0.25
#: Halvings of the line search before the last (tiny) step is taken as it is.
HALVINGS = 30


@dataclass(frozen=True)
class Equilibrium:
    """Solved poses of M samples.

    theta (M, 2n) rad; tension (M, m) N, force (M, 2n) N·mm residual and min_eigenvalue (M,)
    N·mm/rad² (of H's symmetric part) at the last iterate, one step shorter than the tolerance
    before theta; iterations (M,); slack (M, m) bool;
    excursion (M,) rad, the largest joint change from the start.
    """

    theta: np.ndarray
    tension: np.ndarray
    force: np.ndarray
    min_eigenvalue: np.ndarray
    max_eigenvalue: np.ndarray
    iterations: np.ndarray
    slack: np.ndarray
    excursion: np.ndarray


def _merit(pm: PlantModel, st) -> np.ndarray:
    return np.sum(st.force * st.force, axis=1) if pm.mu > 0 else st.energy


def solve(pm: PlantModel, delta: np.ndarray, theta0: np.ndarray, *, direction: np.ndarray | None = None,
          step_tolerance: float = STEP_TOLERANCE, max_iterations: int = MAX_ITERATIONS,
          max_step: float = MAX_STEP, compiled: bool = False, model: tuple | None = None) -> Equilibrium:
    """Equilibria for Δ (M, m) mm from starts θ₀ (M, 2n) rad; ``direction`` (M, m) friction state.

    ``compiled``: each sample in the compiled kernel (``model``: ``kernels.plant.pack(pm)`` if the
    caller has it already); RuntimeError if the kernels are off.

    Raises:
        EquilibriumError: a sample did not converge in ``max_iterations`` (``sample`` = its row).
    """
    if not pm.elastic:
        raise ValueError("the equilibrium needs elastic cables (a finite stiffness)")
    delta = np.atleast_2d(np.asarray(delta, dtype=float))
    theta = np.array(np.atleast_2d(theta0), dtype=float)
    if compiled:
        return _solve_compiled(pm, delta, theta, direction, step_tolerance, max_iterations, max_step, model)
    start = theta.copy()
    M = theta.shape[0]
    dirs = None if direction is None else np.atleast_2d(np.asarray(direction, dtype=float))
    lam_min = np.full(M, np.nan)
    lam_max = np.full(M, np.nan)
    iters = np.zeros(M, dtype=np.int64)
    tension = np.empty(delta.shape)
    force = np.empty(theta.shape)
    taut = np.empty(delta.shape, dtype=bool)
    active = np.arange(M)
    friction = pm.mu > 0
    for it in range(max_iterations):
        if active.size == 0:
            break
        d_a = None if dirs is None else dirs[active]
        st = statics(pm, theta[active], delta[active], direction=d_a, hessian=True)
        bad = ~(np.all(np.isfinite(st.hessian), axis=(1, 2)) & np.all(np.isfinite(st.force), axis=1))
        if np.any(bad):
            raise EquilibriumError("the plant's equilibrium diverged (non-finite forces)", sample=int(active[np.argmax(bad)]))
        Hs = symmetric_part(st.hessian) if friction else st.hessian
        lam, V = np.linalg.eigh(Hs)
        top = np.max(np.abs(lam), axis=1)
        lam_min[active], lam_max[active] = lam[:, 0], lam[:, -1]
        pd = lam[:, 0] > STABILITY_RTOL * top
        floor = np.maximum(np.abs(lam), 1e-6 * top[:, None])
        step = -np.einsum("mij,mj->mi", V, np.einsum("mji,mj->mi", V, st.force) / floor)
        if friction and np.any(pd):
            step[pd] = -np.linalg.solve(st.hessian[pd], st.force[pd][:, :, None])[:, :, 0]
        size = np.max(np.abs(step), axis=1)
        iters[active] += 1
        done = size <= step_tolerance  # stationary (a saddle too: require_stable reports it)
        theta[active[done]] += step[done]
        rows = active[done]  # their statics: at the last iterate, one step (≤ the tolerance) before
        tension[rows], force[rows], taut[rows] = st.tension[done], st.force[done], st.taut[done]
        scale = np.minimum(1.0, max_step / np.maximum(size, 1e-300))
        step *= scale[:, None]
        size = size * scale
        go = ~done
        quick = pd & (size <= QUADRATIC_REGIME)
        search = np.nonzero(go)[0]
        if search.size:
            _line_search(pm, theta, delta, dirs, active[search], step[search], _merit(pm, st)[search],
                         np.einsum("mi,mi->m", st.force[search], step[search]),
                         quick=quick[search], taut0=st.taut[search], tiny=step_tolerance)
        active = active[go]
    if active.size:
        raise EquilibriumError(f"the plant's equilibrium did not converge in {max_iterations} Newton iterations",
                               sample=int(active[0]))
    return Equilibrium(theta=theta, tension=tension, force=force, min_eigenvalue=lam_min, max_eigenvalue=lam_max,
                       iterations=iters, slack=~taut,
                       excursion=np.max(np.abs(theta - start), axis=1))


def _solve_compiled(pm: PlantModel, delta: np.ndarray, theta: np.ndarray, direction, step_tolerance: float,
                    max_iterations: int, max_step: float, model: tuple | None) -> Equilibrium:
    fn = kernels.compiled("plant", "newton")
    if fn is None:
        raise RuntimeError(f"the compiled kernels are off: {kernels.status()['reason']}")
    from snakecli.core.kernels.plant import c64, pack

    M, n2 = theta.shape
    m = delta.shape[1]
    delta, start = c64(delta), c64(theta)
    dirs = np.zeros((M, m)) if direction is None else c64(np.broadcast_to(direction, (M, m)))
    out = np.empty((M, n2))
    tension, force = np.empty((M, m)), np.empty((M, n2))
    lam_min, lam_max, excursion = np.empty(M), np.empty(M), np.empty(M)
    iters, status = np.empty(M, dtype=np.int64), np.empty(M, dtype=np.int64)
    taut = np.zeros((M, m), dtype=bool)
    fn(pack(pm) if model is None else model, delta, start, dirs, float(step_tolerance), int(max_iterations),
       float(max_step), QUADRATIC_REGIME, STABILITY_RTOL, HALVINGS, out, tension, force, lam_min, lam_max, iters, taut,
       excursion, status)
    if np.any(status == 2):
        raise EquilibriumError("the plant's equilibrium diverged (non-finite forces)", sample=int(np.argmax(status == 2)))
    if np.any(status != 0):
        raise EquilibriumError(f"the plant's equilibrium did not converge in {max_iterations} Newton iterations",
                               sample=int(np.argmax(status != 0)))
    return Equilibrium(theta=out, tension=tension, force=force, min_eigenvalue=lam_min, max_eigenvalue=lam_max,
                       iterations=iters, slack=~taut, excursion=excursion)


def _line_search(pm: PlantModel, theta: np.ndarray, delta: np.ndarray, dirs: np.ndarray | None, rows: np.ndarray,
                 step: np.ndarray, merit0: np.ndarray, slope: np.ndarray, *, quick: np.ndarray | None = None,
                 taut0: np.ndarray | None = None, tiny: float = STEP_TOLERANCE, halvings: int = HALVINGS) -> None:
    """Backtracking on the merit (energy; ‖F‖² with friction): updates ``theta[rows]`` in place.

    ``quick`` rows (a short step, H positive definite) take the full step whenever it keeps the set
    of taut cables ``taut0``: the energy is quadratic-like there. A step that changes the set (a
    cable going slack or taut: a kink of the piecewise-smooth energy) is backtracked like any other,
    so Newton cannot cycle between the sets. Steps shorter than ``tiny`` rad are accepted."""
    s = np.ones(rows.size)
    pending = np.arange(rows.size)
    for _ in range(halvings):
        trial = theta[rows[pending]] + s[pending, None] * step[pending]
        st = statics(pm, trial, delta[rows[pending]], direction=None if dirs is None else dirs[rows[pending]],
                     hessian=False)
        m = _merit(pm, st)
        same = np.zeros(pending.size, dtype=bool)
        if quick is not None and s[pending[0]] == 1.0:  # only at the full step
            same = quick[pending] & np.all(st.taut == taut0[pending], axis=1)
        if pm.mu > 0:
            ok = m < merit0[pending]
        else:
            ok = m <= merit0[pending] + 1e-4 * s[pending] * slope[pending] + 1e-12 * np.abs(merit0[pending])
        ok |= same | (s[pending] * np.max(np.abs(step[pending]), axis=1) < tiny)
        theta[rows[pending[ok]]] = trial[ok]
        pending = pending[~ok]
        if pending.size == 0:
            return
        s[pending] *= 0.5
    theta[rows[pending]] += s[pending, None] * step[pending]


def require_stable(eq: Equilibrium, *, samples: np.ndarray | None = None, times: np.ndarray | None = None,
                   max_excursion: float = MAX_EXCURSION) -> None:
    """Raise :class:`Buckling` for the first sample whose Hessian is not positive definite, or
    that moved farther than ``max_excursion`` rad from its start (a snap-through).

    ``samples``/``times`` (M,): the index and time of each row in the caller's trial, for the message.
    """
    top = np.maximum(np.abs(eq.max_eigenvalue), 1e-300)
    bad_h = ~(eq.min_eigenvalue > STABILITY_RTOL * top)
    bad_x = eq.excursion > max_excursion
    bad = np.nonzero(bad_h | bad_x)[0]
    if not bad.size:
        return
    j = int(bad[0])
    idx = int(samples[j]) if samples is not None else j
    when = f" (t = {times[j]:.3f} s)" if times is not None else ""
    slack = int(np.count_nonzero(eq.slack[j]))
    if bad_h[j]:
        msg = (f"the plant buckles at sample {idx}{when}: its Hessian's smallest eigenvalue is "
               f"{eq.min_eigenvalue[j]:.4g} N·mm/rad² (not positive; {slack} slack cables) — the pose is not held; "
               f"raise the stiffness or lower the pretension")
    else:
        msg = (f"the plant snaps through at sample {idx}{when}: the equilibrium is {eq.excursion[j]:.3g} rad away from "
               f"the previous pose ({slack} slack cables) — the pose is not held")
    raise Buckling(msg, sample=idx, t=None if times is None else float(times[j]), eigenvalue=float(eq.min_eigenvalue[j]))
