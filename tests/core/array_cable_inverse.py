"""The cable inverse kernel in its array form: scratch arrays for R, its derivatives and the 3 × 2
systems, as :mod:`snakecli.core.kernels.cable_inverse` was written before its values were kept
in registers. The oracle of that kernel's bit-for-bit test (``test_kernels.py``): the same
floating-point operations in the same order, written the other way. Compiled there with numba
(as plain Python it would take minutes)."""

from __future__ import annotations

import math

import numpy as np


def _parts(a, b, R, Ra, Rb, Raa, Rab, Rbb):
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    sasb, sacb, casb, cacb = sa * sb, sa * cb, ca * sb, ca * cb
    R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8] = ca, sasb, sacb, 0.0, cb, -sb, -sa, casb, cacb
    Ra[0], Ra[1], Ra[2], Ra[3], Ra[4], Ra[5], Ra[6], Ra[7], Ra[8] = -sa, casb, cacb, 0.0, 0.0, 0.0, -ca, -sasb, -sacb
    Rb[0], Rb[1], Rb[2], Rb[3], Rb[4], Rb[5], Rb[6], Rb[7], Rb[8] = 0.0, sacb, -sasb, 0.0, -sb, -cb, 0.0, cacb, -casb
    Raa[0], Raa[1], Raa[2], Raa[3], Raa[4], Raa[5], Raa[6], Raa[7], Raa[8] = -ca, -sasb, -sacb, 0.0, 0.0, 0.0, sa, -casb, -cacb
    Rab[0], Rab[1], Rab[2], Rab[3], Rab[4], Rab[5], Rab[6], Rab[7], Rab[8] = 0.0, cacb, -casb, 0.0, 0.0, 0.0, 0.0, -sacb, sasb
    Rbb[0], Rbb[1], Rbb[2], Rbb[3], Rbb[4], Rbb[5], Rbb[6], Rbb[7], Rbb[8] = 0.0, -sasb, -sacb, 0.0, -cb, sb, 0.0, -casb, -cacb


def _dot9(W, c, v):
    s = 0.0
    for e in range(9):
        s += W[c, e] * v[e]
    return s


def _solve2(ja, jb, r):
    """Least squares of the 3 × 2 system [ja jb] x = r."""
    a11 = ja[0] * ja[0] + ja[1] * ja[1] + ja[2] * ja[2]
    a12 = ja[0] * jb[0] + ja[1] * jb[1] + ja[2] * jb[2]
    a22 = jb[0] * jb[0] + jb[1] * jb[1] + jb[2] * jb[2]
    r1 = ja[0] * r[0] + ja[1] * r[1] + ja[2] * r[2]
    r2 = jb[0] * r[0] + jb[1] * r[1] + jb[2] * r[2]
    det = a11 * a22 - a12 * a12
    return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det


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
    R, Ra, Rb = np.empty(9), np.empty(9), np.empty(9)
    Raa, Rab, Rbb = np.empty(9), np.empty(9), np.empty(9)
    Rd, Rdd, sec = np.empty(9), np.empty(9), np.empty(9)
    ja, jb, ell, r = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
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
            if m > 0:  # the previous sample's angles: 1 ms away, one or two steps from this one's
                a, b = angle[m - 1, 2 * k], angle[m - 1, 2 * k + 1]
            else:  # linear start at the straight pose: R = I, R_α = (0,0,1, 0,0,0, −1,0,0), R_β = (0,0,0, 0,0,−1, 0,1,0)
                for j in range(3):
                    c = c0 + j
                    l0 = math.sqrt(Kk - 2.0 * (W[c, 0] + W[c, 4] + W[c, 8]))
                    ja[j] = -(W[c, 2] - W[c, 6]) / l0
                    jb[j] = -(W[c, 7] - W[c, 5]) / l0
                    r[j] = tgt[c] - l0
                a, b = _solve2(ja, jb, r)
            done = False
            for _it in range(max_it):
                _parts(a, b, R, Ra, Rb, Raa, Rab, Rbb)
                for j in range(3):
                    c = c0 + j
                    ell[j] = math.sqrt(max(Kk - 2.0 * _dot9(W, c, R), 1e-300))
                    ja[j] = -_dot9(W, c, Ra) / ell[j]
                    jb[j] = -_dot9(W, c, Rb) / ell[j]
                    r[j] = tgt[c] - ell[j]
                da, db = _solve2(ja, jb, r)
                a += da
                b += db
                if max(abs(da), abs(db)) <= step_tol:
                    done = True
                    break
            _parts(a, b, R, Ra, Rb, Raa, Rab, Rbb)
            res = 0.0
            for j in range(3):
                c = c0 + j
                ell[j] = math.sqrt(max(Kk - 2.0 * _dot9(W, c, R), 1e-300))
                ja[j] = -_dot9(W, c, Ra) / ell[j]
                jb[j] = -_dot9(W, c, Rb) / ell[j]
                res += (tgt[c] - ell[j]) ** 2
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
            ad = bd = 0.0
            for e in range(9):
                Rd[e] = 0.0
                Rdd[e] = 0.0
            if want_rate:
                for j in range(3):
                    r[j] = rv[c0 + j]
                ad, bd = _solve2(ja, jb, r)
                rate[m, 2 * k], rate[m, 2 * k + 1] = ad, bd
                for e in range(9):
                    Rd[e] = Ra[e] * ad + Rb[e] * bd
                if want_acc:
                    for e in range(9):
                        sec[e] = Raa[e] * (ad * ad) + Rab[e] * (2.0 * ad * bd) + Rbb[e] * (bd * bd)
                    for j in range(3):
                        c = c0 + j
                        qd = _dot9(W, c, Rd)
                        r[j] = ra[c] - (-_dot9(W, c, sec) / ell[j] - qd * qd / ell[j] ** 3)
                    add, bdd = _solve2(ja, jb, r)
                    acc[m, 2 * k], acc[m, 2 * k + 1] = add, bdd
                    for e in range(9):
                        Rdd[e] = sec[e] + Ra[e] * add + Rb[e] * bdd
            # subtract joint k's crossings from every later cable
            for c in range(c0 + 3, m3):
                el = math.sqrt(max(Kk - 2.0 * _dot9(W, c, R), 1e-300))
                tgt[c] -= el
                if want_rate:
                    qd = _dot9(W, c, Rd) / el
                    rv[c] += qd
                    if want_acc:
                        ra[c] += _dot9(W, c, Rdd) / el + qd * qd / el
