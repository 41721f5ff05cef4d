"""Lower-level inverse kinematics: damped least squares (paper eq. 11) to a tight tolerance.

One DLS step, with the task scaled so both parts are lengths (orientation rows × ℓ mm/rad):

    Δθ = W Jᵀ (J W Jᵀ + λ I₆)⁻¹ e,   e = (ℓ·e_R; e_p)

where e_R is the rotation error (vee of the skew part of R_target R_currentᵀ, zero iff the
orientations agree) and e_p the position error. Iterated from the previous sample's joints until
‖e_p‖ ≤ tol_p and ‖e_R‖ ≤ tol_R (or, after the iteration cap, ‖e_p‖ ≤ the acceptance tolerance,
0.1 µm by default: near singular poses convergence is only linear). Near a singularity the
damping is lowered Levenberg–Marquardt style (see :meth:`DLSSolver.solve`).
Joint limits (Chan & Dubey [34]): the weight of a joint that
moves toward its limit is divided by 1 + |∂H/∂θᵢ| with H = Σ (θmax−θmin)² / (4(θmax−θ)(θ−θmin));
a joint that would pass its limit is clamped and frozen (weight → 0) for the rest of the sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.lib.stride_tricks import as_strided

from snakecli.core.batching import chunks
from snakecli.core import kernels
from snakecli.core.chain import Chain
from snakecli.core.kinematics import velocity_jacobian
from snakecli.core.model import Geometry, IKSettings
from snakecli.errors import Unreachable


@dataclass(frozen=True)
class IKStats:
    """What one solve did: iterations, the final position error (mm) and orientation error (rad)."""

    iterations: int
    position_error: float
    orientation_error: float


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """vee((R_t Rᵀ − R R_tᵀ)/2) = sin φ · μ in the world frame, (3,) rad-ish; 0 iff equal (φ < π)."""
    E = R_target @ R.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def joint_limit_gradient(theta: np.ndarray, limit: float) -> np.ndarray:
    """∂H/∂θ of Chan & Dubey's performance criterion for symmetric limits ±``limit``."""
    lo, hi = -limit, limit
    num = (hi - lo) ** 2 * (2.0 * theta - hi - lo)
    den = 4.0 * (hi - theta) ** 2 * (theta - lo) ** 2
    return num / np.maximum(den, 1e-300)


