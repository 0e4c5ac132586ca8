"""Compiled condensing of the unicycle's linearised tracking problem (numba).

The lifted matrices of :mod:`ddmpc.control.lmpc` are never formed here. The unicycle's
Jacobians ``A_k = I + g_k e_3'`` multiply by adding columns, so the lifted prediction is

    M[i, j] = P_j + D_i b_j            (j <= i),    P_j = B_j - D_j b_j,

with ``D_i = g_0 + ... + g_i`` (prefix sums) and ``b_j = B_j[2, :]``. Each block of the
Hessian ``M' W M`` then needs only suffix sums of ``W``, ``W D`` and ``D' W D`` over the
stages after it, and the gradient and the prediction need prefix/suffix sums: O(N) work
for everything but the Hessian fill, which is O(N^2) with a small constant, and no
temporaries. One call linearises the RK4 (or Euler) model along a trajectory and returns
the dense QP of the step; a second maps a QP solution back to predicted states.

Both functions are compiled once by numba and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["linearise", "condense", "condense_into", "condense_scratch", "predict", "held_back", "shift_and_rollout",
           "max_abs_difference", "all_finite", "obstacle_rows", "obstacle_rows_into", "Workspace"]

_TWO_PI = 2.0 * math.pi


@nb.njit(cache=True, inline="always")
def _wrap(a):
    """The compiled twin of :func:`ddmpc.model.wrap_angle` (numba cannot call the numpy one);
    a test checks that both agree."""
    return a - _TWO_PI * math.floor((a + math.pi) / _TWO_PI)


@nb.njit(cache=True)
def linearise(xl, ul, dt, inv_l, rk4, g_col, b_mat, c_vec):
    """Linearise the discrete unicycle along ``(xl (f+1,3), ul (f,2))``.

    Writes ``g_col`` ``(f, 2)`` (the x and y entries of A_k's third column: ``A_k = I + g e_3'``),
    ``b_mat`` ``(f, 3, 2)`` (B_k) and ``c_vec`` ``(f, 3)``, the model's step from each
    linearisation point minus the next one (heading wrapped).
    """
    f = ul.shape[0]
    for k in range(f):
        v = 0.5 * (ul[k, 0] + ul[k, 1])
        w = (ul[k, 1] - ul[k, 0]) * inv_l
        th0 = xl[k, 2]
        if rk4:
            thm = th0 + 0.5 * dt * w
            th1 = th0 + dt * w
            c0 = math.cos(th0)
            cm = math.cos(thm)
            c1 = math.cos(th1)
            s0 = math.sin(th0)
            sm = math.sin(thm)
            s1 = math.sin(th1)
            kk = dt / 6.0
            kv = kk * v
            sum_c = c0 + 4.0 * cm + c1
            sum_s = s0 + 4.0 * sm + s1
            nx = xl[k, 0] + kv * sum_c
            ny = xl[k, 1] + kv * sum_s
            g_col[k, 0] = -kv * sum_s
            g_col[k, 1] = kv * sum_c
            dsc = -kv * (2.0 * dt * sm + dt * s1)
            dss = kv * (2.0 * dt * cm + dt * c1)
            b_mat[k, 0, 0] = 0.5 * kk * sum_c - inv_l * dsc
            b_mat[k, 0, 1] = 0.5 * kk * sum_c + inv_l * dsc
            b_mat[k, 1, 0] = 0.5 * kk * sum_s - inv_l * dss
            b_mat[k, 1, 1] = 0.5 * kk * sum_s + inv_l * dss
        else:
            c0 = math.cos(th0)
            s0 = math.sin(th0)
            nx = xl[k, 0] + dt * v * c0
            ny = xl[k, 1] + dt * v * s0
            g_col[k, 0] = -dt * v * s0
            g_col[k, 1] = dt * v * c0
            b_mat[k, 0, 0] = b_mat[k, 0, 1] = 0.5 * dt * c0
            b_mat[k, 1, 0] = b_mat[k, 1, 1] = 0.5 * dt * s0
        b_mat[k, 2, 0] = -dt * inv_l
        b_mat[k, 2, 1] = dt * inv_l
        c_vec[k, 0] = nx - xl[k + 1, 0]
        c_vec[k, 1] = ny - xl[k + 1, 1]
        c_vec[k, 2] = _wrap(th0 + dt * w - xl[k + 1, 2])


@nb.njit(cache=True)
def condense(xl, ul, xr, ur, x0, u_prev, q, r, rd, dt, inv_l, rk4, umax, rate,
             h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec):
    """Linearise along ``(xl (f+1,3), ul (f,2))`` and condense the tracking QP in
    ``z = u - ul`` ``(2f,)``.

    Writes ``h`` ``(2f,2f)``, ``g`` ``(2f,)``, the variable bounds ``lbz``/``ubz`` (wheel
    speeds) and the rate-row bounds ``lba``/``uba`` (rows ``z_k - z_{k-1}``), and keeps
    ``p_mat (f,3,2)``, ``b2 (f,2)``, ``d_vec (f,3)``, ``f_vec (f,3)`` for :func:`predict`.
    """
    condense_into(xl, ul, xr, ur, x0, u_prev, q, r, rd, dt, inv_l, rk4, umax, rate,
                  h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec, condense_scratch(ul.shape[0]))


@nb.njit(cache=True)
def condense_scratch(f):
    """The temporaries of :func:`condense_into` at horizon ``f``: allocated once by a caller
    that steps many times (the compiled controller step), per call by :func:`condense`."""
    return (np.empty((f, 2)), np.empty((f, 3, 2)), np.empty((f, 3)), np.empty((f, 3)), np.empty((f, 3)),
            np.empty((f, 3)), np.empty(f), np.empty((3, 3)))


@nb.njit(cache=True)
def condense_into(xl, ul, xr, ur, x0, u_prev, q, r, rd, dt, inv_l, rk4, umax, rate,
                  h, g, lbz, ubz, lba, uba, p_mat, b2, d_vec, f_vec, scratch):
    """:func:`condense` with its temporaries in ``scratch`` (:func:`condense_scratch`), so that a
    step allocates nothing; the same arithmetic in the same order."""
    g_col, b_mat, c_vec, res, sw, swd, sdwd, acc = scratch
    linearise(xl, ul, dt, inv_l, rk4, g_col, b_mat, c_vec)
    f = ul.shape[0]
    # res[i]: error at stage i+1 for z = 0
    dx0 = x0[0] - xl[0, 0]
    dy0 = x0[1] - xl[0, 1]
    dth0 = _wrap(x0[2] - xl[0, 2])
    dx = 0.0
    dy = 0.0
    cx = 0.0
    cy = 0.0
    sc = 0.0
    dscx = 0.0
    dscy = 0.0
    for k in range(f):
        dx += g_col[k, 0]
        dy += g_col[k, 1]
        d_vec[k, 0] = dx
        d_vec[k, 1] = dy
        d_vec[k, 2] = 0.0
        b20 = b_mat[k, 2, 0]
        b21 = b_mat[k, 2, 1]
        b2[k, 0] = b20
        b2[k, 1] = b21
        p_mat[k, 0, 0] = b_mat[k, 0, 0] - dx * b20
        p_mat[k, 0, 1] = b_mat[k, 0, 1] - dx * b21
        p_mat[k, 1, 0] = b_mat[k, 1, 0] - dy * b20
        p_mat[k, 1, 1] = b_mat[k, 1, 1] - dy * b21
        p_mat[k, 2, 0] = b20
        p_mat[k, 2, 1] = b21
        cth = c_vec[k, 2]
        cx += c_vec[k, 0]
        cy += c_vec[k, 1]
        sc += cth
        dscx += dx * cth
        dscy += dy * cth
        fx = dx0 + dx * dth0 + cx + dx * sc - dscx
        fy = dy0 + dy * dth0 + cy + dy * sc - dscy
        fth = dth0 + sc
        f_vec[k, 0] = fx
        f_vec[k, 1] = fy
        f_vec[k, 2] = fth
        res[k, 0] = xl[k + 1, 0] - xr[k + 1, 0] + fx
        res[k, 1] = xl[k + 1, 1] - xr[k + 1, 1] + fy
        res[k, 2] = _wrap(xl[k + 1, 2] - xr[k + 1, 2]) + fth

    # Backward pass: suffix sums, gradient of the state cost.
    acc[:] = 0.0
    acc_w = acc[0]
    acc_wd = acc[1]
    acc_dwd = 0.0
    acc_wr = acc[2]
    acc_dwr = 0.0
    for k in range(f - 1, -1, -1):
        for i in range(3):
            qk = q[k, i]
            acc_w[i] += qk
            acc_wd[i] += qk * d_vec[k, i]
            acc_dwd += qk * d_vec[k, i] * d_vec[k, i]
            acc_wr[i] += qk * res[k, i]
            acc_dwr += d_vec[k, i] * qk * res[k, i]
            sw[k, i] = acc_w[i]
            swd[k, i] = acc_wd[i]
        sdwd[k] = acc_dwd
        for a in range(2):
            val = b2[k, a] * acc_dwr
            for i in range(3):
                val += p_mat[k, i, a] * acc_wr[i]
            g[2 * k + a] = 2.0 * val

    # Hessian of the state cost: block (j, c), c >= j, uses the suffix sums at c.
    for j in range(f):
        for c in range(j, f):
            for a in range(2):
                pws = 0.0   # P_j[:, a]' SWD_c
                for i in range(3):
                    pws += p_mat[j, i, a] * swd[c, i]
                for b in range(2):
                    val = 0.0
                    wsp = 0.0   # SWD_c' P_c[:, b]
                    for i in range(3):
                        val += p_mat[j, i, a] * sw[c, i] * p_mat[c, i, b]
                        wsp += swd[c, i] * p_mat[c, i, b]
                    val += pws * b2[c, b] + b2[j, a] * wsp + b2[j, a] * b2[c, b] * sdwd[c]
                    h[2 * j + a, 2 * c + b] = 2.0 * val
                    h[2 * c + b, 2 * j + a] = 2.0 * val

    # Input terms: R on u - u_ref, Rd on the input change; bounds.
    for k in range(f):
        for a in range(2):
            ia = 2 * k + a
            delta = ul[k, a] - (u_prev[a] if k == 0 else ul[k - 1, a])
            h[ia, ia] += 2.0 * (r[k, a] + rd[k, a])
            g[ia] += 2.0 * (r[k, a] * (ul[k, a] - ur[k, a]) + rd[k, a] * delta)
            if k + 1 < f:
                h[ia, ia] += 2.0 * rd[k + 1, a]
                h[ia, ia + 2] -= 2.0 * rd[k + 1, a]
                h[ia + 2, ia] -= 2.0 * rd[k + 1, a]
                g[ia] -= 2.0 * rd[k + 1, a] * (ul[k + 1, a] - ul[k, a])
            lbz[ia] = -umax - ul[k, a]
            ubz[ia] = umax - ul[k, a]
            lba[ia] = -rate - delta
            uba[ia] = rate - delta


@nb.njit(cache=True)
def predict(z, x0, xl, p_mat, b2, d_vec, f_vec, out):
    """Predicted states ``out`` ``(f+1, 3)`` for the QP solution ``z`` ``(2f,)``."""
    f = p_mat.shape[0]
    out[0, 0] = x0[0]
    out[0, 1] = x0[1]
    out[0, 2] = x0[2]
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    acc_b = 0.0
    for i in range(f):
        z0 = z[2 * i]
        z1 = z[2 * i + 1]
        acc0 += p_mat[i, 0, 0] * z0 + p_mat[i, 0, 1] * z1
        acc1 += p_mat[i, 1, 0] * z0 + p_mat[i, 1, 1] * z1
        acc2 += p_mat[i, 2, 0] * z0 + p_mat[i, 2, 1] * z1
        acc_b += b2[i, 0] * z0 + b2[i, 1] * z1
        out[i + 1, 0] = xl[i + 1, 0] + f_vec[i, 0] + acc0 + d_vec[i, 0] * acc_b
        out[i + 1, 1] = xl[i + 1, 1] + f_vec[i, 1] + acc1 + d_vec[i, 1] * acc_b
        out[i + 1, 2] = xl[i + 1, 2] + f_vec[i, 2] + acc2


class Workspace:
    """Preallocated arrays for :func:`condense` and :func:`predict` at horizon ``f``."""

    def __init__(self, f: int) -> None:
        n = 2 * f
        self.h = np.zeros((n, n))
        self.g = np.zeros(n)
        self.lbz = np.zeros(n)
        self.ubz = np.zeros(n)
        self.lba = np.zeros(n)
        self.uba = np.zeros(n)
        self.p_mat = np.zeros((f, 3, 2))
        self.b2 = np.zeros((f, 2))
        self.d_vec = np.zeros((f, 3))
        self.f_vec = np.zeros((f, 3))
        self.pred = np.zeros((f + 1, 3))


def held_back(plan: np.ndarray) -> np.ndarray:
    """``plan`` ``(f, 2)`` one step later, its first input repeated, a new array: the shift of
    :func:`shift_and_rollout` then gives back the plan's first ``f - 1`` inputs where they were
    (its last repeated, the held one's last dropped): a first step's feed-forward guess, or a
    plan held for a step at the same time (the preparation)."""
    return np.concatenate((plan[:1], plan[:-1]))


@nb.njit(cache=True)
def shift_and_rollout(plan, x0, dt, inv_l, rk4, out_u, out_x):
    """Shift ``plan`` ``(f, 2)`` one step (repeating its last input) into ``out_u`` and roll
    the model out from ``x0`` under it into ``out_x`` ``(f+1, 3)``: the real-time
    iteration's linearisation point."""
    f = plan.shape[0]
    for k in range(f - 1):
        out_u[k, 0] = plan[k + 1, 0]
        out_u[k, 1] = plan[k + 1, 1]
    out_u[f - 1, 0] = plan[f - 1, 0]
    out_u[f - 1, 1] = plan[f - 1, 1]
    x, y, th = x0[0], x0[1], x0[2]
    out_x[0, 0] = x
    out_x[0, 1] = y
    out_x[0, 2] = th
    for k in range(f):
        v = 0.5 * (out_u[k, 0] + out_u[k, 1])
        w = (out_u[k, 1] - out_u[k, 0]) * inv_l
        if rk4:
            thm = th + 0.5 * dt * w
            th1 = th + dt * w
            kv = dt / 6.0 * v
            x += kv * (math.cos(th) + 4.0 * math.cos(thm) + math.cos(th1))
            y += kv * (math.sin(th) + 4.0 * math.sin(thm) + math.sin(th1))
        else:
            x += dt * v * math.cos(th)
            y += dt * v * math.sin(th)
        th += dt * w
        out_x[k + 1, 0] = x
        out_x[k + 1, 1] = y
        out_x[k + 1, 2] = th


@nb.njit(cache=True)
def max_abs_difference(a, b):
    """``max |a - b|`` over two ``(f, 2)`` arrays, without numpy's per-call overhead (the
    real-time iteration asks it every step)."""
    best = 0.0
    for k in range(a.shape[0]):
        for j in range(a.shape[1]):
            d = abs(a[k, j] - b[k, j])
            if d > best:
                best = d
    return best


@nb.njit(cache=True)
def all_finite(a):
    """``np.isfinite(a).all()`` for a matrix (a step's plan or prediction), without numpy's
    per-call overhead."""
    for k in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not np.isfinite(a[k, j]):
                return False
    return True


@nb.njit(cache=True)
def obstacle_rows(xl, offsets, obstacles, p_mat, b2, d_vec, f_vec, reach_m, rows, lb, per_circle=1,
                  separation_cos=0.5, dt=0.0):
    """:func:`obstacle_rows_into` with its temporaries allocated here."""
    obstacle_rows_into(xl, offsets, obstacles, p_mat, b2, d_vec, f_vec, reach_m, rows, lb, per_circle,
                       separation_cos, dt, np.empty(per_circle), np.empty(per_circle))


@nb.njit(cache=True)
def obstacle_rows_into(xl, offsets, obstacles, p_mat, b2, d_vec, f_vec, reach_m, rows, lb, per_circle,
                       separation_cos, dt, taken_x, taken_y):
    """Soft obstacle rows ``rows @ z >= lb`` of the condensed QP, linearised at ``xl``
    ``(f+1, 3)``: for each stage ``i`` and footprint circle ``m``, up to ``per_circle`` rows
    (row ``(i c + m) per_circle + j``), each against one obstacle circle: the nearest, then the
    nearest whose direction from the footprint circle is more than ``acos(separation_cos)``
    from every one already taken (beside a wall, a post just ahead is constrained too, not a
    second piece of the wall). Each row keeps the distance from the circle's centre to its
    obstacle, to first order in ``z``, at least that obstacle's radius (``obstacles (k, 6)``
    ``[x, y, r, vx, vy, growth]``, radii already grown by the footprint circle and the margin):
    at stage ``i`` an obstacle stands where its velocity takes it by ``t = (i + 1) dt`` and its
    radius has grown by ``growth t`` (a static one has zeros there). Rows whose obstacle is
    ``reach_m`` or more away, or that found none, get ``lb = -1e20`` (inactive). Uses the
    workspace of :func:`condense`."""
    f = p_mat.shape[0]
    c = offsets.shape[0]
    for row in range(f * c * per_circle):
        lb[row] = -1e20
        for col in range(2 * f):
            rows[row, col] = 0.0
    n_obs = obstacles.shape[0]
    if n_obs == 0:
        return
    if obstacles.shape[1] != 6:
        # numba does not check bounds: a (k, 3) array would be read past its end for velocities
        raise ValueError("obstacles: must be (k, 6) [x, y, r, vx, vy, growth] (as_moving_circles)")
    for i in range(f):
        cs = math.cos(xl[i + 1, 2])
        sn = math.sin(xl[i + 1, 2])
        t_ahead = (i + 1) * dt
        for m in range(c):
            ox, oy = offsets[m, 0], offsets[m, 1]
            px = xl[i + 1, 0] + cs * ox - sn * oy
            py = xl[i + 1, 1] + sn * ox + cs * oy
            jx = -sn * ox - cs * oy          # d p / d theta of the offset circle
            jy = cs * ox - sn * oy
            n_taken = 0
            for j in range(per_circle):
                best, bx, by, bd, br = math.inf, 0.0, 0.0, 0.0, 0.0
                for k in range(n_obs):
                    dx = px - (obstacles[k, 0] + obstacles[k, 3] * t_ahead)
                    dy = py - (obstacles[k, 1] + obstacles[k, 4] * t_ahead)
                    radius = obstacles[k, 2] + obstacles[k, 5] * t_ahead
                    dist = math.sqrt(dx * dx + dy * dy)
                    if dist - radius >= best:
                        continue
                    inv = 1.0 / max(dist, 1e-6)
                    distinct = True
                    for t in range(n_taken):     # another direction than those taken
                        if dx * inv * taken_x[t] + dy * inv * taken_y[t] >= separation_cos:
                            distinct = False
                            break
                    if distinct:
                        best, bx, by, bd, br = dist - radius, dx, dy, dist, radius
                if best == math.inf:
                    break
                d = max(bd, 1e-6)
                nx, ny = bx / d, by / d
                taken_x[n_taken] = nx
                taken_y[n_taken] = ny
                n_taken += 1
                head = nx * (d_vec[i, 0] + jx) + ny * (d_vec[i, 1] + jy)
                row = (i * c + m) * per_circle + j
                for jj in range(i + 1):
                    for b in range(2):
                        rows[row, 2 * jj + b] = nx * p_mat[jj, 0, b] + ny * p_mat[jj, 1, b] + head * b2[jj, b]
                free = nx * f_vec[i, 0] + ny * f_vec[i, 1] + (nx * jx + ny * jy) * f_vec[i, 2]
                if d - br < reach_m:
                    lb[row] = br - d - free
