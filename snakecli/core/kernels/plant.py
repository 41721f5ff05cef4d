"""The plant's equilibrium per drive sample, as compiled kernels (see the package docstring).

The same maths as the numpy modules that stay its oracle in the tests, one sample at a time in
small work arrays instead of (M, n, m) temporaries:

* :func:`_statics`: :func:`snakecli.core.statics.statics` — the crossings of
  :mod:`snakecli.core.cable_statics` (only those a cable makes: ``cross``), tensions (never
  negative; the taut set), capstan factors, the frames and gravity of
  :mod:`snakecli.core.plant_kinematics`, the force residual F = J_Lᵀ T − τ_g, the response
  J_fᵀ K Δ̇, the energy and the Hessian H = J_fᵀ K J_L + Σ T ∇²L + ∇²V;
* :func:`newton`: :func:`snakecli.core.equilibrium.solve` — Newton with H's eigenvalues floored at
  their magnitude, the step cap, the backtracking line search on the energy (‖F‖² with friction)
  and the full step where the taut set holds, per sample;
* :func:`chord`: the chord-Newton correction of every sample of
  :func:`snakecli.core.plant_sim.plant_motion` (H⁻¹ interpolated between the coarse neighbours);
* :func:`statics_h`: tensions, force, Hessian and response of a batch (stability checks, rates);
* :func:`tip_motion`: the tool point and its velocity on the plant's geometry.

The plant enters as one tuple of arrays (:func:`pack`), in the layout of
:class:`~snakecli.core.plant_model.PlantModel` except ``forms``, transposed to (n, m, 9). A status
per sample reports what the numpy code raises: 0 solved, 1 no convergence, 2 non-finite forces.
"""

from __future__ import annotations

import math

import numpy as np

from snakecli.core.kernels import kernel

#: kg·mm²/s² → N·mm (as :data:`snakecli.core.plant_model.KG_MM2_S2_TO_N_MM`)
G_UNITS = 1e-3
#: a cable within this of its unstretched length counts as taut, mm (as ``cable_statics.TAUT_TOLERANCE``)
TAUT_TOLERANCE = 1e-12


def c64(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, writable array of ``dtype`` (a read-only or strided view is another
    type to numba: a new compilation), copied only when it is not one already."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def pack(pm) -> tuple:
    """The kernels' view of a :class:`~snakecli.core.plant_model.PlantModel`: a tuple of float64
    arrays (forms (n, 9, m), k_const, ell0, cross (n, m), hole_xy (2, m), d1, spacing, tool,
    stiffness, pretension, zero_offset, gravity, mass, com, [d₂, base, tip mass, μ, bilateral,
    gravity on]) and ``span`` (n, 2) int64: the cables from span[i, 0] to span[i, 1] − 1 hold every
    crossing of joint i (the loops run over them only)."""
    f = c64
    scal = np.array([pm.d2, pm.base, pm.tip_mass, pm.mu, 1.0 if pm.bilateral else 0.0, 1.0 if pm.has_gravity else 0.0])
    return (f(pm.forms), f(pm.k_const), f(pm.ell0), f(pm.cross), f(pm.hole_xy), f(pm.d1),
            f(np.reshape(pm.spacing, -1)), f(pm.tool), f(pm.stiffness), f(pm.pretension), f(pm.zero_offset),
            f(pm.gravity), f(pm.mass), f(pm.com), scal, spans(pm.cross))


def spans(cross: np.ndarray) -> np.ndarray:
    """(n, 2) int64: the first and one past the last cable crossing each joint (0, 0 for none)."""
    out = np.zeros((cross.shape[0], 2), dtype=np.int64)
    for i, row in enumerate(np.asarray(cross) != 0):
        on = np.nonzero(row)[0]
        if on.size:
            out[i] = on[0], on[-1] + 1
    return out


@kernel
def _work(n, m):
    """Scratch of one sample: R and its derivatives per joint (n, 6, 9), the crossings ℓ, ∂ℓ, ∂²ℓ and
    capstan factors (n, m) each, frames (rot (n, 3, 3), centres (n, 3), axes (2n, 3), tool (3,)),
    mass moments (n, 3), length changes and stretches (m,), gravity torques (2n,), two 3 × 3 frames."""
    return (np.empty((n, 6, 9)), np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m)),
            np.zeros((n, m)), np.zeros((n, m)), np.ones((n, m)), np.empty((n, 3, 3)), np.empty((n, 3)),
            np.empty((2 * n, 3)), np.empty(3), np.empty((n, 3)), np.empty(m), np.empty(m), np.empty(2 * n),
            np.empty((3, 3)), np.empty((3, 3)))


