"""Synthetic references for tests, benchmarks and examples (no files needed).

:func:`square_reference` makes the paper's experiment in the robot frame: a square of side
``side_mm`` in a plane z = ``z_mm``, each side a rest-to-rest trapezoidal-velocity move
(``v_max``, ``a_max``) sampled every ``period_s``, optionally preceded by a lead-in from a
start point (segment 0).
"""

from __future__ import annotations

import numpy as np

from snakecli.core.evaluation.reference import Reference


def rest_to_rest(length: float, v_max: float, a_max: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Trapezoidal s(t) from 0 to ``length`` mm: times (K,) s from 0 and s (K,) mm, last = length."""
    t_acc = v_max / a_max
    if a_max * t_acc ** 2 >= length:  # triangle
        t_acc = np.sqrt(length / a_max)
        v_peak = a_max * t_acc
        t_flat = 0.0
    else:
        v_peak = v_max
        t_flat = (length - a_max * t_acc ** 2) / v_max
    T = 2 * t_acc + t_flat
    n = max(int(np.ceil(T / dt)), 1)
    t = np.linspace(0.0, T, n + 1)
    s = np.where(
        t < t_acc, 0.5 * a_max * t ** 2,
        np.where(t < t_acc + t_flat, 0.5 * a_max * t_acc ** 2 + v_peak * (t - t_acc),
                 length - 0.5 * a_max * np.clip(T - t, 0, None) ** 2),
    )
    s[-1] = length
    return t, s


def square_reference(*, side_mm: float = 120.0, centre: tuple[float, float] = (0.0, 0.0), z_mm: float = 900.0,
                     v_max: float = 10.0, a_max: float = 5.0, period_s: float = 0.15,
                     start: tuple[float, float, float] | None = None, dwell_s: float = 0.0) -> Reference:
    """The square path as a :class:`Reference`; corners counter-clockwise from (−s/2, −s/2).

    ``start`` (mm) adds a lead-in from that point to the first corner (segment 0, ``lead_in``).
    ``dwell_s`` holds each corner that long.
    """
    h = side_mm / 2.0
    cx, cy = centre
    corners = np.array([[cx - h, cy - h, z_mm], [cx + h, cy - h, z_mm], [cx + h, cy + h, z_mm],
                        [cx - h, cy + h, z_mm], [cx - h, cy - h, z_mm]])
    pts = [corners] if start is None else [np.vstack([np.asarray(start, float)[None], corners])]
    verts = pts[0]
    ts, ps, segs = [np.array([0.0])], [verts[:1]], [np.array([0])]
    t_now = 0.0
    for k in range(verts.shape[0] - 1):
        a, b = verts[k], verts[k + 1]
        L = float(np.linalg.norm(b - a))
        tt, s = rest_to_rest(L, v_max, a_max, period_s)
        P = a + (s / L)[:, None] * (b - a)
        ts.append(t_now + tt[1:])
        ps.append(P[1:])
        segs.append(np.full(tt.size - 1, k))
        t_now += tt[-1]
        if dwell_s > 0:
            nd = int(round(dwell_s / period_s))
            ts.append(t_now + period_s * np.arange(1, nd + 1))
            ps.append(np.repeat(b[None], nd, axis=0))
            segs.append(np.full(nd, k))
            t_now += nd * period_s
    return Reference.from_arrays(np.concatenate(ts), np.vstack(ps), corners, np.concatenate(segs),
                                 lead_in=start is not None)
