"""Small SO(3)/SE(3) helpers (pure numpy). Rotations are 3×3 matrices, quaternions (x, y, z, w)."""

from __future__ import annotations

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """3-vector → 3×3 skew matrix v̂ with v̂·u = v × u."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_y(a: np.ndarray | float) -> np.ndarray:
    """Rotation about y by ``a`` rad; broadcasts: shape (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_x(b: np.ndarray | float) -> np.ndarray:
    """Rotation about x by ``b`` rad; broadcasts: shape (..., 3, 3)."""
    b = np.asarray(b, dtype=float)
    c, s = np.cos(b), np.sin(b)
    z, o = np.zeros_like(b), np.ones_like(b)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector φ·μ of a rotation (the paper's rot⁻¹(μ, φ)), shape (..., 3) rad.

    >>> np.allclose(rotation_log(rot_y(0.3)), [0, 0.3, 0])
    True
    """
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    cos = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(cos)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sin(ang)
    small = s < 1e-9
    scale = np.where(small, 0.5 + ang**2 / 12.0, ang / (2.0 * np.where(small, 1.0, s)))
    out = v * scale[..., None]
    if np.any(small & (ang > 1.0)):  # angle near π: axis from the diagonal
        flat_R = R.reshape(-1, 3, 3)
        flat_out = out.reshape(-1, 3)
        for i in np.nonzero((small & (ang > 1.0)).reshape(-1))[0]:
            M = (flat_R[i] + np.eye(3)) / 2.0
            axis = np.sqrt(np.clip(np.diag(M), 0.0, None))
            k = int(np.argmax(axis))
            axis = M[k] / axis[k]
            flat_out[i] = np.pi * axis / np.linalg.norm(axis)
        out = flat_out.reshape(out.shape)
    return out


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) → unit quaternions (..., 4) as (x, y, z, w), w ≥ 0 (vectorised)."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    tr = m00 + m11 + m22
    # four candidate formulas; pick the numerically best per matrix
    cand = np.stack([tr, m00, m11, m22], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((m.shape[0], 4))
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = 2.0 * np.sqrt(np.maximum(1.0 + tr, 1e-300))
        q0 = np.stack([d21 / s, d02 / s, d10 / s, 0.25 * s], 1)
        s = 2.0 * np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300))
        q1 = np.stack([0.25 * s, s01 / s, s02 / s, d21 / s], 1)
        s = 2.0 * np.sqrt(np.maximum(1.0 + m11 - m00 - m22, 1e-300))
        q2 = np.stack([s01 / s, 0.25 * s, s12 / s, d02 / s], 1)
        s = 2.0 * np.sqrt(np.maximum(1.0 + m22 - m00 - m11, 1e-300))
        q3 = np.stack([s02 / s, s12 / s, 0.25 * s, d10 / s], 1)
    q = np.choose(k[:, None], [q0, q1, q2, q3])
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(R.shape[:-2] + (4,))


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) as (x, y, z, w) → rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
