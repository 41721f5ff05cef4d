"""Registration of a tracker recording (tracker frame) to the desired path (robot frame).

The recipe (README, "Tracker", "Registration"):

1. keep the recorded points of the path phase (after the lead-in, using the trial's timing);
2. SVD plane of those points and of the desired path; turn the recording's plane onto the path's;
3. the in-plane angle from step directions ~``step_s`` apart compared with the planned steps at
   the same trial times (single-sample steps are swamped by noise); the normal's sign is the one
   whose steps agree best (a mirrored traversal does not); translation from matched centroids;
4. refine over SE(3) with ``scipy.optimize.least_squares``: residual = point-to-polyline distance,
   ``soft_l1`` loss;
5. symmetry: the path may look the same under 90° turns about its normal and under flips (a square
   does; the turns are about the path's centroid by arc length, the flips about its first side's
   direction). Each such copy of the solution is refined too — unless the copy's motion maps the
   path onto itself, which makes the copy a minimum already — and the one that agrees best with the
   trial's timing (RMS of ‖q(t) − r(t)‖ against the whole planned trajectory, lead-in included,
   which also tells the side of the plane the robot came from) is kept; the shape alone never
   decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar
from scipy.spatial.transform import Rotation

from snakecli.core.evaluation.polyline import PreparedPolyline, point_to_polyline
from snakecli.core.evaluation.reference import Reference
from snakecli.core.evaluation.rigid import Rigid, fit_plane, kabsch, rotation_about
from snakecli.errors import EvaluationError

#: Fewest path-phase points a registration accepts.
MIN_POINTS = 10


@dataclass(frozen=True)
class Candidate:
    """One symmetric start of the refinement: ``label`` (e.g. ``turn 90°``, ``flip + turn 0°``),
    contour RMS (mm) after refining, and RMS (mm) of the time-based error against the plan."""

    label: str
    contour_rms_mm: float
    timing_rms_mm: float
    transform: Rigid


@dataclass(frozen=True)
class Registration:
    """Result of :func:`register`.

    Attributes:
        robot_from_tracker: the transform found.
        time_offset_s: refined offset, ``t_trial = t_recording − time_offset_s``.
        contour_rms_mm: RMS point-to-path distance of the path-phase points after registration.
        timing_rms_mm: RMS of ‖q(t) − r(t)‖ against the whole planned trajectory (lead-in too).
        points_used: path-phase points used.
        candidates: every symmetric start tried, the chosen one first.
    """

    robot_from_tracker: Rigid
    time_offset_s: float
    contour_rms_mm: float
    timing_rms_mm: float
    points_used: int
    candidates: tuple[Candidate, ...]


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3, 3) turning unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = np.linalg.norm(v)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        return Rotation.from_rotvec(perp / np.linalg.norm(perp) * np.pi).as_matrix()
    return Rotation.from_rotvec(v / s * np.arctan2(s, c)).as_matrix()


def step_pairs(t: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), j the first sample at least ``step_s`` after i (K,), (K,)."""
    j = np.searchsorted(t, t + step_s)
    keep = j < t.size
    i = np.nonzero(keep)[0]
    return i, j[keep]


def initial_guess(p: np.ndarray, t: np.ndarray, reference: Reference, *, step_s: float = 1.0) -> Rigid:
    """Initial robot_from_tracker from planes, step directions and matched centroids.

    Args:
        p: (N, 3) recorded path-phase points, tracker frame, mm.
        t: (N,) their trial times, s.
    """
    r = reference.position_at(t)
    i, j = step_pairs(t, step_s)
    if i.size < 3:
        raise EvaluationError(f"too few points {step_s:g} s apart to find the path's orientation")
    d_rec = p[j] - p[i]
    d_ref = reference.position_at(t[j]) - r[i]
    plane_rec = fit_plane(p)
    plane_ref = reference.path_plane()
    if plane_ref.is_planar() and plane_rec.is_planar(ratio=0.5):
        best = None
        for sign in (1.0, -1.0):
            R0 = _rotation_between(plane_rec.normal, sign * plane_ref.normal)
            a = d_rec @ R0.T
            n = plane_ref.normal
            dot = np.einsum("ij,ij->i", a, d_ref)
            crs = np.cross(a, d_ref) @ n
            resultant = np.hypot(crs.sum(), dot.sum())
            weight = np.sum(np.linalg.norm(a, axis=1) * np.linalg.norm(d_ref, axis=1))
            quality = resultant / weight if weight > 0 else 0.0
            angle = float(np.arctan2(crs.sum(), dot.sum()))
            R = Rotation.from_rotvec(n * angle).as_matrix() @ R0
            if best is None or quality > best[0]:
                best = (quality, R)
        R = best[1]
    else:
        R = kabsch(d_rec, d_ref).rotation
    t_vec = r.mean(axis=0) - R @ p.mean(axis=0)
    return Rigid(R, t_vec)


