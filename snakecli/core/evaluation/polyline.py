"""Point-to-polyline distance (contour error) and its in-plane / out-of-plane parts, vectorised.

The desired path is a polyline V (M, 3) in mm. For every point p the closest point on the
polyline, its distance (the contour error), the index of the segment it lies on and its arc
length along the polyline (mm from V[0]) are computed at once (:func:`point_to_polyline`).

**In-plane and out-of-plane error** (:func:`contour_error`, the one definition ``simulate`` and
``evaluate`` share): the contour error vector e = p − c (c the closest point of the path) split
along the unit normal n of the path's plane, out-of-plane = e·n (signed), in-plane = ‖e − (e·n)n‖,
so contour² = in-plane² + out-of-plane². For a path that lies in its plane this in-plane part is
also the distance, within the plane, from p's projection to the path (the closest point is the
same), and the out-of-plane part the distance of p from the plane.

>>> import numpy as np
>>> V = np.array([[0., 0, 0], [10, 0, 0], [10, 10, 0]])
>>> c = point_to_polyline(np.array([[5., 2, 0], [12, 5, 1]]), V)
>>> c.distance.round(6).tolist(), c.arc_length.round(6).tolist()
([2.0, 2.236068], [5.0, 15.0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Largest number of (point, segment) pairs handled in one vectorised block.
BLOCK_PAIRS = 1 << 18


@dataclass(frozen=True)
class ClosestPoints:
    """Closest points of N query points on a polyline.

    Attributes:
        distance: (N,) mm, shortest distance to the polyline.
        point: (N, 3) mm, the closest point on the polyline.
        segment: (N,) int, index of the segment V[k] -> V[k+1] holding it.
        arc_length: (N,) mm, arc length of the closest point from V[0].
    """

    distance: np.ndarray
    point: np.ndarray
    segment: np.ndarray
    arc_length: np.ndarray


def cumulative_length(polyline: np.ndarray) -> np.ndarray:
    """Arc length at each vertex of a polyline (M, D) -> (M,) mm, starting at 0."""
    steps = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _prepare(polyline: np.ndarray):
    V = np.asarray(polyline, dtype=float)
    if V.ndim != 2 or V.shape[0] < 1:
        raise ValueError("polyline must be (M, D) with M >= 1")
    if V.shape[0] == 1:
        V = np.vstack([V, V])
    A = V[:-1]
    D = V[1:] - V[:-1]
    L2 = np.einsum("ij,ij->i", D, D)
    inv = np.where(L2 > 0.0, 1.0 / np.where(L2 > 0.0, L2, 1.0), 0.0)
    return V, A, D, inv, np.sqrt(L2), cumulative_length(V)[:-1]


def _dist2(diff: np.ndarray, D: np.ndarray, inv: np.ndarray):
    """Squared distance from points to segments and the segment parameter u ∈ [0, 1], from
    diff = point − segment start (..., dim) and the segment vectors D (..., dim): the one formula
    of both searches (components summed in order, so both round alike and pick the same segment)."""
    dim = diff.shape[-1]
    dot = diff[..., 0] * D[..., 0]
    for k in range(1, dim):
        dot = dot + diff[..., k] * D[..., k]
    u = np.clip(dot * inv, 0.0, 1.0)
    off = diff[..., 0] - u * D[..., 0]
    d2 = off * off
    for k in range(1, dim):
        off = diff[..., k] - u * D[..., k]
        d2 = d2 + off * off
    return d2, u


def _pairs(P: np.ndarray, A: np.ndarray, D: np.ndarray, inv: np.ndarray, pi: np.ndarray, si: np.ndarray):
    """Squared distance and segment parameter of the (point pi, segment si) pairs."""
    return _dist2(P[pi] - A[si], D[si], inv[si])


def point_to_polyline_brute(points: np.ndarray, polyline: np.ndarray) -> ClosestPoints:
    """:func:`point_to_polyline` by checking every point against every segment: O(N·S), the
    oracle of the pruned search (same definition: the first segment of least distance)."""
    return _brute(np.asarray(points, dtype=float), *_prepare(polyline))


def _brute(P: np.ndarray, _V, A, D, inv, seg_len, cum) -> ClosestPoints:
    """The brute-force search on a prepared polyline (:func:`_prepare`)."""
    n, s = P.shape[0], A.shape[0]
    dist = np.empty(n)
    closest = np.empty_like(P)
    seg = np.empty(n, dtype=np.int64)
    arc = np.empty(n)
    block = max(1, BLOCK_PAIRS // max(s, 1))
    for lo in range(0, n, block):
        hi = min(n, lo + block)
        d2, u = _dist2(P[lo:hi, None, :] - A[None, :, :], D[None, :, :], inv[None, :])
        k = np.argmin(d2, axis=1)
        rows = np.arange(hi - lo)
        uk = u[rows, k]
        seg[lo:hi] = k
        dist[lo:hi] = np.sqrt(d2[rows, k])
        closest[lo:hi] = A[k] + uk[:, None] * D[k]
        arc[lo:hi] = cum[k] + uk * seg_len[k]
    return ClosestPoints(distance=dist, point=closest, segment=seg, arc_length=arc)


#: polylines of at most this many segments are searched by brute force (the pruning does not pay)
BRUTE_SEGMENTS = 16


class PreparedPolyline:
    """One polyline's closest-point queries, its segments prepared once: for callers that ask
    about the same polyline many times (the registration's refinement: a query per iteration).
    :meth:`closest` gives exactly :func:`point_to_polyline`'s answer."""

    def __init__(self, polyline: np.ndarray):
        self.vertices = np.asarray(polyline, dtype=float)
        self._prep = _prepare(self.vertices)
        self._brute = self._prep[1].shape[0] <= BRUTE_SEGMENTS
        self._unit: np.ndarray | None = None

    def closest(self, points: np.ndarray) -> ClosestPoints:
        if not self._brute:
            return point_to_polyline(points, self.vertices)
        return _brute(np.asarray(points, dtype=float), *self._prep)

    def tangents(self, cp: ClosestPoints) -> np.ndarray:
        """The unit direction (N, 3) of the segment holding each closest point, zero where the
        point is a vertex (the segment's end, or a zero-length segment): the line a distance
        curves about (the registration's Newton step)."""
        _V, A, D, inv, seg_len, _cum = self._prep
        if self._unit is None:
            self._unit = D / np.where(seg_len > 0, seg_len, 1.0)[:, None]
        k = cp.segment
        # the segment parameter of the closest point: inside (0, 1) only off the vertices
        u = np.einsum("ij,ij->i", cp.point - A[k], D[k]) * inv[k]
        inside = (seg_len[k] > 0) & (u > 1e-12) & (u < 1.0 - 1e-12)
        return self._unit[k] * inside[:, None]


def _blocks(D: np.ndarray, seg_len: np.ndarray) -> np.ndarray:
    """Start indices of blocks of consecutive segments (and the end): at most ⌈√S⌉ segments a
    block, and no longer than that many median segments, so a long side is not lumped with a
    finely sampled curve."""
    S = seg_len.size
    kmax = max(4, int(np.ceil(np.sqrt(S))))
    lmax = kmax * max(float(np.median(seg_len)), 1e-300)
    starts = [0]
    run, count = 0.0, 0
    for j, length in enumerate(seg_len.tolist()):
        if count and (count >= kmax or run + length > lmax):
            starts.append(j)
            run, count = 0.0, 0
        run += length
        count += 1
    starts.append(S)
    return np.array(starts)


def point_to_polyline(points: np.ndarray, polyline: np.ndarray, *, compiled: bool | None = None) -> ClosestPoints:
    """Closest points on ``polyline`` (M, D), M >= 1, for ``points`` (N, D); D = 2 or 3, mm.

    Zero-length segments are allowed (their start vertex is used). Exact, and the same answer as
    :func:`point_to_polyline_brute` (the first segment of least distance), without checking every
    segment: consecutive segments are grouped into blocks (:func:`_blocks`), each bounded by the
    sphere around its vertices (which holds the block's segments). Per point, the block whose
    sphere is nearest is searched first, giving a distance d to the path; only blocks whose
    sphere comes within d can hold a closer point, and only they are searched. For a path of S
    segments that is O(N·√S), not O(N·S) (the square with its sampled curved lead-in: 1,004
    segments, 37 blocks, ~3 searched per point). Work is done in row blocks so memory stays bounded.

    ``compiled``: point by point in a compiled kernel (the same answer bit for bit; the previous
    point's segment gives the first distance) where numba runs already (None), wherever it works
    (True), or never (False: this numpy search).
    """
    P = np.asarray(points, dtype=float)
    V, A, D, inv, seg_len, cum = _prepare(polyline)
    S = A.shape[0]
    if S <= BRUTE_SEGMENTS:
        return point_to_polyline_brute(P, V)
    starts = _blocks(D, seg_len)
    G = starts.size - 1
    first, count = starts[:-1], np.diff(starts)
    # bounding spheres of the blocks: centre of the vertices' box, radius to the farthest vertex
    owner = np.repeat(np.arange(G), count)
    lo_box = np.minimum.reduceat(np.minimum(A, V[1:]), first, axis=0)
    hi_box = np.maximum.reduceat(np.maximum(A, V[1:]), first, axis=0)
    centre = 0.5 * (lo_box + hi_box)
    radius = np.maximum.reduceat(np.maximum(np.linalg.norm(A - centre[owner], axis=1),
                                            np.linalg.norm(V[1:] - centre[owner], axis=1)), first)
    n = P.shape[0]
    fn = _compiled_search(P, V, compiled)
    if fn is not None:  # point by point in the compiled kernel: the same segments, u and distances
        seg, u, d2 = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
        fn(np.ascontiguousarray(P), A, D, inv, first.astype(np.int64), count.astype(np.int64), centre, radius, seg, u, d2)
        return ClosestPoints(distance=np.sqrt(d2), point=A[seg] + u[:, None] * D[seg], segment=seg,
                             arc_length=cum[seg] + u * seg_len[seg])
    dist = np.empty(n)
    closest = np.empty_like(P)
    seg = np.empty(n, dtype=np.int64)
    arc = np.empty(n)
    rows_per = max(1, BLOCK_PAIRS // (G + 4 * int(count.max())))
    for lo in range(0, n, rows_per):
        hi = min(n, lo + rows_per)
        Pb = P[lo:hi]
        m = hi - lo
        lower = np.maximum(np.linalg.norm(Pb[:, None, :] - centre[None, :, :], axis=2) - radius, 0.0)  # (m, G)
        # a first, exact distance: the whole nearest block
        g0 = np.argmin(lower, axis=1)
        pi = np.repeat(np.arange(m), count[g0])
        si = _expand(first[g0], count[g0])
        d2, _u = _pairs(Pb, A, D, inv, pi, si)
        bound = np.sqrt(np.minimum.reduceat(d2, np.concatenate([[0], np.cumsum(count[g0])[:-1]])))
        # every block that may hold a point as close: the exact search over their segments,
        # pairs in (point, segment) order so the first least distance is the brute force's
        ci, cg = np.nonzero(lower <= (bound * (1.0 + 1e-9) + 1e-12)[:, None])
        pi = np.repeat(ci, count[cg])
        si = _expand(first[cg], count[cg])
        d2, u = _pairs(Pb, A, D, inv, pi, si)
        group = np.concatenate([[0], np.nonzero(np.diff(pi))[0] + 1])
        best = np.minimum.reduceat(d2, group)
        at = np.nonzero(d2 == np.repeat(best, np.diff(np.append(group, d2.size))))[0]
        firsts = at[np.concatenate([[True], pi[at[1:]] != pi[at[:-1]]])]
        k, uk = si[firsts], u[firsts]
        seg[lo:hi] = k
        dist[lo:hi] = np.sqrt(d2[firsts])
        closest[lo:hi] = A[k] + uk[:, None] * D[k]
        arc[lo:hi] = cum[k] + uk * seg_len[k]
    return ClosestPoints(distance=dist, point=closest, segment=seg, arc_length=arc)


def _compiled_search(P: np.ndarray, V: np.ndarray, compiled: bool | None):
    """The compiled closest-segment search (:mod:`snakecli.core.kernels.polyline`) for 3-D, finite
    points and path: ``compiled`` None where numba runs in this process already (``simulate``'s
    cable inverse started it; starting it for the search alone costs more than the search), True
    wherever numba works, False never; else None."""
    from snakecli.core import kernels

    if compiled is False or P.ndim != 2 or P.shape[1] != 3 or (compiled is None and not kernels.worth(0.0)):
        return None
    if not (np.isfinite(P).all() and np.isfinite(V).all()):
        return None
    return kernels.compiled("polyline", "closest")


def _expand(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Concatenated ranges first[i] .. first[i] + count[i] − 1."""
    total = int(count.sum())
    offsets = np.repeat(np.cumsum(count) - count, count)
    return np.repeat(first, count) + (np.arange(total) - offsets)


@dataclass(frozen=True)
class ContourError:
    """Contour errors of N points against a polyline (see the module docstring).

    Attributes:
        closest: the closest points (distance = the contour error, mm).
        vector: (N, 3) mm, point minus its closest point.
        in_plane: (N,) mm ≥ 0; out_of_plane: (N,) mm signed along the plane's normal (both NaN
            without a plane).
    """

    closest: ClosestPoints
    vector: np.ndarray
    in_plane: np.ndarray
    out_of_plane: np.ndarray


def contour_error(points: np.ndarray, polyline: np.ndarray, normal: np.ndarray | None) -> ContourError:
    """Contour error of ``points`` (N, 3) against ``polyline`` (M, 3), split by the unit ``normal``
    (3,) of the path's plane into in-plane and out-of-plane parts (NaN when ``normal`` is None).

    >>> V = np.array([[0., 0, 0], [10, 0, 0]])
    >>> c = contour_error(np.array([[5., 3, 4]]), V, np.array([0., 0, 1]))
    >>> float(c.closest.distance[0]), float(c.in_plane[0]), float(c.out_of_plane[0])
    (5.0, 3.0, 4.0)
    """
    P = np.asarray(points, dtype=float)
    cp = point_to_polyline(P, polyline)
    vec = P - cp.point
    if normal is None:
        nan = np.full(P.shape[0], np.nan)
        return ContourError(cp, vec, nan, nan.copy())
    n = np.asarray(normal, dtype=float)
    out = vec @ n
    inp = np.linalg.norm(vec - out[:, None] * n, axis=1)
    return ContourError(cp, vec, inp, out)


def point_at_arc_length(polyline: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (K, D) at arc lengths ``s`` (K,) mm along ``polyline`` (M, D), clamped to its ends."""
    V = np.asarray(polyline, dtype=float)
    cum = cumulative_length(V)
    s = np.clip(np.asarray(s, dtype=float), 0.0, cum[-1])
    return np.stack([np.interp(s, cum, V[:, d]) for d in range(V.shape[1])], axis=1)