@kernel
def _rotation_forms(a, b, order, R):
    """Rows of R (6, 9): vec(Ry(α)Rx(β)) row-major, then ∂α, ∂β (order ≥ 1), ∂αα, ∂αβ, ∂ββ (order 2)."""
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
    R[0, 0], R[0, 1], R[0, 2], R[0, 3], R[0, 4], R[0, 5], R[0, 6], R[0, 7], R[0, 8] = \
        ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb
    R[1, 0], R[1, 1], R[1, 2], R[1, 3], R[1, 4], R[1, 5], R[1, 6], R[1, 7], R[1, 8] = \
        -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb
    R[2, 0], R[2, 1], R[2, 2], R[2, 3], R[2, 4], R[2, 5], R[2, 6], R[2, 7], R[2, 8] = \
        0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb
    if order >= 2:
        R[3, 0], R[3, 1], R[3, 2], R[3, 3], R[3, 4], R[3, 5], R[3, 6], R[3, 7], R[3, 8] = \
            -ca, -sasb, -sacb, 0.0, 0.0, 0.0, sa, -casb, -cacb
        R[4, 0], R[4, 1], R[4, 2], R[4, 3], R[4, 4], R[4, 5], R[4, 6], R[4, 7], R[4, 8] = \
            0.0, cacb, -casb, 0.0, 0.0, 0.0, 0.0, -sacb, sasb
        R[5, 0], R[5, 1], R[5, 2], R[5, 3], R[5, 4], R[5, 5], R[5, 6], R[5, 7], R[5, 8] = \
            0.0, -sasb, -sacb, 0.0, -cb, sb, 0.0, -casb, -cacb


@kernel
def _frames(model, ws, th):
    """Frames on the plant's geometry (``plant_kinematics.frames``) into ``ws`` from the rotations in it."""
    spacing, toolv, sc = model[6], model[7], model[14]
    Rk, rot, cen, axis, tool = ws[0], ws[8], ws[9], ws[10], ws[11]
    n = Rk.shape[0]
    C, Cn = ws[16], ws[17]
    for r in range(3):
        for s in range(3):
            C[r, s] = 1.0 if r == s else 0.0
    c0, c1, c2 = 0.0, 0.0, sc[1]
    for i in range(n):
        for r in range(3):
            axis[2 * i, r] = C[r, 1]
        for r in range(3):
            for s in range(3):
                Cn[r, s] = C[r, 0] * Rk[i, 0, s] + C[r, 1] * Rk[i, 0, 3 + s] + C[r, 2] * Rk[i, 0, 6 + s]
        for r in range(3):
            for s in range(3):
                C[r, s] = Cn[r, s]
                rot[i, r, s] = Cn[r, s]
        cen[i, 0], cen[i, 1], cen[i, 2] = c0, c1, c2
        for r in range(3):
            axis[2 * i + 1, r] = C[r, 0]
        if i < n - 1:
            c0 += spacing[i] * C[0, 2]
            c1 += spacing[i] * C[1, 2]
            c2 += spacing[i] * C[2, 2]
    tool[0] = c0 + (C[0, 0] * toolv[0] + C[0, 1] * toolv[1] + C[0, 2] * toolv[2])
    tool[1] = c1 + (C[1, 0] * toolv[0] + C[1, 1] * toolv[1] + C[1, 2] * toolv[2])
    tool[2] = c2 + (C[2, 0] * toolv[0] + C[2, 1] * toolv[1] + C[2, 2] * toolv[2])


