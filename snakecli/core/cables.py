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

    def _terms(self, alpha: np.ndarray, beta: np.ndarray):
        """Per joint i and cable c: q = u⁻ᵀ R(αᵢ, βᵢ) u⁺ and its α, β derivatives, shape (..., n, 3n)."""
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        cd, sd = np.cos(self.angles), np.sin(self.angles)
        ca, sa = np.cos(alpha)[..., :, None], np.sin(alpha)[..., :, None]
        cb, sb = np.cos(beta)[..., :, None], np.sin(beta)[..., :, None]
        # R u⁺ with u⁺ = (r cδ, r sδ, d2), R = [[cα, sα sβ, sα cβ], [0, cβ, −sβ], [−sα, cα sβ, cα cβ]]
        x, y, z = r * cd, r * sd, d2
        Rx_ = ca * x + sa * sb * y + sa * cb * z
        Ry_ = cb * y - sb * z
        Rz_ = -sa * x + ca * sb * y + ca * cb * z
        # u⁻ = (r cδ, r sδ, −d1)
        q = x * Rx_ + y * Ry_ - d1 * Rz_
        dq_da = x * (-sa * x + ca * sb * y + ca * cb * z) - d1 * (-ca * x - sa * sb * y - sa * cb * z)
        dq_db = x * (sa * cb * y - sa * sb * z) + y * (-sb * y - cb * z) - d1 * (ca * cb * y - ca * sb * z)
        return q, dq_da, dq_db

    def crossing_lengths(self, theta: np.ndarray) -> np.ndarray:
        """‖Bᵢ − Aᵢ‖ for every joint i and cable c (whether or not c crosses i), shape (..., n, 3n) mm."""
        theta = np.asarray(theta, dtype=float)
        q, _, _ = self._terms(theta[..., 0::2], theta[..., 1::2])
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        return np.sqrt(np.maximum(2 * r * r + d1 * d1 + d2 * d2 - 2.0 * q, 0.0))

    def lengths(self, theta: np.ndarray) -> np.ndarray:
        """L(θ) (eq. 12), shape (..., 3n) mm for θ of shape (..., 2n)."""
        seg = self.crossing_lengths(theta)
        fixed = (self.section_of + 1) * (self.geometry.pitch - self.geometry.proximal_hole_offset - self.geometry.distal_hole_offset)
        return np.einsum("...ic,ci->...c", seg, self.crosses.astype(float)) + fixed

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """∂L/∂θ, shape (..., 3n, 2n) mm/rad (exact)."""
        theta = np.asarray(theta, dtype=float)
        q, dqa, dqb = self._terms(theta[..., 0::2], theta[..., 1::2])
        r, d1, d2 = self.layout.radius, self.geometry.proximal_hole_offset, self.geometry.distal_hole_offset
        ell = np.sqrt(np.maximum(2 * r * r + d1 * d1 + d2 * d2 - 2.0 * q, 1e-300))
        mask = self.crosses.T.astype(float)  # (n, 3n)
        da = -dqa / ell * mask  # (..., n, 3n)
        db = -dqb / ell * mask
        n = self.geometry.sections
        J = np.empty(theta.shape[:-1] + (3 * n, 2 * n))
        J[..., 0::2] = np.swapaxes(da, -1, -2)
        J[..., 1::2] = np.swapaxes(db, -1, -2)
        return J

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
