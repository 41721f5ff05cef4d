"""The closest segment of a polyline for every point of a path, as a compiled kernel.

The same answer as :func:`snakecli.core.evaluation.polyline.point_to_polyline_brute` (its oracle in
the tests): for each point the first segment of least squared distance, that distance and the
segment parameter u, by the one formula of the numpy searches (``_dist2``: components summed in
order, u clipped to [0, 1]), so the bits are theirs. The search is pruned like
:func:`~snakecli.core.evaluation.polyline.point_to_polyline`'s, with blocks of consecutive segments
bounded by spheres, but point by point: the previous point's segment gives a first distance (a path
sampled at 1 ms moves little between points), and only the blocks whose sphere comes within it
are searched, in index order.
"""

from __future__ import annotations

import math

import numpy as np

from snakecli.core.kernels import kernel


@kernel
def _seg_d2(P, i, A, D, inv, j):
    """Squared distance of point i to segment j and its parameter u (``_dist2`` of the numpy search)."""
    x0, x1, x2 = P[i, 0] - A[j, 0], P[i, 1] - A[j, 1], P[i, 2] - A[j, 2]
    dot = x0 * D[j, 0]
    dot = dot + x1 * D[j, 1]
    dot = dot + x2 * D[j, 2]
    u = dot * inv[j]
    if u < 0.0:
        u = 0.0
    if u > 1.0:
        u = 1.0
    off = x0 - u * D[j, 0]
    d2 = off * off
    off = x1 - u * D[j, 1]
    d2 = d2 + off * off
    off = x2 - u * D[j, 2]
    d2 = d2 + off * off
    return d2, u


@kernel
def closest(P, A, D, inv, first, count, centre, radius, seg, u_out, d2_out):
    """For points P (N, 3) and segments A + u·D (S, 3) with ``inv`` = 1/|D|² (0 for a zero-length
    one), in blocks ``first``, ``count`` (G,) bounded by spheres ``centre`` (G, 3), ``radius`` (G,):
    the first closest segment of each point, its u and squared distance (``seg``, ``u_out``,
    ``d2_out``). Points and segments must be finite."""
    N = P.shape[0]
    S = A.shape[0]
    G = first.shape[0]
    prev = -1
    for i in range(N):
        if prev < 0:  # the first point: every segment
            bound2 = math.inf
            for j in range(S):
                d2, _u = _seg_d2(P, i, A, D, inv, j)
                if d2 < bound2:
                    bound2 = d2
        else:
            bound2, _u = _seg_d2(P, i, A, D, inv, prev)
        limit = math.sqrt(bound2) * (1.0 + 1e-9) + 1e-12
        best = math.inf
        k = -1
        uk = 0.0
        for g in range(G):
            e0, e1, e2 = P[i, 0] - centre[g, 0], P[i, 1] - centre[g, 1], P[i, 2] - centre[g, 2]
            if math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - radius[g] > limit:
                continue
            for j in range(first[g], first[g] + count[g]):
                d2, u = _seg_d2(P, i, A, D, inv, j)
                if d2 < best:
                    best, k, uk = d2, j, u
        seg[i] = k
        u_out[i] = uk
        d2_out[i] = best
        prev = k


def warm_closest(fn) -> None:
    """Compile (or load) ``closest`` for its caller's argument types."""
    P = np.zeros((1, 3))
    A = np.zeros((2, 3))
    D = np.ones((2, 3))
    fn(P, A, D, np.full(2, 1.0 / 3.0), np.zeros(1, dtype=np.int64), np.full(1, 2, dtype=np.int64), np.zeros((1, 3)),
       np.ones(1), np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros(1))