@kernel
def _gravity(model, ws, want_energy):
    """Mass moments, gravity torques (into ``ws``) and the gravity energy V (returned, if wanted)."""
    g, mass, com, sc = model[11], model[12], model[13], model[14]
    rot, cen, axis, tool, Rm, tau = ws[8], ws[9], ws[10], ws[11], ws[12], ws[15]
    n = cen.shape[0]
    tip_mass = sc[2]
    S0, S1, S2 = tip_mass * tool[0], tip_mass * tool[1], tip_mass * tool[2]
    Msum = tip_mass
    for i in range(n - 1, -1, -1):
        p0 = cen[i, 0] + com[i] * rot[i, 0, 2]
        p1 = cen[i, 1] + com[i] * rot[i, 1, 2]
        p2 = cen[i, 2] + com[i] * rot[i, 2, 2]
        S0 += mass[i] * p0
        S1 += mass[i] * p1
        S2 += mass[i] * p2
        Msum += mass[i]
        Rm[i, 0] = S0 - Msum * cen[i, 0]
        Rm[i, 1] = S1 - Msum * cen[i, 1]
        Rm[i, 2] = S2 - Msum * cen[i, 2]
    for i in range(n):
        x0 = Rm[i, 1] * g[2] - Rm[i, 2] * g[1]  # R × g
        x1 = Rm[i, 2] * g[0] - Rm[i, 0] * g[2]
        x2 = Rm[i, 0] * g[1] - Rm[i, 1] * g[0]
        for a in (2 * i, 2 * i + 1):
            tau[a] = G_UNITS * (axis[a, 0] * x0 + axis[a, 1] * x1 + axis[a, 2] * x2)
    if want_energy:
        return -G_UNITS * (S0 * g[0] + S1 * g[1] + S2 * g[2])
    return 0.0


