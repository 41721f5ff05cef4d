"""Cable lengths → joint angles, rates and accelerations, per sample, as a compiled kernel.

The same maths as :func:`snakecli.core.cable_inverse.joints_from_cables` (its oracle in the tests;
see its docstring for the derivation), sample by sample instead of vectorised over samples: for
section k, subtract the crossings of joints 1..k−1 (lengths, rates, accelerations), solve joint k's
three crossings for (α, β) by Gauss–Newton from the linearisation at the straight pose, then its
rates and accelerations by least squares of the same 3 × 2 Jacobian. A sample starts from the
previous sample's angles (the first from the straight pose's linearisation) and stops iterating as
soon as its own step is below the tolerance.

R = Ry(α)Rx(β) flattened row-major: (cα, sαsβ, sαcβ, 0, cβ, −sβ, −sα, cαsβ, cαcβ), as
:func:`snakecli.core.so3.rotation_parts`; R_α, R_β, R_αα, R_αβ, R_ββ its derivatives.

Every value is a scalar held in registers, not an element of a scratch array: the floating-point
operations and their order are those of the array form this replaced (zero entries of R and its
derivatives included: the sign of a zero result, a joint at rest, depends on them), so the results
are the same bit for bit (``tests/core/test_kernels.py`` runs the array form as the oracle) at
≈ 80 % of its time (README, "Speed"). The crossings each solved joint takes off every later cable
are what remains: 3n(n − 1)/2 a sample (198 for n = 12), as many as the later joints' solves would
need summed the other way round; no exact formulation needs fewer (the hole angles differ).
"""

from __future__ import annotations

import math

import numpy as np

from snakecli.core.kernels import kernel


@kernel
def _d9(W, c, v0, v1, v2, v3, v4, v5, v6, v7, v8):
    """vec(V)·W[c], summed in entry order from 0.0."""
    s = 0.0
    s += W[c, 0] * v0
    s += W[c, 1] * v1
    s += W[c, 2] * v2
    s += W[c, 3] * v3
    s += W[c, 4] * v4
    s += W[c, 5] * v5
    s += W[c, 6] * v6
    s += W[c, 7] * v7
    s += W[c, 8] * v8
    return s


@kernel
def _solve2(a0, a1, a2, b0, b1, b2, r0, r1, r2):
    """Least squares of the 3 × 2 system [a b] x = r."""
    a11 = a0 * a0 + a1 * a1 + a2 * a2
    a12 = a0 * b0 + a1 * b1 + a2 * b2
    a22 = b0 * b0 + b1 * b1 + b2 * b2
    s1 = a0 * r0 + a1 * r1 + a2 * r2
    s2 = b0 * r0 + b1 * r1 + b2 * r2
    det = a11 * a22 - a12 * a12
    return (a22 * s1 - a12 * s2) / det, (a11 * s2 - a12 * s1) / det