class DLSSolver:
    """Damped-least-squares IK on one :class:`Chain`, holding position and orientation.

    The hot loop of :meth:`solve` uses the scale identity
    S(J W Jᵀ)S + λI = S(J W Jᵀ + λS⁻²)S with S = diag(ℓ, ℓ, ℓ, 1, 1, 1), so that
    Δθ = W Jᵀ S (S J W Jᵀ S + λI)⁻¹ S e = W Jᵀ (J W Jᵀ + D)⁻¹ e,  D = diag(λ/ℓ², λ/ℓ², λ/ℓ², λ, λ, λ):
    the same step as eq. (11) on the scaled task, with no scaling in the loop. Per iteration
    (forward kinematics and Jacobian aside): the error e as one ``dgemv`` on the chain's tip block
    (e is affine in it, see :meth:`error`) and two ``ddot``; A = (J√W)(J√W)ᵀ + D by one ``dsyrk``
    onto the preset damping; the SPD solve by ``dposv`` in place; θ += (J W)ᵀ y by one ``dgemv``
    with β = 1; the joint-limit test by ``idamax`` (BLAS/LAPACK from ``scipy.linalg``; why these
    calls and what they cost: the notes of ``tests/benchmarks/bench_plan.py``).
    """

    def __init__(self, geometry: Geometry, settings: IKSettings, *, limit: float | None = None,
                 compiled: bool | None = None):
        """``compiled``: run each solve in the compiled kernel (:mod:`snakecli.core.kernels.dls`);
        None: when numba is there (False: always the numpy loop, the kernel's oracle)."""
        self.geometry = geometry
        self._chain: Chain | None = None
        self.settings = settings
        self.limit = geometry.joint_limit if limit is None else limit
        n2 = geometry.dof
        self.base_w = np.asarray(settings.weights if settings.weights else np.ones(n2), dtype=float)
        self._scale = np.array([settings.orientation_scale] * 3 + [1.0] * 3)
        self._lam = settings.damping * np.eye(6)
        #: damping of the velocity-level inverse: small, so that θ̇ is the derivative of the joint
        #: path the position solves produce even where σ² ~ λ (leaving the straight pose)
        self._lam_v = settings.velocity_damping * np.eye(6)
        self._prev_grad = np.zeros(n2)
        #: the joint weights W (2n,) of the last :meth:`solve` (for the velocity-level inverse)
        self.last_weights = self.base_w.copy()
        #: D = λ S⁻²: the damping of the unscaled 6×6 system
        self._damp = settings.damping / self._scale**2
        self._K = None  # the numpy loop's buffers, made on first use (_setup_numpy)
        # -- the compiled solve (see snakecli.core.kernels.dls for the layout of io and ws) ------
        self._kernel = kernels.compiled("dls", "solve") if compiled is not False else None
        if compiled and self._kernel is None:
            raise RuntimeError(f"the compiled kernels are off: {kernels.status()['reason']}")
        if self._kernel is not None:
            from snakecli.core.kernels import dls

            cfg = {"limit": self.limit, "position_tolerance_sq": settings.position_tolerance ** 2,
                   "orientation_tolerance_sq": settings.orientation_tolerance ** 2,
                   "orientation_scale_sq": settings.orientation_scale ** 2, "damping": settings.damping,
                   "max_iterations": float(settings.max_iterations)}
            self._ws = dls.workspace(geometry.sections, geometry.base_to_first_joint, geometry.pitch,
                                     geometry.tool_offset, cfg, self.base_w)
            self._io = np.zeros(dls.io_size(geometry.sections))
            tail = self._ws.shape[0] - (6 + 4 * n2)
            self._ws_grad = self._ws[tail + 6 + n2:tail + 6 + 2 * n2]  # the previous gradient, carried over
            self._io_target = self._io[n2:n2 + 12]
            self._io_stats = self._io[n2 + 12:n2 + 16]
            self._io_frozen = self._io[n2 + 16:2 * n2 + 16]
            self._io_weights = self._io[2 * n2 + 16:]

    @property
    def chain(self) -> Chain:
        """The numpy engine of one configuration (the numpy loop's, and for diagnostics)."""
        if self._chain is None:
            self._chain = Chain(self.geometry)
        return self._chain

    def _setup_numpy(self) -> None:
        """The buffers of the numpy loop and its BLAS/LAPACK calls (SciPy's, by
        :func:`snakecli.core.rawlapack.routines`, only when the compiled kernel does not run the solves)."""
        if self._K is not None:
            return
        from snakecli.core.rawlapack import routines

        ddot, dgemv, dsyrk, idamax, dposv = routines("ddot", "dgemv", "dsyrk", "idamax", "dposv")

        self._blas = (ddot, dsyrk, dgemv, idamax, dposv)
        n2 = self.base_w.shape[0]
        #: The error e (6,) = (rotation error; position error) is affine in the chain's tip block
        #: (``Chain.tip_block``, holding R and the tip position): e = K·tip_block + (0; p_target),
        #: since vee((R_t Rᵀ − R R_tᵀ)/2) = ½ Σⱼ R[:, j] × R_t[:, j] is linear in R for a fixed
        #: R_t. K (6, len(tip_block)), Fortran order for dgemv, is filled once per solve: rows 3:6
        #: pick −tip (constant), rows 0:3 get ½ ε_cia R_t[a, j] at the entry of R[i, j].
        chain = self.chain
        nb, ns, rows = chain.tip_block.shape[0], chain.tip_block_stride, chain.tip_block_rows
        self._K = np.zeros((6, nb), order="F")
        for i in range(3):
            self._K[3 + i, rows["position"] + i * ns] = -1.0
        #: view K_rot[c, i, r] = K[c, r + i·ns] (r: every row of the tip block)
        nrow = nb - 2 * ns
        self._K_rot = as_strided(self._K, shape=(3, 3, nrow), strides=(8, ns * 6 * 8, 6 * 8))
        assert np.shares_memory(self._K_rot, self._K)
        #: vec(R_target) → K_rot in one dot per solve (see :func:`_rotation_error_map`)
        self._rot_err = _rotation_error_map([rows[a] for a in "xyz"], nrow)
        #: (0; p_target): the constant of e (β = 1 operand of dgemv, not overwritten)
        self._e0 = np.zeros(6)
        #: the last accepted iterate (undone to when a step overshoots)
        self._theta_prev = np.empty(n2)
        #: J √W (6, 2n), Fortran order: the operand of dsyrk (√W per solve, below)
        self._Jsw = np.empty((6, n2), order="F")
        #: √W (2n,) of the current solve (recomputed when a joint is frozen)
        self._sqrt_w = np.empty(n2)
        #: D·(damping factor) as a 6×6 (diagonal; dsyrk reads its lower triangle as C, β = 1, and
        #: returns a fresh A = J W Jᵀ + D, so this preset survives the in-place Cholesky); Fortran
        #: order, and its diagonal view to rescale when the factor changes
        self._Dk = np.zeros((6, 6), order="F")
        self._Dk_diag = as_strided(self._Dk.reshape(-1, order="F"), shape=(6,), strides=(7 * 8,))
        #: J W = (J √W) √W (6, 2n), Fortran order: the operand of the step's dgemv
        self._JW = np.empty((6, n2), order="F")
        assert np.shares_memory(self._Dk_diag, self._Dk)

    # -- one step -----------------------------------------------------------------------------
    def step(self, theta: np.ndarray, e: np.ndarray, J: np.ndarray, w: np.ndarray, damping: float = 1.0) -> np.ndarray:
        """Δθ = W Jᵀ (J W Jᵀ + damping·λI)⁻¹ e for scaled J (6, 2n) and e (6,)."""
        JW = J * w
        A = JW @ J.T
        A += self._lam * damping
        return JW.T @ np.linalg.solve(A, e)

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """Chan–Dubey weights: joints moving toward their limits get smaller weights."""
        # |∂H/∂θ| = 2L²|θ| / (L² − θ²)² for limits ±L: joint_limit_gradient's value, in place
        L2 = self.limit * self.limit
        d = np.multiply(theta, theta)
        np.subtract(L2, d, out=d)
        np.multiply(d, d, out=d)
        np.maximum(d, 2.5e-301, out=d)  # = max(4d², 1e-300) / 4, as in joint_limit_gradient
        g = np.abs(theta)
        np.multiply(g, 2.0 * L2, out=g)
        np.divide(g, d, out=g)
        toward = g >= self._prev_grad
        self._prev_grad = g
        # base_w / (1 + g) where moving toward a limit, base_w elsewhere
        np.multiply(g, toward, out=d)
        np.add(d, 1.0, out=d)
        return np.divide(self.base_w, d, out=d)

    def reset(self, theta: np.ndarray) -> None:
        self._prev_grad = np.abs(joint_limit_gradient(theta, self.limit))
        if self._kernel is not None:
            self._ws_grad[:] = self._prev_grad

    @property
    def is_compiled(self) -> bool:
        """Whether solves run in the compiled kernel."""
        return self._kernel is not None

    def _aim(self, p_target: np.ndarray, R_target: np.ndarray) -> None:
        """Fill the affine error map e = K·tip_block + (0; p_target) for this target (see __init__)."""
        R_t = np.asarray(R_target, dtype=float).reshape(9)
        np.copyto(self._K_rot, np.dot(R_t, self._rot_err).reshape(self._K_rot.shape))
        self._e0[3:] = p_target

    def error(self, theta: np.ndarray, p_target: np.ndarray, R_target: np.ndarray) -> np.ndarray:
        """The task error e = (rotation error (3,) rad; p_target − p (3,) mm) at θ, computed as the
        solve loop computes it: one ``dgemv`` of the affine map on the chain's tip block."""
        self._setup_numpy()
        self._aim(p_target, R_target)
        self.chain.update_fk(np.asarray(theta, dtype=float))
        return self._blas[2](1.0, self._K, self.chain.tip_block, 1.0, self._e0)

    # -- a whole solve ----------------------------------------------------------------------
    def solve(self, theta0: np.ndarray, p_target: np.ndarray, R_target: np.ndarray,
              *, what: str | Callable[[], str] = "") -> tuple[np.ndarray, IKStats]:
        """Joints reaching (p_target mm, R_target) from ``theta0``. Raises :class:`Unreachable`.

        ``what`` names the target in the error message; a callable is only called on failure
        (so callers in a loop need not format a description per sample).
        """
        if self._kernel is not None:
            theta, it, ep2, er2, done, frozen = self._solve_compiled(theta0, p_target, R_target)
        else:
            theta, it, ep2, er2, done, frozen = self._solve_numpy(theta0, p_target, R_target)
        if done:
            return theta, IKStats(it, math.sqrt(ep2), math.sqrt(er2))
        return self._not_converged(theta, ep2, er2, frozen, what)

    def _solve_compiled(self, theta0, p_target, R_target):
        """The kernel's solve (same algorithm as :meth:`_solve_numpy`): θ, iterations, ‖e_p‖², ‖e_R‖²,
        converged, frozen joints (or None)."""
        io = self._io
        n2 = self.base_w.shape[0]
        io[:n2] = theta0
        tgt = self._io_target
        tgt[:3] = p_target
        tgt[3:] = np.reshape(R_target, 9)
        any_frozen = self._kernel(io, self._ws)
        self.last_weights = self._io_weights.copy()
        st = self._io_stats
        frozen = self._io_frozen > 0.5 if any_frozen else None
        return io[:n2].copy(), int(st[0]), float(st[1]), float(st[2]), st[3] > 0.5, frozen

    def _solve_numpy(self, theta0, p_target, R_target):
        """The numpy loop (BLAS/LAPACK calls): the compiled kernel's oracle and the fallback without numba."""
        self._setup_numpy()
        s = self.settings
        theta = np.array(theta0, dtype=float)
        w = self.weights(theta)
        self.last_weights = w
        frozen = None
        lim = self.limit
        tp2 = s.position_tolerance ** 2
        tr2 = s.orientation_tolerance ** 2
        # per-solve constants and locals of the hot loop
        chain = self.chain
        update, update_jac, J = chain.update_fk, chain.update_jac, chain.J
        # e = K·tip_block + e0 for this target (see __init__)
        self._aim(p_target, R_target)
        K, e0, block = self._K, self._e0, chain.tip_block
        Jsw, sw, JW, Dk, Dk_diag = self._Jsw, self._sqrt_w, self._JW, self._Dk, self._Dk_diag
        np.sqrt(w, out=sw)
        np.copyto(Dk_diag, self._damp)
        ell2 = s.orientation_scale ** 2
        theta_prev = self._theta_prev
        theta_prev[:] = theta
        # Damping schedule: the profile's λ (eq. 11) while the error shrinks fast. Near a
        # singularity (σ² ≪ λ in some direction, e.g. leaving the straight pose with an axial
        # component) DLS only creeps, so the damping factor is lowered Levenberg–Marquardt
        # style; a step that raises the scaled error ‖e‖² is undone and damped more.
        factor, prev_cost = 1.0, math.inf
        multiply, copyto, damp0, max_it = np.multiply, np.copyto, self._damp, s.max_iterations
        ddot, dsyrk, dgemv, idamax, dposv = self._blas

        ep2 = er2 = np.inf
        for it in range(max_it + 1):
            # the residual at θ: forward kinematics, e = K·tip_block + e0 (a fresh (6,)), and the
            # squared norms of its position part e[3:6] and rotation part e[0:3]
            update(theta)
            e = dgemv(1.0, K, block, 1.0, e0)
            ep2, er2 = ddot(e, e, 3, 3, 1, 3), ddot(e, e, 3)
            if ep2 <= tp2 and er2 <= tr2:
                return theta, it, ep2, er2, True, frozen
            if it == max_it:
                break
            cost = ep2 + ell2 * er2
            if cost > prev_cost:  # overshoot: back to the last iterate, damp more
                copyto(theta, theta_prev)
                factor = min(factor * 10.0, 1e6)
                multiply(damp0, factor, Dk_diag)
                update(theta)  # the residual again, as above
                e = dgemv(1.0, K, block, 1.0, e0)
                ep2, er2 = ddot(e, e, 3, 3, 1, 3), ddot(e, e, 3)
            else:
                if cost > 0.25 * prev_cost and factor > 1e-15:  # slow progress: damp less
                    factor *= 1e-3
                    multiply(damp0, factor, Dk_diag)
                prev_cost = cost
                copyto(theta_prev, theta)
            update_jac()  # J's ṗ rows: only needed (and only computed) when a step is taken
            # the step Δθ = W Jᵀ (J W Jᵀ + D)⁻¹ e = (J W)ᵀ y (f2py arguments positional)
            multiply(J, sw, Jsw)                     # J√W (the strided J → a Fortran buffer)
            A = dsyrk(1.0, Jsw, 1.0, Dk, 0, 1)       # β=1, C=Dk, trans=0, lower=1: fresh A = J W Jᵀ + D
            dposv(A, e, 1, 1, 1)                     # lower, overwrite A and e: e ← y = A⁻¹ e
            multiply(Jsw, sw, JW)                    # J W (contiguous operands: the fast ufunc path)
            dgemv(1.0, JW, e, 1.0, theta, 0, 1, 0, 1, 1, 1)  # β=1, trans=1, overwrite_y: θ += (J W)ᵀ y
            if abs(theta[idamax(theta)]) > lim:  # some joint passed its limit: clamp and freeze it
                over = np.abs(theta) > lim
                np.clip(theta, -lim, lim, out=theta)
                frozen = over if frozen is None else (frozen | over)
                w = np.where(frozen, 1e-9 * self.base_w, w)
                np.sqrt(w, out=sw)
                self.last_weights = w
        return theta, s.max_iterations, ep2, er2, False, frozen

    # -- a whole trajectory ------------------------------------------------------------------
    def track(self, theta0: np.ndarray, targets: np.ndarray, rotations: np.ndarray, *, extrapolation: float,
              what: Callable[[int], str], progress: Callable[[int, int], None] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Solve sample k of ``targets`` (N, 3) mm / ``rotations`` (N, 3, 3) from θₖ₋₁ + c·(θₖ₋₁ − θₖ₋₂)
        (c = ``extrapolation``, clamped to the limits; from ``theta0`` for k < 2), as many
        :meth:`solve` calls do, with the same numbers. Returns θ (N, 2n), the weights W each solve
        used (N, 2n), the position residuals (N,) mm and the iterations (N,). Raises
        :class:`Unreachable` with ``sample`` = k and the message of ``what(k)``.

        On the numpy path the per-solve set-up of :meth:`solve` is done once for the whole
        trajectory (operands bound to locals, buffers reused): ~10 µs a sample less, a tenth of it."""
        N = targets.shape[0]
        n2 = self.base_w.shape[0]
        thetas = np.empty((N, n2))
        weights = np.empty((N, n2))
        residual = np.empty(N)
        iters = np.empty(N, dtype=np.int64)
        every = max(1, N // 100)
        if self._kernel is not None:
            self._track_each(theta0, targets, rotations, extrapolation, what, progress, every,
                             thetas, weights, residual, iters)
        else:
            self._track_numpy(theta0, targets, rotations, extrapolation, what, progress, every,
                              thetas, weights, residual, iters)
        return thetas, weights, residual, iters

    def _track_each(self, theta0, targets, rotations, c, what, progress, every, thetas, weights, residual, iters):
        """:meth:`track` by one :meth:`solve` a sample (the compiled kernel's path)."""
        N = targets.shape[0]
        lim = self.limit
        theta = np.array(theta0, dtype=float)
        guess = np.empty_like(theta)
        for k in range(N):
            if k >= 2:
                np.subtract(theta, thetas[k - 2], out=guess)
                np.multiply(guess, c, out=guess)
                np.add(guess, theta, out=guess)
                np.clip(guess, -lim, lim, out=guess)
                start = guess
            else:
                start = theta
            try:
                theta, st = self.solve(start, targets[k], rotations[k], what=lambda k=k: what(k))
            except Unreachable as exc:
                exc.sample = k
                raise
            thetas[k] = theta
            weights[k] = self.last_weights
            residual[k] = st.position_error
            iters[k] = st.iterations
            if progress is not None and (k % every == 0 or k == N - 1):
                progress(k + 1, N)

    def _track_numpy(self, theta0, targets, rotations, c, what, progress, every, thetas, weights, residual, iters):
        """:meth:`track` on the numpy loop: the arithmetic of :meth:`weights`, :meth:`_aim` and
        :meth:`_solve_numpy`, call for call, with the set-up hoisted out of the samples."""
        self._setup_numpy()
        s = self.settings
        N = targets.shape[0]
        n2 = self.base_w.shape[0]
        lim = self.limit
        tp2 = s.position_tolerance ** 2
        tr2 = s.orientation_tolerance ** 2
        ell2 = s.orientation_scale ** 2
        max_it = s.max_iterations
        chain = self.chain
        update, update_jac, J = chain.update_fk, chain.update_jac, chain.J
        K, e0, block = self._K, self._e0, chain.tip_block
        e0_p = e0[3:]
        K_rot, rot_err = self._K_rot, self._rot_err
        K_rot_shape = K_rot.shape
        Jsw, sw, JW, Dk, Dk_diag = self._Jsw, self._sqrt_w, self._JW, self._Dk, self._Dk_diag
        damp0, base_w = self._damp, self.base_w
        theta_prev = self._theta_prev
        ddot, dsyrk, dgemv, idamax, dposv = self._blas
        multiply, copyto, add, subtract, divide = np.multiply, np.copyto, np.add, np.subtract, np.divide
        maximum, minimum, absolute, sqrt, greater_equal, dot = (np.maximum, np.minimum, np.absolute, np.sqrt,
                                                                 np.greater_equal, np.dot)
        inf = math.inf
        rot9 = np.asarray(rotations, dtype=float).reshape(N, 9)
        tgt = np.asarray(targets, dtype=float)
        L2 = lim * lim
        L2x2 = 2.0 * L2
        prev_grad = self._prev_grad
        theta = np.array(theta0, dtype=float)
        guess = np.empty(n2)
        for k in range(N):
            if k >= 2:  # θₖ₋₁ + c·(θₖ₋₁ − θₖ₋₂), clamped (np.clip is max then min)
                subtract(theta, thetas[k - 2], guess)
                multiply(guess, c, guess)
                add(guess, theta, guess)
                maximum(guess, -lim, out=guess)
                minimum(guess, lim, out=guess)
                theta = guess.copy()
            else:
                theta = theta.copy()
            # the Chan–Dubey weights (:meth:`weights`)
            d = multiply(theta, theta)
            subtract(L2, d, d)
            multiply(d, d, d)
            maximum(d, 2.5e-301, out=d)
            g = absolute(theta)
            multiply(g, L2x2, g)
            divide(g, d, g)
            toward = greater_equal(g, prev_grad)
            prev_grad = g
            multiply(g, toward, d)
            add(d, 1.0, d)
            w = divide(base_w, d, d)
            frozen = None
            # the target (:meth:`_aim`)
            copyto(K_rot, dot(rot9[k], rot_err).reshape(K_rot_shape))
            copyto(e0_p, tgt[k])
            # the solve (:meth:`_solve_numpy`)
            sqrt(w, sw)
            copyto(Dk_diag, damp0)
            copyto(theta_prev, theta)
            factor, prev_cost = 1.0, inf
            done = False
            for it in range(max_it + 1):
                update(theta)
                e = dgemv(1.0, K, block, 1.0, e0)
                ep2, er2 = ddot(e, e, 3, 3, 1, 3), ddot(e, e, 3)
                if ep2 <= tp2 and er2 <= tr2:
                    done = True
                    break
                if it == max_it:
                    break
                cost = ep2 + ell2 * er2
                if cost > prev_cost:
                    copyto(theta, theta_prev)
                    factor = min(factor * 10.0, 1e6)
                    multiply(damp0, factor, Dk_diag)
                    update(theta)
                    e = dgemv(1.0, K, block, 1.0, e0)
                    ep2, er2 = ddot(e, e, 3, 3, 1, 3), ddot(e, e, 3)
                else:
                    if cost > 0.25 * prev_cost and factor > 1e-15:
                        factor *= 1e-3
                        multiply(damp0, factor, Dk_diag)
                    prev_cost = cost
                    copyto(theta_prev, theta)
                update_jac()
                multiply(J, sw, Jsw)
                A = dsyrk(1.0, Jsw, 1.0, Dk, 0, 1)
                dposv(A, e, 1, 1, 1)
                multiply(Jsw, sw, JW)
                dgemv(1.0, JW, e, 1.0, theta, 0, 1, 0, 1, 1, 1)
                if abs(theta[idamax(theta)]) > lim:
                    over = np.abs(theta) > lim
                    np.clip(theta, -lim, lim, out=theta)
                    frozen = over if frozen is None else (frozen | over)
                    w = np.where(frozen, 1e-9 * base_w, w)
                    sqrt(w, sw)
            if done:
                residual[k] = math.sqrt(ep2)
                iters[k] = it
            else:
                self._prev_grad = prev_grad
                try:
                    theta, st = self._not_converged(theta, ep2, er2, frozen, lambda k=k: what(k))
                except Unreachable as exc:
                    exc.sample = k
                    raise
                residual[k] = st.position_error
                iters[k] = st.iterations
            thetas[k] = theta
            weights[k] = w
            if progress is not None and (k % every == 0 or k == N - 1):
                progress(k + 1, N)
        self._prev_grad = prev_grad
        self.last_weights = w.copy() if N else self.last_weights

    def _not_converged(self, theta, ep2, er2, frozen, what):
        """After max_iterations: accept a residual up to accept_tolerance, else say why not."""
        s = self.settings
        ep = math.sqrt(ep2)
        er = math.sqrt(er2)
        # Not at the target tolerance after max_iterations: near singular poses convergence is
        # only linear; accept a residual up to accept_tolerance (≪ 1 µm), else say why not.
        if ep <= s.accept_tolerance and er <= max(s.orientation_tolerance, s.accept_tolerance / s.orientation_scale):
            return theta, IKStats(s.max_iterations, ep, er)
        if callable(what):
            what = what()
        R, p, J = self.chain.fk_jac(theta)
        sv = np.linalg.svd(J * self._scale[:, None], compute_uv=False)
        if frozen is not None and frozen.any():
            k = int(np.argmax(frozen))
            reason = "joint limit"
            detail = f"joint {k + 1} ({'alpha' if k % 2 == 0 else 'beta'}{k // 2 + 1}) held at its limit ±{np.degrees(self.limit):.1f} deg"
        elif sv[-1] < 1e-3 * sv[0]:
            reason = "singular"
            detail = f"Jacobian near singular (condition {sv[0] / max(sv[-1], 1e-300):.3g})"
        else:
            reason = "not converged"
            detail = f"{s.max_iterations} iterations"
        raise Unreachable(f"{what}: {reason}: {detail}; tip error {ep:.3g} mm, orientation error "
                          f"{np.degrees(er):.3g} deg", reason=reason)

    def joint_velocities(self, thetas: np.ndarray, omega: np.ndarray, v: np.ndarray,
                         weights: np.ndarray | None = None) -> np.ndarray:
        """:meth:`joint_velocity` for N samples at once: thetas (N, 2n), omega, v (N, 3) → (N, 2n).

        ``weights`` (N, 2n): the W each sample's position solve used (:attr:`last_weights`).
        Pass them: the velocity then resolves the redundancy exactly as the position steps did,
        so the PVT velocities are the derivative of the planned joint path (with a different W
        they disagree by up to ~40 % of the peak joint rate on the square, and the drive's cubic
        interpolation wiggles inside every segment). Without them, Chan–Dubey weights as if
        every joint moved toward its limit.
        """
        thetas = np.asarray(thetas, dtype=float)
        omega, v = np.asarray(omega, dtype=float), np.asarray(v, dtype=float)
        w_all = None if weights is None else np.asarray(weights, dtype=float)
        out = np.empty_like(thetas)
        for sl in chunks(thetas.shape[0]):  # bounded temporaries: (chunk, 6, 2n), not the whole trial
            out[sl] = self._joint_velocities(thetas[sl], omega[sl], v[sl], None if w_all is None else w_all[sl])
        return out

    def _joint_velocities(self, thetas, omega, v, weights):
        sc = self._scale
        J = velocity_jacobian(thetas, self.geometry) * sc[:, None]  # (N, 6, 2n), scaled
        xd = np.concatenate([omega, v], axis=-1) * sc
        w = (self.base_w / (1.0 + np.abs(joint_limit_gradient(thetas, self.limit)))) if weights is None else weights
        JW = J * w[:, None, :]
        A = JW @ np.swapaxes(J, -1, -2)
        A += self._lam_v
        y = np.linalg.solve(A, xd[..., None])
        return (np.swapaxes(JW, -1, -2) @ y)[..., 0]

    def joint_velocity(self, theta: np.ndarray, omega: np.ndarray, v: np.ndarray,
                       weights: np.ndarray | None = None) -> np.ndarray:
        """Velocity-level inverse at one configuration: θ̇ = W Jᵀ (J W Jᵀ + λ_v I)⁻¹ (ℓω; v), rad/s
        for ω rad/s, v mm/s (see :meth:`joint_velocities`)."""
        w = None if weights is None else np.asarray(weights, dtype=float)[None]
        return self.joint_velocities(np.asarray(theta, dtype=float)[None], np.asarray(omega, dtype=float)[None],
                                     np.asarray(v, dtype=float)[None], w)[0]


def _rotation_error_map(axis_rows: list[int], nrow: int) -> np.ndarray:
    """M (9, 9·nrow): K_rot[c, i, r] = (vec(R_t) · M)[(3c + i)·nrow + r] (see DLSSolver.__init__).

    ``axis_rows[j]``: the tip block row of the tip's axis j (column j of R). The coefficient of
    R[i, j] in the rotation error's component c is ½ Σₐ ε_cia R_t[a, j].
    """
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    M = np.zeros((3, 3, 3, 3, nrow))  # [a, j, c, i, r]
    for a in range(3):
        for j in range(3):
            for c in range(3):
                for i in range(3):
                    M[a, j, c, i, axis_rows[j]] = 0.5 * eps[c, i, a]
    return M.reshape(9, 9 * nrow)