@kernel
def _gravity_hessian(model, ws, H):
    """H += ∇²V: −ω_a·((ω_b × R_b) × g) for a ≤ b, mirrored."""
    g = model[11]
    axis, Rm = ws[10], ws[12]
    n2 = axis.shape[0]
    for b in range(n2):
        R0, R1, R2 = Rm[b // 2, 0], Rm[b // 2, 1], Rm[b // 2, 2]
        w0 = axis[b, 1] * R2 - axis[b, 2] * R1
        w1 = axis[b, 2] * R0 - axis[b, 0] * R2
        w2 = axis[b, 0] * R1 - axis[b, 1] * R0
        q0 = w1 * g[2] - w2 * g[1]
        q1 = w2 * g[0] - w0 * g[2]
        q2 = w0 * g[1] - w1 * g[0]
        for a in range(b + 1):
            x = -G_UNITS * (axis[a, 0] * q0 + axis[a, 1] * q1 + axis[a, 2] * q2)
            H[a, b] += x
            if a < b:
                H[b, a] += x


@kernel
def _statics(model, ws, th, dl, dirn, rate, order, want_energy, want_rate, T, taut, F, resp, H):
    """The statics of one sample θ (2n,), Δ (m,): T, taut (m,), F (2n,), with ``want_rate`` the response
    (2n,) for Δ̇ ``rate``, with ``order`` 2 the Hessian H (2n, 2n); returns the energy (0 unless
    ``want_energy``)."""
    forms, kc, ell0, cross, hxy, d1 = model[0], model[1], model[2], model[3], model[4], model[5]
    kk, T0, z0, sc, span = model[8], model[9], model[10], model[14], model[15]
    Rk, ell, da, db, daa, dab, dbb, f = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6], ws[7]
    dL, x, tau = ws[13], ws[14], ws[15]
    n = kc.shape[0]
    m = kk.shape[0]
    d2, mu = sc[0], sc[3]
    bilateral = sc[4] != 0.0
    gravity = sc[5] != 0.0
    friction = mu > 0.0
    for c in range(m):
        dL[c] = 0.0
    for i in range(n):
        _rotation_forms(th[2 * i], th[2 * i + 1], order, Rk[i])
        R = Rk[i]
        lo, hi = span[i, 0], span[i, 1]
        # R's entries as scalars (entry 3 of R and its derivatives is 0, as entries 3-5 of R_α):
        # the loop over the cables is then free of loads that might alias its stores
        r0, r1, r2, r4, r5, r6, r7, r8 = R[0, 0], R[0, 1], R[0, 2], R[0, 4], R[0, 5], R[0, 6], R[0, 7], R[0, 8]
        a0, a1, a2, a6, a7, a8 = R[1, 0], R[1, 1], R[1, 2], R[1, 6], R[1, 7], R[1, 8]
        b1, b2, b4, b5, b7, b8 = R[2, 1], R[2, 2], R[2, 4], R[2, 5], R[2, 7], R[2, 8]
        Fi = forms[i]
        kci = kc[i]
        e0 = ell0[i]
        for c in range(lo, hi):
            f0, f1, f2, f4, f5, f6, f7, f8 = Fi[0, c], Fi[1, c], Fi[2, c], Fi[4, c], Fi[5, c], Fi[6, c], Fi[7, c], Fi[8, c]
            q0 = ((r0 * f0 + r1 * f1) + (r2 * f2 + r4 * f4)) + ((r5 * f5 + r6 * f6) + (r7 * f7 + r8 * f8))
            q1 = ((a0 * f0 + a1 * f1) + a2 * f2) + ((a6 * f6 + a7 * f7) + a8 * f8)
            q2 = ((b1 * f1 + b2 * f2) + b4 * f4) + ((b5 * f5 + b7 * f7) + b8 * f8)
            e = math.sqrt(max(-2.0 * q0 + kci, 1e-300))
            inv = 1.0 / e
            a_ = -(q1 * inv)
            b_ = -(q2 * inv)
            ell[i, c], da[i, c], db[i, c] = e, a_, b_
            dL[c] += (e - e0) * cross[i, c]
        if order >= 2:
            for c in range(lo, hi):
                fm = forms[i, :, c]
                inv = 1.0 / ell[i, c]
                a_, b_ = da[i, c], db[i, c]
                q3 = 0.0
                q4 = 0.0
                q5 = 0.0
                for e9 in range(9):
                    fe = fm[e9]
                    q3 += R[3, e9] * fe
                    q4 += R[4, e9] * fe
                    q5 += R[5, e9] * fe
                daa[i, c] = (q3 + a_ * a_) * -inv
                dab[i, c] = (q4 + a_ * b_) * -inv
                dbb[i, c] = (q5 + b_ * b_) * -inv
    for c in range(m):
        x[c] = dL[c] - z0[c] - dl[c]
        t = T0[c] + kk[c] * x[c]
        if not bilateral and t < 0.0:
            t = 0.0
        T[c] = t
        taut[c] = bilateral or T0[c] + kk[c] * (x[c] + TAUT_TOLERANCE) >= 0.0
    if friction:  # capstan factors: exp(−s μ Φ), Φ the bends from the motor to the crossing's proximal hole
        hx, hy = hxy[0], hxy[1]
        for c in range(m):
            before = 0.0
            for i in range(n):
                if cross[i, c] == 0.0:
                    f[i, c] = 1.0
                    continue
                R = Rk[i]
                rz_up = R[0, 6] * hx[c] + R[0, 7] * hy[c] + R[0, 8] * d2
                rez_um = R[0, 2] * hx[c] + R[0, 5] * hy[c] - R[0, 8] * d1[i]
                ca_ = min(1.0, max(-1.0, (rz_up + d1[i]) / ell[i, c]))
                cb_ = min(1.0, max(-1.0, (d2 - rez_um) / ell[i, c]))
                pa, pb = math.acos(ca_), math.acos(cb_)
                f[i, c] = math.exp(-dirn[c] * mu * (before + pa))
                before += pa + pb
    E = 0.0
    for a in range(2 * n):
        tau[a] = 0.0
    if gravity:
        _frames(model, ws, th)
        E = _gravity(model, ws, want_energy)
    for i in range(n):
        fa = 0.0
        fb = 0.0
        ra = 0.0
        rb = 0.0
        for c in range(span[i, 0], span[i, 1]):
            w = T[c] * cross[i, c] * f[i, c]
            fa += w * da[i, c]
            fb += w * db[i, c]
        if want_rate:
            for c in range(span[i, 0], span[i, 1]):
                wr = ((kk[c] if taut[c] else 0.0) * rate[c]) * cross[i, c] * f[i, c]
                ra += wr * da[i, c]
                rb += wr * db[i, c]
        F[2 * i] = fa - tau[2 * i]
        F[2 * i + 1] = fb - tau[2 * i + 1]
        if want_rate:
            resp[2 * i] = ra
            resp[2 * i + 1] = rb
    if want_energy:
        for c in range(m):
            if taut[c]:
                E += T[c] * T[c] / (2.0 * kk[c])
    if order >= 2:
        n2 = 2 * n
        for a in range(n2):
            for b in range(n2):
                H[a, b] = 0.0
        for c in range(m):
            if not taut[c]:
                continue
            kt = kk[c]
            for j in range(n):
                if cross[j, c] == 0.0:
                    continue
                kja = kt * da[j, c]
                kjb = kt * db[j, c]
                for i in range(n):
                    if cross[i, c] == 0.0:
                        continue
                    fa_ = da[i, c] * f[i, c]
                    fb_ = db[i, c] * f[i, c]
                    H[2 * i, 2 * j] += fa_ * kja
                    H[2 * i, 2 * j + 1] += fa_ * kjb
                    H[2 * i + 1, 2 * j] += fb_ * kja
                    H[2 * i + 1, 2 * j + 1] += fb_ * kjb
        for i in range(n):
            baa = 0.0
            bab = 0.0
            bbb = 0.0
            for c in range(m):
                if cross[i, c] == 0.0:
                    continue
                w = T[c] * f[i, c]
                baa += w * daa[i, c]
                bab += w * dab[i, c]
                bbb += w * dbb[i, c]
            H[2 * i, 2 * i] += baa
            H[2 * i, 2 * i + 1] += bab
            H[2 * i + 1, 2 * i] += bab
            H[2 * i + 1, 2 * i + 1] += bbb
        if gravity:
            _gravity_hessian(model, ws, H)
    return E


