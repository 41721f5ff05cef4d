"""Joint space → cable space (paper eqs. 12–13), pure numpy.

Cable j of section k passes the holes at angle δₖⱼ (DESIGN.md) through joints 1..k and is
anchored on the distal disk of section k. Across joint i its free length is ‖Bᵢ − Aᵢ‖ with, in
joint i's frame, A = (r cos δ, r sin δ, −d₁) and B = Ry(αᵢ)Rx(βᵢ)·(r cos δ, r sin δ, d₂), so

    Lₖⱼ(θ) = Σ_{i≤k} ‖Bᵢ − Aᵢ‖ + k·(p − d₁ − d₂),   Lₖⱼ(0) = k·p.

Since ‖R u⁺ − u⁻‖² = ‖u⁺‖² + ‖u⁻‖² − 2 u⁻ᵀ R u⁺, each crossing is a closed form in (α, β)
and so are its derivatives: the cable Jacobian ∂L/∂θ (3n × 2n) is exact, not a finite difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakecli.core.model import CableLayout, Geometry


@dataclass(frozen=True)
class CableModel:
    """Precomputed hole geometry of one robot.

    Attributes: ``angles`` (3n,) rad; ``section_of`` (3n,) 0-based section of each cable;
    ``crosses`` (3n, n) bool, cable c crosses joint i; constants of the closed form.
    """

    geometry: Geometry
    layout: CableLayout
    angles: np.ndarray
    section_of: np.ndarray
    crosses: np.ndarray

    @classmethod
    def of(cls, geometry: Geometry, layout: CableLayout) -> "CableModel":
        n = geometry.sections
        ang = layout.hole_angles(n)
        sec = np.repeat(np.arange(n), 3)
        crosses = np.arange(n)[None, :] <= sec[:, None]
        return cls(geometry, layout, ang, sec, crosses)

    @property
    def straight_lengths(self) -> np.ndarray:
        """L(0) = k·p, shape (3n,) mm."""
        return (self.section_of + 1) * self.geometry.pitch

    # -- the closed form: q = u⁻ᵀ R u⁺ is linear in the 9 entries of R = Ry(α)Rx(β) --------------
    @property
    def _outer(self) -> np.ndarray:
        """M (9, 3n) with M[3a+b, c] = u⁻_a(c)·u⁺_b(c), so that q = vec(R) @ M for every cable."""
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        cd, sd = np.cos(self.angles), np.sin(self.angles)
        um = np.stack([r * cd, r * sd, np.full_like(cd, -d1)])  # (3, 3n)
        up = np.stack([r * cd, r * sd, np.full_like(cd, d2)])
        return (um[:, None, :] * up[None, :, :]).reshape(9, -1)

    @property
    def _k(self) -> float:
        """‖u⁺‖² + ‖u⁻‖² (the same for every cable)."""
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        return 2 * r * r + d1 * d1 + d2 * d2

    @staticmethod
    def _rot_flat(alpha: np.ndarray, beta: np.ndarray, which: str = "R") -> np.ndarray:
        """vec(Ry(α)Rx(β)) (``R``) or its α / β derivative (``da`` / ``db``): shape (..., n, 9)."""
        ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
        z = np.zeros_like(ca)
        if which == "R":  # [[cα, sα sβ, sα cβ], [0, cβ, −sβ], [−sα, cα sβ, cα cβ]]
            rows = [ca, sa * sb, sa * cb, z, cb, -sb, -sa, ca * sb, ca * cb]
        elif which == "da":
            rows = [-sa, ca * sb, ca * cb, z, z, z, -ca, -sa * sb, -sa * cb]
        else:
            rows = [z, sa * cb, -sa * sb, z, -sb, -cb, z, ca * cb, -ca * sb]
        return np.stack(rows, axis=-1)

    def _crossings(self, theta: np.ndarray):
        theta = np.asarray(theta, dtype=float)
        alpha, beta = theta[..., 0::2], theta[..., 1::2]
        q = self._rot_flat(alpha, beta) @ self._outer  # (..., n, 3n)
        ell = np.sqrt(np.maximum(self._k - 2.0 * q, 0.0))
        return alpha, beta, ell

    def crossing_lengths(self, theta: np.ndarray) -> np.ndarray:
        """‖Bᵢ − Aᵢ‖ for every joint i and cable c (whether or not c crosses i), shape (..., n, 3n) mm."""
        return self._crossings(theta)[2]

    def _sum_crossed(self, per_joint: np.ndarray) -> np.ndarray:
        """Σ over the joints each cable crosses: (..., n, 3n) → (..., 3n)."""
        return (per_joint * self.crosses.T).sum(axis=-2)

    def lengths(self, theta: np.ndarray) -> np.ndarray:
        """L(θ) (eq. 12), shape (..., 3n) mm for θ of shape (..., 2n)."""
        fixed = (self.section_of + 1) * (self.geometry.pitch - self.geometry.proximal_hole_offset - self.geometry.distal_hole_offset)
        return self._sum_crossed(self.crossing_lengths(theta)) + fixed

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """∂L/∂θ, shape (..., 3n, 2n) mm/rad (exact): ∂ℓ/∂α = −(vec(∂R/∂α)·M)/ℓ, likewise β."""
        alpha, beta, ell = self._crossings(theta)
        inv = self.crosses.T / np.maximum(ell, 1e-300)
        da = -(self._rot_flat(alpha, beta, "da") @ self._outer) * inv  # (..., n, 3n)
        db = -(self._rot_flat(alpha, beta, "db") @ self._outer) * inv
        n = self.geometry.sections
        J = np.empty(np.shape(theta)[:-1] + (3 * n, 2 * n))
        J[..., 0::2] = np.swapaxes(da, -1, -2)
        J[..., 1::2] = np.swapaxes(db, -1, -2)
        return J

    def lengths_and_rates(self, theta: np.ndarray, theta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """L(θ) (..., 3n) mm and L̇ = ∂L/∂θ·θ̇ (..., 3n) mm/s without forming the Jacobian."""
        alpha, beta, ell = self._crossings(theta)
        theta_dot = np.asarray(theta_dot, dtype=float)
        dR = (self._rot_flat(alpha, beta, "da") * theta_dot[..., 0::2, None]
              + self._rot_flat(alpha, beta, "db") * theta_dot[..., 1::2, None])
        qdot = dR @ self._outer
        fixed = (self.section_of + 1) * (self.geometry.pitch - self.geometry.proximal_hole_offset - self.geometry.distal_hole_offset)
        L = self._sum_crossed(ell) + fixed
        Ldot = self._sum_crossed(-qdot / np.maximum(ell, 1e-300))
        return L, Ldot

    def section_lengths(self, alpha: np.ndarray, beta: np.ndarray, section: int) -> np.ndarray:
        """Crossing lengths of one joint for the three cables of ``section``: (..., 3) mm.

        Used by the per-section inverse (3 lengths → 2 angles) of ``simulate``.
        """
        sl = slice(3 * section, 3 * section + 3)
        cd, sd = np.cos(self.angles[sl]), np.sin(self.angles[sl])
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        alpha = np.asarray(alpha, dtype=float)[..., None]
        beta = np.asarray(beta, dtype=float)[..., None]
        ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
        x, y, z = r * cd, r * sd, d2
        q = x * (ca * x + sa * sb * y + sa * cb * z) + y * (cb * y - sb * z) - d1 * (-sa * x + ca * sb * y + ca * cb * z)
        return np.sqrt(np.maximum(2 * r * r + d1 * d1 + d2 * d2 - 2.0 * q, 0.0))


def cable_changes(lengths: np.ndarray) -> np.ndarray:
    """CLCS (eq. 13): ΔL[k] = L[k] − L[k−1], with ΔL[0] = 0; shape as ``lengths`` (N, 3n) mm."""
    out = np.zeros_like(lengths)
    out[1:] = np.diff(lengths, axis=0)
    return out
