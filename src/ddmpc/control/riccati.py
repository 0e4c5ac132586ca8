"""A structure-exploiting interior-point solver for the tracking QP (numba).

The condensed QP of :mod:`ddmpc.control.condensing` is dense: its factorisation grows as
N^3, which is fine for N = 20 and too slow by N = 80. This solver keeps the problem in its
stage-wise (sparse) form and solves each Newton system of a primal-dual interior-point
method (Mehrotra predictor-corrector) with a Riccati recursion, so the work per
iteration grows linearly with N.

The stage variables are the augmented state ``s_k = (dx_k, z_{k-1})`` (5) and the input
``z_k`` (2), with ``z = u - u_lin`` and ``dx = x - x_lin``; carrying the previous input in
the state turns the input-change cost and the rate limits into stage-wise terms:

    s_{k+1} = [[A_k, 0], [0, 0]] s_k + [[B_k], [I]] z_k + [c_k; 0]
    cost    = sum_k (dx_k + e_k)' W_k (dx_k + e_k) + (z_k + d_k)' R_k (z_k + d_k)
                    + (z_k - z_{k-1} + D_k)' Rd_k (z_k - z_{k-1} + D_k)
    s.t.      lbz_k <= z_k <= ubz_k,   lba_k <= z_k - z_{k-1} <= uba_k

It solves exactly the QP that the condensed form hands to DAQP (a test checks that both
agree), so the controllers can pick whichever is faster for their horizon.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ddmpc.control.condensing import _wrap, linearise

__all__ = ["solve_tracking_qp"]

_NS = 5   # augmented state size
_NI = 8   # one-sided inequality rows per stage: z <= ub, -z <= -lb, rate <= ub, -rate <= -lb (x2)


@nb.njit(cache=True)
def _factor(f, g_col, b_mat, qt, st, rt, qn, pmat, rinv, sh, kk):
    """Backward Riccati recursion of the matrices (the part shared by predictor and
    corrector): ``pmat`` (f+1, 5, 5) cost-to-go, ``rinv`` (f, 2, 2), ``sh`` (f, 2, 5) and the
    feedback gains ``kk`` (f, 2, 5)."""
    pa = np.empty((_NS, _NS))
    pb = np.empty((_NS, 2))
    rh = np.empty((2, 2))
    for i in range(_NS):
        for j in range(_NS):
            pmat[f, i, j] = qn[i, j]
    for k in range(f - 1, -1, -1):
        p = pmat[k + 1]
        # A = [[I + g e3', 0], [0, 0]] (only its 3x3 block is nonzero); B = [[B_k], [I]]
        for i in range(_NS):
            for j in range(_NS):
                pa[i, j] = 0.0
            pa[i, 0] = p[i, 0]
            pa[i, 1] = p[i, 1]
            pa[i, 2] = p[i, 2] + p[i, 0] * g_col[k, 0] + p[i, 1] * g_col[k, 1]
            for j in range(2):
                pb[i, j] = (p[i, 0] * b_mat[k, 0, j] + p[i, 1] * b_mat[k, 1, j] + p[i, 2] * b_mat[k, 2, j]
                            + p[i, 3 + j])
        for a in range(2):
            for b in range(2):
                rh[a, b] = (rt[k, a, b] + b_mat[k, 0, a] * pb[0, b] + b_mat[k, 1, a] * pb[1, b]
                            + b_mat[k, 2, a] * pb[2, b] + pb[3 + a, b])
            for j in range(_NS):
                sh[k, a, j] = (st[k, a, j] + b_mat[k, 0, a] * pa[0, j] + b_mat[k, 1, a] * pa[1, j]
                               + b_mat[k, 2, a] * pa[2, j] + pa[3 + a, j])
        det = rh[0, 0] * rh[1, 1] - rh[0, 1] * rh[1, 0]
        rinv[k, 0, 0] = rh[1, 1] / det
        rinv[k, 0, 1] = rinv[k, 1, 0] = -0.5 * (rh[0, 1] + rh[1, 0]) / det
        rinv[k, 1, 1] = rh[0, 0] / det
        for j in range(_NS):
            kk[k, 0, j] = -(rinv[k, 0, 0] * sh[k, 0, j] + rinv[k, 0, 1] * sh[k, 1, j])
            kk[k, 1, j] = -(rinv[k, 1, 0] * sh[k, 0, j] + rinv[k, 1, 1] * sh[k, 1, j])
        # P_k = Q + A'PA + S_hat' K, symmetrised; (A'PA)_ij = sum_{m<3} A_mi (PA)_mj
        for i in range(_NS):
            for j in range(i, _NS):
                acc = qt[k, i, j] + sh[k, 0, i] * kk[k, 0, j] + sh[k, 1, i] * kk[k, 1, j]
                if i < 3:
                    acc += pa[i, j]
                    if i == 2:
                        acc += g_col[k, 0] * pa[0, j] + g_col[k, 1] * pa[1, j]
                pmat[k, i, j] = acc
        for i in range(_NS):
            for j in range(i):
                pmat[k, i, j] = pmat[k, j, i]


@nb.njit(cache=True)
def _solve_vec(f, g_col, b_mat, c_vec, s0, qv, rv, qvn, pmat, rinv, sh, kk, kff, z_out, s_out):
    """Vector part of the Riccati solve (given :func:`_factor`), then the forward rollout:
    writes the inputs ``z_out`` (f, 2) and states ``s_out`` (f+1, 5)."""
    pv = qvn.copy()
    pcp = np.empty(_NS)
    for k in range(f - 1, -1, -1):
        p = pmat[k + 1]
        for i in range(_NS):
            pcp[i] = p[i, 0] * c_vec[k, 0] + p[i, 1] * c_vec[k, 1] + p[i, 2] * c_vec[k, 2] + pv[i]
        r0 = rv[k, 0] + b_mat[k, 0, 0] * pcp[0] + b_mat[k, 1, 0] * pcp[1] + b_mat[k, 2, 0] * pcp[2] + pcp[3]
        r1 = rv[k, 1] + b_mat[k, 0, 1] * pcp[0] + b_mat[k, 1, 1] * pcp[1] + b_mat[k, 2, 1] * pcp[2] + pcp[4]
        kff[k, 0] = -(rinv[k, 0, 0] * r0 + rinv[k, 0, 1] * r1)
        kff[k, 1] = -(rinv[k, 1, 0] * r0 + rinv[k, 1, 1] * r1)
        # p_k = q + A'(Pc + p) + S_hat' kff
        a2 = pcp[2] + g_col[k, 0] * pcp[0] + g_col[k, 1] * pcp[1]
        for i in range(_NS):
            acc = qv[k, i] + sh[k, 0, i] * kff[k, 0] + sh[k, 1, i] * kff[k, 1]
            if i < 2:
                acc += pcp[i]
            elif i == 2:
                acc += a2
            pv[i] = acc
    for i in range(_NS):
        s_out[0, i] = s0[i]
    for k in range(f):
        for a in range(2):
            acc = kff[k, a]
            for j in range(_NS):
                acc += kk[k, a, j] * s_out[k, j]
            z_out[k, a] = acc
        sx = s_out[k, 0] + g_col[k, 0] * s_out[k, 2]
        sy = s_out[k, 1] + g_col[k, 1] * s_out[k, 2]
        sth = s_out[k, 2]
        z0, z1 = z_out[k, 0], z_out[k, 1]
        s_out[k + 1, 0] = sx + b_mat[k, 0, 0] * z0 + b_mat[k, 0, 1] * z1 + c_vec[k, 0]
        s_out[k + 1, 1] = sy + b_mat[k, 1, 0] * z0 + b_mat[k, 1, 1] * z1 + c_vec[k, 1]
        s_out[k + 1, 2] = sth + b_mat[k, 2, 0] * z0 + b_mat[k, 2, 1] * z1 + c_vec[k, 2]
        s_out[k + 1, 3] = z0
        s_out[k + 1, 4] = z1


@nb.njit(cache=True)
def _gy(z, k, row, a):
    """Value of inequality row ``row`` (0..3) of component ``a`` at stage ``k``."""
    prev = z[k - 1, a] if k > 0 else 0.0
    if row == 0:
        return z[k, a]
    if row == 1:
        return -z[k, a]
    if row == 2:
        return z[k, a] - prev
    return -(z[k, a] - prev)


@nb.njit(cache=True)
def solve_tracking_qp(xl, ul, xr, ur, x0, u_prev, q, r, rd, dt, inv_l, rk4, umax, rate,
                      z_out, pred_out, max_iter=30, tol=1e-11, debug=False):
    """Solve the step's tracking QP; writes ``z_out`` ``(f, 2)`` (``u - ul``) and the
    predicted states ``pred_out`` ``(f+1, 3)``. Returns ``(status, iterations)`` with
    status 0 solved, 1 iteration limit, 2 numerical failure."""
    f = ul.shape[0]
    g_col = np.empty((f, 2))
    b_mat = np.empty((f, 3, 2))
    c_vec = np.empty((f, 3))
    linearise(xl, ul, dt, inv_l, rk4, g_col, b_mat, c_vec)
    # Linear cost data that does not change over the iterations.
    e_lin = np.empty((f, 3))          # x_lin - x_ref at stages 1..f
    for k in range(f):
        for i in range(3):
            e_lin[k, i] = xl[k + 1, i] - xr[k + 1, i]
        e_lin[k, 2] = _wrap(e_lin[k, 2])
    dbar = np.empty((f, 2))
    dlt = np.empty((f, 2))
    hvec = np.empty((f, _NI))
    for k in range(f):
        for a in range(2):
            dbar[k, a] = ul[k, a] - ur[k, a]
            dlt[k, a] = ul[k, a] - (u_prev[a] if k == 0 else ul[k - 1, a])
            hvec[k, 4 * a + 0] = umax - ul[k, a]
            hvec[k, 4 * a + 1] = umax + ul[k, a]
            hvec[k, 4 * a + 2] = rate - dlt[k, a]
            hvec[k, 4 * a + 3] = rate + dlt[k, a]
    s0 = np.zeros(_NS)
    s0[0] = x0[0] - xl[0, 0]
    s0[1] = x0[1] - xl[0, 1]
    s0[2] = _wrap(x0[2] - xl[0, 2])

    # Cost data of the Newton LQ problems: the quadratic part is the QP's plus the
    # barrier's diagonal terms (only on z and on z - z_prev); the linear part changes.
    q_base = np.zeros((f, _NS, _NS))
    s_base = np.zeros((f, 2, _NS))
    r_base = np.zeros((f, 2, 2))
    qv_base = np.zeros((f, _NS))
    rv_base = np.zeros((f, 2))
    for k in range(f):
        if k >= 1:
            for i in range(3):
                q_base[k, i, i] = 2.0 * q[k - 1, i]
                qv_base[k, i] = 2.0 * q[k - 1, i] * e_lin[k - 1, i]
        for a in range(2):
            r_base[k, a, a] = 2.0 * (r[k, a] + rd[k, a])
            rv_base[k, a] = 2.0 * (r[k, a] * dbar[k, a] + rd[k, a] * dlt[k, a])
            if k >= 1:
                q_base[k, 3 + a, 3 + a] = 2.0 * rd[k, a]
                s_base[k, a, 3 + a] = -2.0 * rd[k, a]
                qv_base[k, 3 + a] = -2.0 * rd[k, a] * dlt[k, a]
    qn = np.zeros((_NS, _NS))
    qvn = np.zeros(_NS)
    for i in range(3):
        qn[i, i] = 2.0 * q[f - 1, i]
        qvn[i] = 2.0 * q[f - 1, i] * e_lin[f - 1, i]
    qt = np.empty((f, _NS, _NS))
    st = np.empty((f, 2, _NS))
    rt = np.empty((f, 2, 2))
    qv = np.empty((f, _NS))
    rv = np.empty((f, 2))
    pmat = np.empty((f + 1, _NS, _NS))
    rinv = np.empty((f, 2, 2))
    sh = np.empty((f, 2, _NS))
    kk = np.empty((f, 2, _NS))
    kff = np.empty((f, 2))
    z = np.zeros((f, 2))
    s = np.zeros((f + 1, _NS))
    z_new = np.empty((f, 2))
    s_new = np.empty((f + 1, _NS))
    t = np.empty((f, _NI))
    lam = np.ones((f, _NI))
    gy = np.empty((f, _NI))
    for k in range(f):
        for a in range(2):
            for row in range(4):
                t[k, 4 * a + row] = max(hvec[k, 4 * a + row] - _gy(z, k, row, a), 1.0)
    m = f * _NI
    rineq = np.empty((f, _NI))
    d_t = np.empty((f, _NI))
    d_l = np.empty((f, _NI))
    sig = np.empty((f, _NI))
    status = 1
    it = 0
    sigma = 0.0
    for it in range(1, max_iter + 1):
        mu = 0.0
        rmax = 0.0
        for k in range(f):
            for a in range(2):
                for row in range(4):
                    i = 4 * a + row
                    gy[k, i] = _gy(z, k, row, a)
                    rineq[k, i] = gy[k, i] + t[k, i] - hvec[k, i]
                    rmax = max(rmax, abs(rineq[k, i]))
                    mu += t[k, i] * lam[k, i]
                    sig[k, i] = lam[k, i] / t[k, i]
        mu /= m
        if mu < tol and rmax < 1e-9:
            status = 0
            break
        # Quadratic part: the same for predictor and corrector, factorised once.
        for k in range(f):
            qt[k] = q_base[k]
            st[k] = s_base[k]
            rt[k] = r_base[k]
            for a in range(2):
                box = sig[k, 4 * a] + sig[k, 4 * a + 1]
                rate_s = sig[k, 4 * a + 2] + sig[k, 4 * a + 3]
                rt[k, a, a] += box + rate_s
                if k >= 1:
                    qt[k, 3 + a, 3 + a] += rate_s
                    st[k, a, 3 + a] -= rate_s
        _factor(f, g_col, b_mat, qt, st, rt, qn, pmat, rinv, sh, kk)
        for phase in range(2):          # 0: affine predictor, 1: centred corrector
            for k in range(f):
                for i in range(_NS):
                    qv[k, i] = qv_base[k, i]
                for a in range(2):
                    coef = np.zeros(4)
                    for row in range(4):
                        i = 4 * a + row
                        rc = t[k, i] * lam[k, i]
                        if phase == 1:
                            rc += d_t[k, i] * d_l[k, i] - sigma * mu
                        w = (lam[k, i] * rineq[k, i] - rc) / t[k, i]
                        coef[row] = lam[k, i] + w - sig[k, i] * gy[k, i]
                    rv[k, a] = rv_base[k, a] + coef[0] - coef[1] + coef[2] - coef[3]
                    if k >= 1:
                        qv[k, 3 + a] += -coef[2] + coef[3]
            _solve_vec(f, g_col, b_mat, c_vec, s0, qv, rv, qvn, pmat, rinv, sh, kk, kff, z_new, s_new)
            alpha = 1.0
            for k in range(f):
                for a in range(2):
                    for row in range(4):
                        i = 4 * a + row
                        dti = -rineq[k, i] - (_gy(z_new, k, row, a) - gy[k, i])
                        rc = t[k, i] * lam[k, i]
                        if phase == 1:
                            rc += d_t[k, i] * d_l[k, i] - sigma * mu
                        dli = (-rc - lam[k, i] * dti) / t[k, i]
                        d_t[k, i] = dti
                        d_l[k, i] = dli
                        if dti < 0.0:
                            alpha = min(alpha, -t[k, i] / dti)
                        if dli < 0.0:
                            alpha = min(alpha, -lam[k, i] / dli)
            if phase == 0:
                mu_aff = 0.0
                for k in range(f):
                    for i in range(_NI):
                        mu_aff += (t[k, i] + alpha * d_t[k, i]) * (lam[k, i] + alpha * d_l[k, i])
                sigma = (mu_aff / m / mu) ** 3
        alpha = min(1.0, 0.995 * alpha)
        step = 0.0
        for k in range(f):
            for a in range(2):
                dz = z_new[k, a] - z[k, a]
                step = max(step, abs(dz))
                z[k, a] += alpha * dz
            for i in range(_NI):
                t[k, i] += alpha * d_t[k, i]
                lam[k, i] += alpha * d_l[k, i]
        for k in range(f + 1):
            for i in range(_NS):
                s[k, i] += alpha * (s_new[k, i] - s[k, i])
        if not np.isfinite(step):
            status = 2
            break
    for k in range(f):
        z_out[k, 0] = z[k, 0]
        z_out[k, 1] = z[k, 1]
    for k in range(f + 1):
        for i in range(3):
            pred_out[k, i] = xl[k, i] + s[k, i]
    pred_out[0, 0] = x0[0]
    pred_out[0, 1] = x0[1]
    pred_out[0, 2] = x0[2]
    return status, it