@kernel
def statics_h(model, theta, delta, dirs, rate, want_rate, T, taut, F, H, resp):
    """Tensions, taut set, force, Hessian and (``want_rate``) response at M poses, into the outputs."""
    M, n2 = theta.shape
    m = delta.shape[1]
    ws = _work(n2 // 2, m)
    for r in range(M):
        _statics(model, ws, theta[r], delta[r], dirs[r], rate[r], 2, False, want_rate, T[r], taut[r], F[r], resp[r],
                 H[r])


@kernel
def newton(model, delta, theta0, dirs, step_tol, max_it, max_step, quadratic, rtol, halvings,
           theta, T, F, lam_min, lam_max, iters, taut, excursion, status):
    """``equilibrium.solve`` sample by sample (module docstring): the outputs as its ``Equilibrium``;
    ``status`` 0 solved, 1 not converged in ``max_it`` iterations, 2 non-finite forces."""
    M, n2 = theta0.shape
    m = delta.shape[1]
    ws = _work(n2 // 2, m)
    friction = model[14][3] > 0.0
    Tw, tw, Fw, Hw, rw = np.empty(m), np.empty(m, dtype=np.bool_), np.empty(n2), np.empty((n2, n2)), np.empty(n2)
    T2, t2, F2 = np.empty(m), np.empty(m, dtype=np.bool_), np.empty(n2)
    Hs = np.empty((n2, n2))
    th = np.empty(n2)
    step = np.empty(n2)
    trial = np.empty(n2)
    y = np.empty(n2)
    for r in range(M):
        for j in range(n2):
            th[j] = theta0[r, j]
        lam_min[r] = math.nan
        lam_max[r] = math.nan
        iters[r] = 0
        status[r] = 1
        for _it in range(max_it):
            E = _statics(model, ws, th, delta[r], dirs[r], rw, 2, not friction, False, Tw, tw, Fw, rw, Hw)
            finite = True
            for a in range(n2):
                if not math.isfinite(Fw[a]):
                    finite = False
                for b in range(n2):
                    if not math.isfinite(Hw[a, b]):
                        finite = False
            if not finite:
                status[r] = 2
                break
            for a in range(n2):
                for b in range(n2):
                    Hs[a, b] = 0.5 * (Hw[a, b] + Hw[b, a]) if friction else Hw[a, b]
            lam, V = np.linalg.eigh(Hs)
            top = 0.0
            for j in range(n2):
                top = max(top, abs(lam[j]))
            lam_min[r], lam_max[r] = lam[0], lam[n2 - 1]
            pd = lam[0] > rtol * top
            for j in range(n2):
                s = 0.0
                for a in range(n2):
                    s += V[a, j] * Fw[a]
                y[j] = s / max(abs(lam[j]), 1e-6 * top)
            for a in range(n2):
                s = 0.0
                for j in range(n2):
                    s += V[a, j] * y[j]
                step[a] = -s
            if friction and pd:
                sol = np.linalg.solve(Hw, Fw)
                for a in range(n2):
                    step[a] = -sol[a]
            size = 0.0
            for a in range(n2):
                size = max(size, abs(step[a]))
            iters[r] += 1
            if size <= step_tol:  # stationary: the statics of the last iterate, one step before
                for a in range(n2):
                    th[a] += step[a]
                for c in range(m):
                    T[r, c] = Tw[c]
                    taut[r, c] = tw[c]
                for a in range(n2):
                    F[r, a] = Fw[a]
                status[r] = 0
                break
            scale = min(1.0, max_step / max(size, 1e-300))
            for a in range(n2):
                step[a] *= scale
            size = size * scale
            quick = pd and size <= quadratic
            slope = 0.0
            merit0 = 0.0
            for a in range(n2):
                slope += Fw[a] * step[a]
                merit0 += Fw[a] * Fw[a]
            if not friction:
                merit0 = E
            s = 1.0
            accepted = False
            for _h in range(halvings):
                for a in range(n2):
                    trial[a] = th[a] + s * step[a]
                E2 = _statics(model, ws, trial, delta[r], dirs[r], rw, 1, not friction, False, T2, t2, F2, rw, Hw)
                if friction:
                    merit = 0.0
                    for a in range(n2):
                        merit += F2[a] * F2[a]
                    ok = merit < merit0
                else:
                    ok = E2 <= merit0 + 1e-4 * s * slope + 1e-12 * abs(merit0)
                if quick and s == 1.0:
                    same = True
                    for c in range(m):
                        if t2[c] != tw[c]:
                            same = False
                    ok = ok or same
                ok = ok or s * size < step_tol
                if ok:
                    for a in range(n2):
                        th[a] = trial[a]
                    accepted = True
                    break
                s *= 0.5
            if not accepted:
                for a in range(n2):
                    th[a] += s * step[a]
        ex = 0.0
        for a in range(n2):
            theta[r, a] = th[a]
            ex = max(ex, abs(th[a] - theta0[r, a]))
        excursion[r] = ex


@kernel
def chord(model, th, thd, T, slack, rows, delta, rate, dirs, hinv, seg, nxt, wgt, tol, max_it, fallback):
    """Chord-Newton at the samples ``rows``: δθ = −H⁻¹F with H⁻¹ interpolated linearly in time between
    the coarse neighbours (``hinv`` (G, 2n, 2n), ``seg``/``nxt``/``wgt`` per sample) until the step is
    at most ``tol`` in every joint; θ updated, θ̇ = H⁻¹·response, T and slack of the last evaluation.
    The samples that did not converge in ``max_it`` steps go to ``fallback``; returns (evaluations,
    fallback count)."""
    n2 = th.shape[1]
    m = delta.shape[1]
    ws = _work(n2 // 2, m)
    Tw, tw, Fw, rw = np.empty(m), np.empty(m, dtype=np.bool_), np.empty(n2), np.empty(n2)
    Hw = np.empty((1, 1))
    evals = 0
    nf = 0
    for k in range(rows.shape[0]):
        r = rows[k]
        A = hinv[seg[r]]
        B = hinv[nxt[r]]
        w = wgt[r]
        done = False
        for _it in range(max_it):
            _statics(model, ws, th[r], delta[r], dirs[r], rate[r], 1, False, True, Tw, tw, Fw, rw, Hw)
            evals += 1
            for c in range(m):
                T[r, c] = Tw[c]
                slack[r, c] = not tw[c]
            size = 0.0
            for i in range(n2):
                sv = 0.0
                sf = 0.0
                for j in range(n2):
                    h = (1.0 - w) * A[i, j] + w * B[i, j]
                    sv += h * rw[j]
                    sf += h * Fw[j]
                thd[r, i] = sv
                th[r, i] -= sf
                size = max(size, abs(sf))
            if size <= tol:
                done = True
                break
        if not done:
            fallback[nf] = r
            nf += 1
    return evals, nf


@kernel
def tip_motion(model, theta, theta_dot, tip, tip_d):
    """The tool point (M, 3) and its velocity Σ (ω_a × (tool − c_a)) θ̇_a on the plant's geometry."""
    M, n2 = theta.shape
    n = n2 // 2
    ws = _work(n, model[8].shape[0])
    Rk, cen, axis, tool = ws[0], ws[9], ws[10], ws[11]
    for r in range(M):
        for i in range(n):
            _rotation_forms(theta[r, 2 * i], theta[r, 2 * i + 1], 0, Rk[i])
        _frames(model, ws, theta[r])
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        for a in range(n2):
            l0 = tool[0] - cen[a // 2, 0]
            l1 = tool[1] - cen[a // 2, 1]
            l2 = tool[2] - cen[a // 2, 2]
            q = theta_dot[r, a]
            v0 += (axis[a, 1] * l2 - axis[a, 2] * l1) * q
            v1 += (axis[a, 2] * l0 - axis[a, 0] * l2) * q
            v2 += (axis[a, 0] * l1 - axis[a, 1] * l0) * q
        tip[r, 0], tip[r, 1], tip[r, 2] = tool[0], tool[1], tool[2]
        tip_d[r, 0], tip_d[r, 1], tip_d[r, 2] = v0, v1, v2


def _tiny_model() -> tuple:
    """One straight section with gravity and friction: every branch of the kernels, for warming."""
    m = 3
    ang = np.array([0.0, 2.0, 4.0])
    forms = np.zeros((1, 9, m))
    forms[0, 0] = forms[0, 4] = forms[0, 8] = -1.0
    ones = np.ones(1)
    return (forms, np.array([10.0]), ones, np.ones((1, m)), np.stack([np.cos(ang), np.sin(ang)]), ones, np.zeros(0),
            np.array([0.0, 0.0, 1.0]), np.ones(m), np.ones(m), np.zeros(m), np.array([0.0, -1.0, 0.0]), ones, ones,
            np.array([1.0, 1.0, 0.1, 0.1, 0.0, 1.0]), np.array([[0, m]], dtype=np.int64))


def warm_newton(fn) -> None:
    """Compile (or load) ``newton`` for the argument types of its callers."""
    z = np.zeros((1, 3))
    th = np.zeros((1, 2))
    fn(_tiny_model(), z, th, z, 1e-11, 1, 0.05, 1e-3, 1e-9, 30, th.copy(), z.copy(), th.copy(), np.zeros(1),
       np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros((1, 3), dtype=np.bool_), np.zeros(1),
       np.zeros(1, dtype=np.int64))


def warm_chord(fn) -> None:
    """Compile (or load) ``chord`` for the argument types of its callers."""
    z = np.zeros((1, 3))
    th = np.zeros((1, 2))
    i = np.zeros(1, dtype=np.int64)
    fn(_tiny_model(), th, th.copy(), z.copy(), np.zeros((1, 3), dtype=np.bool_), i, z, z, z, np.zeros((1, 2, 2)), i, i,
       np.zeros(1), 1e-10, 1, i.copy())


def warm_statics_h(fn) -> None:
    """Compile (or load) ``statics_h`` for the argument types of its callers."""
    z = np.zeros((1, 3))
    th = np.zeros((1, 2))
    fn(_tiny_model(), th, z, z, z, True, z.copy(), np.zeros((1, 3), dtype=np.bool_), th.copy(), np.zeros((1, 2, 2)),
       th.copy())


def warm_tip_motion(fn) -> None:
    """Compile (or load) ``tip_motion`` for the argument types of its callers."""
    th = np.zeros((1, 2))
    fn(_tiny_model(), th, th, np.zeros((1, 3)), np.zeros((1, 3)))