@kernel
def invert(L, Ld, Ldd, WT, K, fixed, step_tol, max_it, want_rate, want_acc, angle, rate, acc, worst, worst_at,
           unconverged):
    """Invert every sample (see the module docstring). ``WT`` (n, 3n, 9) joint i's crossing form of every
    cable, ``K`` (n,), ``fixed`` (3n,) the straight runs. Out: angle, rate, acc (M, 2n); per section
    the worst RMS residual (NaN if some sample's is not finite), the sample of it (the first one that
    is not finite), and whether some sample used up ``max_it`` iterations."""
    M = L.shape[0]
    n = K.shape[0]
    m3 = 3 * n
    tgt = np.empty(m3)
    rv = np.empty(m3)
    ra = np.empty(m3)
    for k in range(n):
        worst[k] = 0.0
        worst_at[k] = -1
        unconverged[k] = False
    for m in range(M):
        for c in range(m3):
            tgt[c] = L[m, c] - fixed[c]
            rv[c] = Ld[m, c] if want_rate else 0.0
            ra[c] = Ldd[m, c] if want_acc else 0.0
        for k in range(n):
            W = WT[k]
            Kk = K[k]
            c0 = 3 * k
            c1 = c0 + 1
            c2 = c0 + 2
            t0, t1, t2 = tgt[c0], tgt[c1], tgt[c2]
            if m > 0:  # the previous sample's angles: 1 ms away, one or two steps from this one's
                a, b = angle[m - 1, 2 * k], angle[m - 1, 2 * k + 1]
            else:  # linear start at the straight pose: R = I, R_α = (0,0,1, 0,0,0, −1,0,0), R_β = (0,0,0, 0,0,−1, 0,1,0)
                l0 = math.sqrt(Kk - 2.0 * (W[c0, 0] + W[c0, 4] + W[c0, 8]))
                l1 = math.sqrt(Kk - 2.0 * (W[c1, 0] + W[c1, 4] + W[c1, 8]))
                l2 = math.sqrt(Kk - 2.0 * (W[c2, 0] + W[c2, 4] + W[c2, 8]))
                a, b = _solve2(-(W[c0, 2] - W[c0, 6]) / l0, -(W[c1, 2] - W[c1, 6]) / l1, -(W[c2, 2] - W[c2, 6]) / l2,
                               -(W[c0, 7] - W[c0, 5]) / l0, -(W[c1, 7] - W[c1, 5]) / l1, -(W[c2, 7] - W[c2, 5]) / l2,
                               t0 - l0, t1 - l1, t2 - l2)
            done = False
            for _it in range(max_it):
                sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
                sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
                # the three crossings ℓ = √(K − 2 vec(R)·w) and their Jacobian −vec(R_α)·w/ℓ, −vec(R_β)·w/ℓ
                e0 = math.sqrt(max(Kk - 2.0 * _d9(W, c0, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
                e1 = math.sqrt(max(Kk - 2.0 * _d9(W, c1, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
                e2 = math.sqrt(max(Kk - 2.0 * _d9(W, c2, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
                da, db = _solve2(
                    -_d9(W, c0, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e0,
                    -_d9(W, c1, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e1,
                    -_d9(W, c2, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e2,
                    -_d9(W, c0, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e0,
                    -_d9(W, c1, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e1,
                    -_d9(W, c2, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e2,
                    t0 - e0, t1 - e1, t2 - e2)
                a += da
                b += db
                if max(abs(da), abs(db)) <= step_tol:
                    done = True
                    break
            sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
            sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
            e0 = math.sqrt(max(Kk - 2.0 * _d9(W, c0, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
            e1 = math.sqrt(max(Kk - 2.0 * _d9(W, c1, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
            e2 = math.sqrt(max(Kk - 2.0 * _d9(W, c2, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
            ja0 = -_d9(W, c0, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e0
            ja1 = -_d9(W, c1, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e1
            ja2 = -_d9(W, c2, -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb) / e2
            jb0 = -_d9(W, c0, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e0
            jb1 = -_d9(W, c1, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e1
            jb2 = -_d9(W, c2, 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb) / e2
            res = 0.0
            res += (t0 - e0) ** 2
            res += (t1 - e1) ** 2
            res += (t2 - e2) ** 2
            res = math.sqrt(res / 3.0)
            if not math.isfinite(res):
                if not math.isnan(worst[k]):
                    worst[k] = math.nan
                    worst_at[k] = m
            elif res > worst[k]:
                worst[k] = res
                worst_at[k] = m
            if not done:
                unconverged[k] = True
            angle[m, 2 * k] = a
            angle[m, 2 * k + 1] = b
            # Ṙ = R_α α̇ + R_β β̇ (d) and R̈ = θ̇ᵀ(∂²R)θ̇ + R_α α̈ + R_β β̈ (f), entry by entry; zeros when not asked for
            d0 = d1 = d2 = d3 = d4 = d5 = d6 = d7 = d8 = 0.0
            f0 = f1 = f2 = f3 = f4 = f5 = f6 = f7 = f8 = 0.0
            if want_rate:
                ad, bd = _solve2(ja0, ja1, ja2, jb0, jb1, jb2, rv[c0], rv[c1], rv[c2])
                rate[m, 2 * k], rate[m, 2 * k + 1] = ad, bd
                d0 = -sa * ad + 0.0 * bd
                d1 = casb * ad + sacb * bd
                d2 = cacb * ad + -sasb * bd
                d3 = 0.0 * ad + 0.0 * bd
                d4 = 0.0 * ad + -sb * bd
                d5 = 0.0 * ad + -cb * bd
                d6 = -ca * ad + 0.0 * bd
                d7 = -sasb * ad + cacb * bd
                d8 = -sacb * ad + -casb * bd
                if want_acc:
                    aa, ab2, bb = ad * ad, 2.0 * ad * bd, bd * bd
                    s0 = -ca * aa + 0.0 * ab2 + 0.0 * bb
                    s1 = -sasb * aa + cacb * ab2 + -sasb * bb
                    s2 = -sacb * aa + -casb * ab2 + -sacb * bb
                    s3 = 0.0 * aa + 0.0 * ab2 + 0.0 * bb
                    s4 = 0.0 * aa + 0.0 * ab2 + -cb * bb
                    s5 = 0.0 * aa + 0.0 * ab2 + sb * bb
                    s6 = sa * aa + 0.0 * ab2 + 0.0 * bb
                    s7 = -casb * aa + -sacb * ab2 + -casb * bb
                    s8 = -cacb * aa + sasb * ab2 + -cacb * bb
                    q0 = _d9(W, c0, d0, d1, d2, d3, d4, d5, d6, d7, d8)
                    q1 = _d9(W, c1, d0, d1, d2, d3, d4, d5, d6, d7, d8)
                    q2 = _d9(W, c2, d0, d1, d2, d3, d4, d5, d6, d7, d8)
                    # θ̇ᵀHθ̇ of joint k's own crossings taken off their accelerations
                    add, bdd = _solve2(
                        ja0, ja1, ja2, jb0, jb1, jb2,
                        ra[c0] - (-_d9(W, c0, s0, s1, s2, s3, s4, s5, s6, s7, s8) / e0 - q0 * q0 / e0 ** 3),
                        ra[c1] - (-_d9(W, c1, s0, s1, s2, s3, s4, s5, s6, s7, s8) / e1 - q1 * q1 / e1 ** 3),
                        ra[c2] - (-_d9(W, c2, s0, s1, s2, s3, s4, s5, s6, s7, s8) / e2 - q2 * q2 / e2 ** 3))
                    acc[m, 2 * k], acc[m, 2 * k + 1] = add, bdd
                    f0 = s0 + -sa * add + 0.0 * bdd
                    f1 = s1 + casb * add + sacb * bdd
                    f2 = s2 + cacb * add + -sasb * bdd
                    f3 = s3 + 0.0 * add + 0.0 * bdd
                    f4 = s4 + 0.0 * add + -sb * bdd
                    f5 = s5 + 0.0 * add + -cb * bdd
                    f6 = s6 + -ca * add + 0.0 * bdd
                    f7 = s7 + -sasb * add + cacb * bdd
                    f8 = s8 + -sacb * add + -casb * bdd
            # subtract joint k's crossings from every later cable
            for c in range(c0 + 3, m3):
                el = math.sqrt(max(Kk - 2.0 * _d9(W, c, ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb), 1e-300))
                tgt[c] -= el
                if want_rate:
                    qd = _d9(W, c, d0, d1, d2, d3, d4, d5, d6, d7, d8) / el
                    rv[c] += qd
                    if want_acc:
                        ra[c] += _d9(W, c, f0, f1, f2, f3, f4, f5, f6, f7, f8) / el + qd * qd / el


def warm_invert(fn) -> None:
    """Compile (or load) ``invert`` for the argument types of its callers (one section)."""
    z = np.zeros((1, 3))
    W = np.zeros((1, 3, 9))
    W[0, :, 0] = W[0, :, 4] = W[0, :, 8] = 1.0
    out = np.zeros((1, 2))
    fn(z, z, z, W, np.array([10.0]), np.zeros(3), 1e-13, 25, True, True, out, out.copy(), out.copy(), np.zeros(1),
       np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.bool_))
