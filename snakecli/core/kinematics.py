"""Joint space → task space of the snake (paper eqs. 2, 4–9), pure numpy.

The model (DESIGN.md): joint i (1..n) is a universal joint whose centre sits at
zᵢ = b + (i−1)·p on the straight backbone; it rotates by αᵢ about the section's y axis, then by
βᵢ about the moved x axis. The global product of exponentials (eq. 2)

    tip_from_base(θ) = Π eˆ(ξyᵢ αᵢ) eˆ(ξxᵢ βᵢ) · M,  ξyᵢ = (0,1,0, −zᵢ,0,0), ξxᵢ = (1,0,0, 0,zᵢ,0),

with M = translation (0, 0, zₙ + t), equals the recursion used here (faster, same numbers):
Rᵢ = Rᵢ₋₁ Ry(αᵢ) Rx(βᵢ), cᵢ₊₁ = cᵢ + p·Rᵢ e_z, tip = cₙ + t·Rₙ e_z.

Velocity Jacobian J_h (6 × 2n, rows (ω; ṗ), eq. 9): column of αᵢ is ω = Rᵢ₋₁ e_y, ṗ = ω × (tip − cᵢ);
column of βᵢ is ω = Rᵢ e_x, ṗ = ω × (tip − cᵢ). (The paper prints eq. 8's block matrix with the
skew block in the wrong corner; with twists (ω, v) the correct relation is v = ṗ − p × ω, i.e.
J_h = [[I, 0], [−p̂, I]] J_s, which is what :func:`velocity_jacobian_from_spatial` implements.)

Two implementations: the batched functions (any number of configurations at once, clear) and
:class:`Chain`, the per-call engine of the IK loop (preallocated buffers, ~20 numpy calls).
"""

from __future__ import annotations

import numpy as np

from snakecli.core.model import Geometry
from snakecli.core.so3 import rot_x, rot_y, skew


# --------------------------------------------------------------------------------------------
# Batched reference functions
# --------------------------------------------------------------------------------------------
def section_rotations(theta: np.ndarray) -> np.ndarray:
    """Local joint rotations Ry(αᵢ)·Rx(βᵢ), shape (..., n, 3, 3) for θ of shape (..., 2n)."""
    theta = np.asarray(theta, dtype=float)
    return rot_y(theta[..., 0::2]) @ rot_x(theta[..., 1::2])


def cumulative_rotations(theta: np.ndarray) -> np.ndarray:
    """R₀ = I, Rᵢ = Rᵢ₋₁·Ry(αᵢ)Rx(βᵢ): shape (..., n+1, 3, 3)."""
    local = section_rotations(theta)
    n = local.shape[-3]
    out = np.empty(local.shape[:-3] + (n + 1, 3, 3))
    out[..., 0, :, :] = np.eye(3)
    for i in range(n):
        out[..., i + 1, :, :] = out[..., i, :, :] @ local[..., i, :, :]
    return out


def joint_centres(theta: np.ndarray, geometry: Geometry, cum: np.ndarray | None = None) -> np.ndarray:
    """World positions of the joint centres c₁..cₙ and the tool point: shape (..., n+1, 3) mm."""
    cum = cumulative_rotations(theta) if cum is None else cum
    n = geometry.sections
    ez = cum[..., 1:, :, 2]  # (..., n, 3): z axis after each joint
    steps = np.concatenate(
        [np.broadcast_to([0.0, 0.0, geometry.base_to_first_joint], ez.shape[:-2] + (1, 3)), geometry.pitch * ez[..., :-1, :],
         geometry.tool_offset * ez[..., -1:, :]], axis=-2)
    pts = np.cumsum(steps, axis=-2)
    assert pts.shape[-2] == n + 1
    return pts


