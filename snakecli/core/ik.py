"""Lower-level inverse kinematics: damped least squares (paper eq. 11) to a tight tolerance.

One DLS step, with the task scaled so both parts are lengths (orientation rows × ℓ mm/rad):

    Δθ = W Jᵀ (J W Jᵀ + λ I₆)⁻¹ e,   e = (ℓ·e_R; e_p)

where e_R is the rotation error (vee of the skew part of R_target R_currentᵀ, zero iff the
orientations agree) and e_p the position error. Iterated from the previous sample's joints until
‖e_p‖ ≤ tol_p and ‖e_R‖ ≤ tol_R (or, after the iteration cap, ‖e_p‖ ≤ the acceptance tolerance,
0.1 µm by default: near singular poses convergence is only linear). Joint limits (Chan & Dubey [34]): the weight of a joint that
moves toward its limit is divided by 1 + |∂H/∂θᵢ| with H = Σ (θmax−θmin)² / (4(θmax−θ)(θ−θmin));
a joint that would pass its limit is clamped and frozen (weight → 0) for the rest of the sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core.kinematics import Chain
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
    """Damped-least-squares IK on one :class:`Chain`, holding position and orientation."""

    def __init__(self, geometry: Geometry, settings: IKSettings, *, limit: float | None = None):
        self.chain = Chain(geometry)
        self.settings = settings
        self.limit = geometry.joint_limit if limit is None else limit
        n2 = geometry.dof
        self.base_w = np.asarray(settings.weights if settings.weights else np.ones(n2), dtype=float)
        self._scale = np.array([settings.orientation_scale] * 3 + [1.0] * 3)
        self._lam = settings.damping * np.eye(6)
        self._prev_grad = np.zeros(n2)

    # -- one step -----------------------------------------------------------------------------
    def step(self, theta: np.ndarray, e: np.ndarray, J: np.ndarray, w: np.ndarray, damping: float = 1.0) -> np.ndarray:
        """Δθ = W Jᵀ (J W Jᵀ + damping·λI)⁻¹ e for scaled J (6, 2n) and e (6,)."""
        JW = J * w
        A = JW @ J.T
        A += self._lam * damping
        return JW.T @ np.linalg.solve(A, e)

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """Chan–Dubey weights: joints moving toward their limits get smaller weights."""
        g = np.abs(joint_limit_gradient(theta, self.limit))
        toward = g >= self._prev_grad
        self._prev_grad = g
        return np.where(toward, self.base_w / (1.0 + g), self.base_w)

    def reset(self, theta: np.ndarray) -> None:
        self._prev_grad = np.abs(joint_limit_gradient(theta, self.limit))

    # -- a whole solve ----------------------------------------------------------------------
    def solve(self, theta0: np.ndarray, p_target: np.ndarray, R_target: np.ndarray,
              *, what: str = "") -> tuple[np.ndarray, IKStats]:
        """Joints reaching (p_target mm, R_target) from ``theta0``. Raises :class:`Unreachable`."""
        s = self.settings
        theta = np.array(theta0, dtype=float)
        w = self.weights(theta)
        frozen = np.zeros(theta.shape, dtype=bool)
        lim = self.limit
        e = np.empty(6)
        # Damping schedule: the profile's λ (eq. 11) while the error shrinks fast; near a
        # singularity (σ² ≪ λ in some direction) DLS only creeps, so λ is lowered
        # Levenberg–Marquardt style, and raised again (step undone) if a step overshoots.
        damping, prev_cost = 1.0, np.inf
        prev_theta = theta.copy()
        for it in range(s.max_iterations + 1):
            R, p, J = self.chain.fk_jac(theta)
            e[3:] = p_target - p
            e[:3] = rotation_error(R_target, R)
            ep = float(np.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2))
            er = float(np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2))
            if ep <= s.position_tolerance and er <= s.orientation_tolerance:
                return theta, IKStats(it, ep, er)
            if it == s.max_iterations:
                break
            cost = ep * ep + (s.orientation_scale * er) ** 2  # the DLS objective ‖e‖² (scaled)
            if cost > prev_cost:  # overshoot: undo, damp more
                theta[:] = prev_theta
                damping = min(damping * 10.0, 1e6)
                R, p, J = self.chain.fk_jac(theta)
                e[3:] = p_target - p
                e[:3] = rotation_error(R_target, R)
            else:
                if cost > 0.25 * prev_cost:  # slow progress: damp less
                    damping = max(damping * 1e-3, 1e-15)
                prev_cost = cost
                prev_theta[:] = theta
            Js = J * self._scale[:, None]
            d = self.step(theta, e * self._scale, Js, w, damping)
            theta += d
            over = np.abs(theta) > lim
            if over.any():
                np.clip(theta, -lim, lim, out=theta)
                frozen |= over
                w = np.where(frozen, 1e-9 * self.base_w, w)
        # not at the target tolerance after max_iterations: near a singularity (e.g. leaving the
        # straight pose along its axis) convergence is linear; accept a residual ≪ 1 µm.
        if ep <= s.accept_tolerance and er <= max(s.orientation_tolerance, s.accept_tolerance / s.orientation_scale):
            return theta, IKStats(s.max_iterations, ep, er)
        R, p, J = self.chain.fk_jac(theta)
        sv = np.linalg.svd(J * self._scale[:, None], compute_uv=False)
        if frozen.any():
            k = int(np.argmax(frozen))
            reason = "joint limit"
            detail = f"joint {k + 1} ({'alpha' if k % 2 == 0 else 'beta'}{k // 2 + 1}) held at its limit ±{np.degrees(lim):.1f} deg"
        elif sv[-1] < 1e-3 * sv[0]:
            reason = "singular"
            detail = f"Jacobian near singular (condition {sv[0] / max(sv[-1], 1e-300):.3g})"
        else:
            reason = "not converged"
            detail = f"{s.max_iterations} iterations"
        raise Unreachable(f"{what}: {reason}: {detail}; tip error {ep:.3g} mm, orientation error "
                          f"{np.degrees(er):.3g} deg", reason=reason)

    def joint_velocity(self, theta: np.ndarray, omega: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Velocity-level inverse: θ̇ = W Jᵀ (J W Jᵀ + λI)⁻¹ (ℓω; v), rad/s for ω rad/s, v mm/s."""
        _R, _p, J = self.chain.fk_jac(theta)
        xd = np.concatenate([omega, v]) * self._scale
        w = self.base_w / (1.0 + np.abs(joint_limit_gradient(theta, self.limit)))
        return self.step(theta, xd, J * self._scale[:, None], w)