#: losses :func:`refine` minimises itself (others go to :func:`refine_least_squares`)
_OWN_LOSSES = ("soft_l1", "linear")


def robust_cost(d: np.ndarray, loss: str, f_scale_mm: float) -> float:
    """Σ ρ of the distances d (N,) mm as ``scipy.optimize.least_squares`` counts it (without its ½):
    soft_l1 ρ = 2 f² (√(1 + (d/f)²) − 1), linear ρ = d²."""
    if loss == "linear":
        return float(np.dot(d, d))
    f2 = f_scale_mm * f_scale_mm
    return float(2.0 * f2 * np.sum(np.sqrt(1.0 + d * d / f2) - 1.0))


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector w (3,) rad (Rodrigues; series below 1e-8 rad)."""
    a = float(np.sqrt(w @ w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (np.sin(a) / a) * K + ((1.0 - np.cos(a)) / (a * a)) * (K @ K)


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (N, 3) arrays into ``out`` (``np.cross`` without its per-call set-up)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def refine(p: np.ndarray, waypoints: np.ndarray, start: Rigid, *, loss: str = "soft_l1",
           f_scale_mm: float = 0.5, max_nfev: int = 200) -> Rigid:
    """Robust SE(3) fit of points (N, 3) to the polyline ``waypoints`` (M, 3) from ``start``:
    the transform minimising Σ ρ(dᵢ) (:func:`robust_cost`; dᵢ the point-to-polyline distance,
    ``f_scale_mm`` the soft_l1 knee in mm).

    Levenberg–Marquardt on the reweighted normal equations: each iteration linearises about the
    current points q (a rotation δω about their centroid c and a translation δt: ∂dᵢ/∂(δω, δt) =
    ((qᵢ − c) × nᵢ, nᵢ), nᵢ the unit vector from the closest point), takes the gradient
    g = Jᵀ ρ'·d and the curvature H = Jᵀ (ρ' + 2ρ''d²) J of the loss (soft_l1: ρ' = (1 + (dᵢ/f)²)^(−½),
    ρ' + 2ρ''d² = (1 + (dᵢ/f)²)^(−3/2), the scaling ``least_squares`` applies too; linear: 1),
    solves (H + μ diag H) δ = −g, and keeps a step only if it lowers the cost (else μ × 10): Newton's
    method with the curvature of the distances themselves (ρ'·d·∇²d, and the rotation's), which
    a Gauss–Newton step leaves out (for points beyond the knee, where the loss is nearly linear,
    that term is most of the curvature: without it the iterations only halve the error). Stops
    when a kept step moves no point by more than 1e-8 mm, the cost falls by less than 1e-8 of
    itself (``least_squares``' own ftol; convergence is quadratic, so the cost is then within
    ~1e-12 of its minimum), the model promises less than 1e-13 of it, or after ``max_nfev``
    distance evaluations; an undamped step the model promises less than 1e-8 of the cost for is
    taken without evaluating it, and is the last. The same minimum as ``scipy.optimize.least_squares``
    (:func:`refine_least_squares`, which the tests hold it to) in 3–5 distance evaluations instead
    of ~16 trust-region iterations: the seven symmetric copies of a square are refined for each
    recording, and that loop was 85 % of ``snake evaluate``'s time per recording.
    """
    if loss not in _OWN_LOSSES:
        return refine_least_squares(p, waypoints, start, loss=loss, f_scale_mm=f_scale_mm, max_nfev=max_nfev)
    p = np.asarray(p, dtype=float)
    W = np.asarray(waypoints, dtype=float)
    R = np.array(start.rotation, dtype=float)
    t = np.array(start.translation, dtype=float)
    f2 = f_scale_mm * f_scale_mm
    eye = np.eye(3)

    path = PreparedPolyline(W)

    def distances(q: np.ndarray):
        cp = path.closest(q)
        d = cp.distance
        n = (q - cp.point) / np.where(d > 0, d, 1.0)[:, None]  # 0 where a point lies on the path
        return d, n, cp, robust_cost(d, loss, f_scale_mm)

    def newton(q: np.ndarray, d: np.ndarray, n: np.ndarray, cp) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Gradient g (6,) and Hessian H (6, 6) of the cost (halved) in δ = (δω, δt) at q."""
        c = q.mean(axis=0)
        v = q - c
        if loss == "linear":
            s1, kappa = np.ones_like(d), np.ones_like(d)
        else:
            s1 = 1.0 / np.sqrt(1.0 + d * d / f2)  # ρ'  (cost ρ(d²) = 2f²(√(1 + d²/f²) − 1), halved)
            kappa = s1 * s1 * s1  # ρ' + 2ρ''d²
        a = np.empty((q.shape[0], 6))  # ∂d/∂δ (N, 6) = (v × n, n)
        _cross(v, n, a[:, :3])
        a[:, 3:] = n
        g = a.T @ (s1 * d)
        H = a.T @ (a * kappa[:, None])
        # ρ'·d·∇²d: d's curvature is (I − nnᵀ − uuᵀ)/d inside a segment (u its direction), (I − nnᵀ)/d
        # at a vertex; through q = exp(δω)(q − c) + c + δt, ∂q/∂δ = [−[v]×, I]
        u = path.tangents(cp)
        # Σ Mᵀ P M with P = ρ'(I − nnᵀ − uuᵀ), M = [−[v]×, I], in closed form ((N, 3) arrays only):
        # rotation block ρ'(|v|²I − vvᵀ − (v×n)(v×n)ᵀ − (v×u)(v×u)ᵀ), coupling ρ'([v]× − (v×n)nᵀ −
        # (v×u)uᵀ), translation block ρ'(I − nnᵀ − uuᵀ), each summed over the points
        vn, vu = a[:, :3], _cross(v, u, np.empty_like(v))
        w = s1[:, None]
        sv = (w * v).sum(axis=0)
        rt = np.array([[0.0, -sv[2], sv[1]], [sv[2], 0.0, -sv[0]], [-sv[1], sv[0], 0.0]])
        rt -= (w * vn).T @ n + (w * vu).T @ u
        H[:3, :3] += float(s1 @ np.einsum("ij,ij->i", v, v)) * eye - (w * v).T @ v - (w * vn).T @ vn - (w * vu).T @ vu
        H[:3, 3:] += rt
        H[3:, :3] += rt.T
        H[3:, 3:] += float(s1.sum()) * eye - (w * n).T @ n - (w * u).T @ u
        # the rotation's own curvature: q ≈ v + δω×v + ½ δω×(δω×v), against the gradient ρ'·d·n
        gn = n * (s1 * d)[:, None]
        gv = gn.T @ v
        H[:3, :3] += 0.5 * (gv + gv.T) - np.trace(gv) * eye
        return g, H, c, v

    q = p @ R.T + t
    d, n, cp, cost = distances(q)
    nfev, mu = 1, 1e-6
    while nfev < max_nfev:
        g, H, c, v = newton(q, d, n, cp)
        dH = np.maximum(np.abs(np.diag(H)), 1e-300)
        reach = float(np.sqrt(np.max(np.einsum("ij,ij->i", v, v)))) if v.size else 0.0
        kept = False
        while nfev < max_nfev:
            try:
                delta = np.linalg.solve(H + mu * np.diag(dH), -g)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            # the decrease the quadratic model promises (of the halved cost): none worth a look → done;
            # below least_squares' ftol (1e-8 of the cost) → take this last step unchecked and stop
            promised = -(g @ delta + 0.5 * delta @ H @ delta)
            if promised <= 1e-13 * cost:
                break
            dR = _rotvec_matrix(delta[:3])
            if promised <= 0.5e-8 * cost and mu < 1e-3:
                R, t = dR @ R, dR @ (t - c) + c + delta[3:]
                return Rigid(R, t)
            q_new = v @ dR.T + c + delta[3:]
            d_new, n_new, cp_new, cost_new = distances(q_new)
            nfev += 1
            if cost_new <= cost:
                kept = True
                break
            mu = max(mu * 10.0, 1e-6)
            if mu > 1e12:
                break
        if not kept:
            break
        R, t = dR @ R, dR @ (t - c) + c + delta[3:]
        moved = float(np.sqrt(delta[:3] @ delta[:3])) * reach + float(np.sqrt(delta[3:] @ delta[3:]))
        fell = cost - cost_new
        q, d, n, cp, cost = q_new, d_new, n_new, cp_new, cost_new
        mu *= 0.1
        if moved <= 1e-8 or fell <= 1e-8 * max(cost, 1e-300):
            break
    return Rigid(R, t)


def refine_least_squares(p: np.ndarray, waypoints: np.ndarray, start: Rigid, *, loss: str = "soft_l1",
           f_scale_mm: float = 0.5, max_nfev: int = 200) -> Rigid:
    """:func:`refine` by ``scipy.optimize.least_squares`` (trust-region reflective): the oracle of
    the tests, and the route for a loss :func:`refine` does not have.

    The update is a rotation about the points' transformed centroid and a translation, so the
    six parameters are decoupled; ``f_scale_mm`` is the soft_l1 knee (mm).
    """
    q0 = start.apply(p)
    c = q0.mean(axis=0)
    q0c = q0 - c

    cache: dict[str, np.ndarray] = {}

    def evaluate(x: np.ndarray) -> None:
        if "x" in cache and np.array_equal(cache["x"], x):
            return
        rv = q0c @ Rotation.from_rotvec(x[:3]).as_matrix().T
        cp = point_to_polyline(rv + c + x[3:], waypoints)
        diff = rv + c + x[3:] - cp.point
        d = cp.distance
        n = np.where(d[:, None] > 0, diff / np.where(d > 0, d, 1.0)[:, None], 0.0)
        cache.update(x=x.copy(), d=d, jac=np.hstack([np.cross(rv, n), n]))

    def resid(x: np.ndarray) -> np.ndarray:
        evaluate(x)
        return cache["d"]

    def jac(x: np.ndarray) -> np.ndarray:
        # d(distance)/d(rotation vector) taken at the current rotation (the exact derivative
        # differs by an invertible factor, so the stationary points are the same)
        evaluate(x)
        return cache["jac"]

    scale = max(float(np.sqrt(np.mean(np.sum(q0c ** 2, axis=1)))), 1.0)
    res = least_squares(resid, np.zeros(6), jac=jac, loss=loss, f_scale=f_scale_mm, max_nfev=max_nfev,
                        x_scale=np.array([1.0 / scale] * 3 + [1.0] * 3), method="trf")
    dR = Rotation.from_rotvec(res.x[:3]).as_matrix()
    delta = Rigid(dR, c - dR @ c + res.x[3:])
    return delta.compose(start)


def timing_rms(q: np.ndarray, t: np.ndarray, reference: Reference) -> float:
    """RMS (mm) of ‖q_i − r(t_i)‖ for robot-frame points q (N, 3) at trial times t (N,)."""
    d = q - reference.position_at(t)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def refine_time_offset(q: np.ndarray, t_rec: np.ndarray, reference: Reference, offset: float,
                       *, window_s: float = 0.5) -> float:
    """Offset (s) within ``offset ± window_s`` minimising the time-based error of q (N, 3)."""
    res = minimize_scalar(lambda o: timing_rms(q, t_rec - o, reference),
                          bounds=(offset - window_s, offset + window_s), method="bounded",
                          options={"xatol": 1e-4})
    return float(res.x) if res.fun <= timing_rms(q, t_rec - offset, reference) else float(offset)


def symmetry_frame(waypoints: np.ndarray, plane) -> tuple[np.ndarray, np.ndarray]:
    """The centre and the in-plane flip axis the symmetric copies turn about: the polyline's
    centroid by arc length (a closed square's centre exactly) and its first segment's direction in
    the plane (a mirror axis of a square through that centre); the plane's first axis where the
    first segment is normal to the plane."""
    V = np.asarray(waypoints, dtype=float)
    seg = np.linalg.norm(np.diff(V, axis=0), axis=1)
    centre = ((V[:-1] + V[1:]) / 2 * seg[:, None]).sum(axis=0) / seg.sum() if seg.sum() > 0 else plane.centroid
    side = V[1] - V[0] if V.shape[0] > 1 else plane.axes[0]
    side = side - np.dot(side, plane.normal) * plane.normal
    n = np.linalg.norm(side)
    return centre, (side / n if n > 1e-9 else plane.axes[0])


#: the fractions of each segment at which :func:`maps_onto_itself` compares a polyline with its image
_ON_PATH_FRACTIONS = np.linspace(0.0, 1.0, 7)


def maps_onto_itself(path: PreparedPolyline, sym: Rigid, tol_mm: float = 1e-6) -> bool:
    """Whether the rigid motion ``sym`` maps the polyline onto itself as a set of points (each
    segment's image lies on the polyline and each segment on the image, checked at 7 points a
    segment to ``tol_mm``)."""
    V = path.vertices
    if V.shape[0] < 2:
        return True
    W = sym.apply(V)
    f = _ON_PATH_FRACTIONS[:, None, None]
    on_image = (W[:-1] + f * (W[1:] - W[:-1])).reshape(-1, 3)
    on_path = (V[:-1] + f * (V[1:] - V[:-1])).reshape(-1, 3)
    return (float(path.closest(on_image).distance.max()) <= tol_mm
            and float(point_to_polyline(on_path, W).distance.max()) <= tol_mm)


def register(t_rec: np.ndarray, p_rec: np.ndarray, reference: Reference, *, time_offset_s: float = 0.0,
             step_s: float = 1.0, loss: str = "soft_l1", f_scale_mm: float = 0.5, turns: int = 4,
             flips: bool = True, max_nfev: int = 200, time_window_s: float = 0.5) -> Registration:
    """Register a recording to the reference's desired path; see the module docstring.

    Args:
        t_rec: (N,) s on the recording's clock; ``t_trial = t_rec − time_offset_s``.
        p_rec: (N, 3) mm, tracker frame, good points only.
        reference: planned trajectory and desired path (robot frame).
        turns: number of rotational symmetry copies tried about the path normal (4 for a
            square; 1 tries none). flips: also try the copies turned over (180° about an
            in-plane axis).
        time_window_s: the offset is refined within ± this after registration.
    """
    t_rec = np.asarray(t_rec, dtype=float)
    p_rec = np.asarray(p_rec, dtype=float)
    t_trial = t_rec - time_offset_s
    sel = reference.on_path(t_trial)
    if np.count_nonzero(sel) < MIN_POINTS:
        raise EvaluationError(
            f"only {np.count_nonzero(sel)} recorded points fall on the path phase of the trial "
            f"(need {MIN_POINTS}); check the time alignment or --time-offset"
        )
    p, ts = p_rec[sel], t_trial[sel]
    # timing is judged on the whole planned trajectory (lead-in included): the lead-in tells
    # the side of the plane the robot came from, which the square alone cannot
    span = (t_trial >= reference.t[0]) & (t_trial <= reference.t[-1])
    pw, tw = p_rec[span], t_trial[span]
    start = initial_guess(p, ts, reference, step_s=step_s)
    base = refine(p, reference.waypoints, start, loss=loss, f_scale_mm=f_scale_mm, max_nfev=max_nfev)
    plane = reference.path_plane()
    centre, flip_axis = symmetry_frame(reference.waypoints, plane)
    copies: list[tuple[str, Rigid, Rigid]] = []  # (label, the symmetry, the copy of the solution)
    for flip in ((False, True) if flips else (False,)):
        for k in range(max(turns, 1)):
            if not flip and k == 0:
                continue
            sym = rotation_about(plane.normal, 2 * np.pi * k / max(turns, 1), centre)
            if flip:
                sym = sym.compose(rotation_about(flip_axis, np.pi, centre))
            label = ("flip + " if flip else "") + f"turn {360 * k // max(turns, 1)}°"
            copies.append((label, sym, sym.compose(base)))
    candidates = []
    path = PreparedPolyline(reference.waypoints)
    r_w = reference.position_at(tw)  # the planned points the timing of every candidate is judged against

    def judged(label: str, tr: Rigid) -> Candidate:
        contour = float(np.sqrt(np.mean(path.closest(tr.apply(p)).distance ** 2)))
        d = tr.apply(pw) - r_w
        return Candidate(label, contour, float(np.sqrt(np.mean(np.sum(d * d, axis=1)))), tr)

    candidates.append(judged("found", base))
    for label, sym, tr in copies:
        # the copy by a symmetry of the path itself is a minimum already: the image of a minimum of
        # the distances to the path is a minimum of the distances to the path's image, the path
        if not maps_onto_itself(path, sym):
            tr = refine(p, reference.waypoints, tr, loss=loss, f_scale_mm=f_scale_mm, max_nfev=max_nfev)
        candidates.append(judged(label, tr))
    candidates.sort(key=lambda c: c.timing_rms_mm)
    chosen = candidates[0].transform
    q_all = chosen.apply(p_rec)
    offset = refine_time_offset(q_all[span], t_rec[span], reference, time_offset_s, window_s=time_window_s)
    return Registration(
        robot_from_tracker=chosen,
        time_offset_s=offset,
        contour_rms_mm=candidates[0].contour_rms_mm,
        timing_rms_mm=timing_rms(q_all[span], t_rec[span] - offset, reference),
        points_used=int(np.count_nonzero(sel)),
        candidates=tuple(candidates),
    )