def section_frames(theta: np.ndarray, geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Frames after each joint and the tool frame: rotations (..., n+1, 3, 3) and origins (..., n+1, 3).

    Frame i (0-based, i < n) sits at joint centre i+1 with the orientation after that joint;
    frame n is the tool point (the SMR) with the tip orientation.
    """
    cum = cumulative_rotations(theta)
    return cum[..., 1:, :, :][..., list(range(geometry.sections)) + [geometry.sections - 1], :, :], joint_centres(theta, geometry, cum)


def forward_kinematics(theta: np.ndarray, geometry: Geometry) -> np.ndarray:
    """tip_from_base(θ): homogeneous transforms (..., 4, 4), translation in mm (eq. 2).

    >>> from snakecli.core.model import Geometry
    >>> g = Geometry(12, 99.21, 13.57, 130.12, 6.64, 13.57, 0.35)
    >>> float(forward_kinematics(np.zeros(24), g)[2, 3])   # straight length
    1235.0
    """
    theta = np.asarray(theta, dtype=float)
    cum = cumulative_rotations(theta)
    pts = joint_centres(theta, geometry, cum)
    T = np.zeros(theta.shape[:-1] + (4, 4))
    T[..., :3, :3] = cum[..., -1, :, :]
    T[..., :3, 3] = pts[..., -1, :]
    T[..., 3, 3] = 1.0
    return T


def velocity_jacobian(theta: np.ndarray, geometry: Geometry) -> np.ndarray:
    """J_h(θ): (..., 6, 2n), rows (ω [rad/s]; ṗ [mm/s]) per unit joint rate (eq. 9)."""
    theta = np.asarray(theta, dtype=float)
    cum = cumulative_rotations(theta)
    pts = joint_centres(theta, geometry, cum)
    n = geometry.sections
    tip = pts[..., -1:, :]
    lever = tip - pts[..., :n, :]  # (..., n, 3)
    w_a = cum[..., :n, :, 1]
    w_b = cum[..., 1:, :, 0]
    v_a = np.cross(w_a, lever)
    v_b = np.cross(w_b, lever)
    J = np.empty(theta.shape[:-1] + (6, 2 * n))
    J[..., :3, 0::2] = np.swapaxes(w_a, -1, -2)
    J[..., :3, 1::2] = np.swapaxes(w_b, -1, -2)
    J[..., 3:, 0::2] = np.swapaxes(v_a, -1, -2)
    J[..., 3:, 1::2] = np.swapaxes(v_b, -1, -2)
    return J


# --------------------------------------------------------------------------------------------
# The paper's formulation, kept for tests and readers: twists, adjoints, spatial Jacobian
# --------------------------------------------------------------------------------------------
def joint_twists(geometry: Geometry) -> np.ndarray:
    """Global POE twists (ω, v) of the 2n joints in the zero configuration, shape (2n, 6) (Table II)."""
    z = geometry.joint_z
    tw = np.zeros((2 * geometry.sections, 6))
    tw[0::2, 1] = 1.0
    tw[0::2, 3] = -z
    tw[1::2, 0] = 1.0
    tw[1::2, 4] = z
    return tw


def twist_matrix(xi: np.ndarray) -> np.ndarray:
    """ξ = (ω, v) → 4×4 ξ̂."""
    m = np.zeros((4, 4))
    m[:3, :3] = skew(xi[:3])
    m[:3, 3] = xi[3:]
    return m


def adjoint(g: np.ndarray) -> np.ndarray:
    """Ad(g) for twists (ω, v) (eq. 7): [[R, 0], [b̂R, R]]."""
    R, b = g[:3, :3], g[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = skew(b) @ R
    return A


def spatial_jacobian(theta: np.ndarray, geometry: Geometry) -> np.ndarray:
    """J_s(θ) (eqs. 4–5): column k is Ad(e^{ξ̂₁θ₁}⋯e^{ξ̂ₖ₋₁θₖ₋₁}) ξₖ, shape (6, 2n)."""
    tw = joint_twists(geometry)
    g = np.eye(4)
    cols = []
    for k in range(tw.shape[0]):
        cols.append(adjoint(g) @ tw[k])
        g = g @ _exp_twist(tw[k], float(theta[k]))
    return np.stack(cols, axis=1)


def velocity_jacobian_from_spatial(Js: np.ndarray, tip: np.ndarray) -> np.ndarray:
    """J_h = [[I, 0], [−p̂, I]]·J_s: the spatial twist's v = ṗ − p × ω (eq. 8, corrected)."""
    A = np.eye(6)
    A[3:, :3] = -skew(tip)
    return A @ Js


def _exp_twist(xi: np.ndarray, angle: float) -> np.ndarray:
    """e^{ξ̂θ} for a unit rotational twist (Rodrigues), 4×4."""
    w, v = xi[:3], xi[3:]
    W = skew(w)
    R = np.eye(3) + np.sin(angle) * W + (1 - np.cos(angle)) * W @ W
    q = np.cross(w, v)  # a point on the axis (for ‖ω‖ = 1, v = −ω × q)
    g = np.eye(4)
    g[:3, :3] = R
    g[:3, 3] = (np.eye(3) - R) @ q
    return g


# --------------------------------------------------------------------------------------------
# The fast per-call engine
# --------------------------------------------------------------------------------------------
class Chain:
    """Forward kinematics and J_h of one configuration at a time, without per-call allocation.

    ``fk_jac(θ)`` returns views into internal buffers (copy them to keep): tip rotation (3, 3),
    tip position (3,) mm and J_h (6, 2n). Same numbers as :func:`forward_kinematics` and
    :func:`velocity_jacobian` to rounding.
    """

    def __init__(self, geometry: Geometry):
        n = geometry.sections
        self.geometry = geometry
        self.n = n
        self._p = geometry.pitch
        self._t = geometry.tool_offset
        self._c1 = np.array([0.0, 0.0, geometry.base_to_first_joint])
        # angles (α, α+π/2, β, β+π/2) → sin → (sα, cα, sβ, cβ), then the four products
        self._idx4 = np.repeat(np.arange(2 * n).reshape(n, 2), 2, axis=1)
        self._off4 = np.tile([0.0, np.pi / 2, 0.0, np.pi / 2], (n, 1))
        self._G = np.zeros((n, 11))  # sα cα sβ cβ | sαsβ sαcβ cαsβ cαcβ | 0 −sα −sβ
        self._Gtrig = self._G[:, 0:4]
        self._Gprod = self._G[:, 4:8].reshape(n, 2, 2)
        assert np.shares_memory(self._Gprod, self._G)
        # R = [[cα, sα sβ, sα cβ], [0, cβ, −sβ], [−sα, cα sβ, cα cβ]]
        self._idx9 = np.array([1, 4, 5, 8, 3, 10, 9, 6, 7])
        self._local = np.empty((n, 9))
        self._cum = [np.empty((n + 1, 3, 3)), np.empty((n + 1, 3, 3))]
        for c in self._cum:
            c[0] = np.eye(3)
        self._steps = [s for s in (1, 2, 4, 8, 16, 32, 64) if s < n + 1]
        self._pts = np.empty((n + 1, 3))
        self._W = np.empty((n, 2, 3))
        self._lever = np.empty((n, 1, 3))
        self._V = np.empty((n, 2, 3))
        self._tmp = np.empty((n, 2, 3))
        self._J = np.empty((6, 2 * n))
        self._i120 = np.array([1, 2, 0])
        self._i201 = np.array([2, 0, 1])
        self._a = np.empty((n, 2, 3))
        self._b = np.empty((n, 1, 3))

    def fk_jac(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        G = self._G
        np.sin(theta[self._idx4] + self._off4, out=self._Gtrig)
        np.multiply(self._Gtrig[:, 0:2, None], self._Gtrig[:, None, 2:4], out=self._Gprod)
        np.negative(self._Gtrig[:, 0:3:2], out=G[:, 9:11])
        local = np.take(G, self._idx9, axis=1, out=self._local).reshape(n, 3, 3)
        # prefix product by doubling (Hillis–Steele): log2(n+1) batched matmuls
        src, dst = self._cum
        src[1:] = local
        for s in self._steps:
            dst[:s] = src[:s]
            np.matmul(src[: n + 1 - s], src[s:], out=dst[s:])
            src, dst = dst, src
        cum = src
        pts = self._pts
        np.cumsum(cum[1:, :, 2], axis=0, out=pts[1:])
        pts[1:] *= self._p
        pts[1:] += self._c1
        pts[0] = self._c1
        tip = pts[n] + (self._t - self._p) * cum[n, :, 2]
        pts[n] = tip
        # angular parts
        W = self._W
        W[:, 0, :] = cum[:n, :, 1]
        W[:, 1, :] = cum[1:, :, 0]
        np.subtract(tip, pts[:n], out=self._lever[:, 0, :])
        L = self._lever
        # cross product ω × r
        V = self._V
        np.multiply(W[..., self._i120], L[..., self._i201], out=V)
        np.multiply(W[..., self._i201], L[..., self._i120], out=self._tmp)
        V -= self._tmp
        J = self._J
        J[:3] = W.reshape(2 * n, 3).T
        J[3:] = V.reshape(2 * n, 3).T
        return cum[n], tip, J
