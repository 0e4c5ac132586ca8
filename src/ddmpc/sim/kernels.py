"""The kinematic plant's integration, compiled: the substeps of one control period.

In numpy the four RK4 substeps of a control step (with the wheel acceleration limit) cost about
0.25 ms, more than the real-time NMPC's step; this loop computes the same numbers as
:func:`ddmpc.model.rk4_step` applied substep by substep (tested). Cached on disk by numba.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["advance_unicycle", "travel_and_turn"]


@nb.njit(cache=True)
def advance_unicycle(state, wheels, target, substeps, h_s, max_change_mps, accel_limit, wheel_base_m, path_out):
    """Advance ``state`` ``(3,)`` by ``substeps`` RK4 steps of ``h_s``, the wheel speeds
    ``wheels`` ``(2,)`` moving towards ``target`` by at most ``max_change_mps`` a substep (when
    ``accel_limit``). Writes each substep's pose into ``path_out`` ``(substeps, 3)``, updates
    ``state`` and ``wheels`` in place."""
    x, y, th = state[0], state[1], state[2]
    wl, wr = wheels[0], wheels[1]
    for i in range(substeps):
        if accel_limit:
            wl += min(max(target[0] - wl, -max_change_mps), max_change_mps)
            wr += min(max(target[1] - wr, -max_change_mps), max_change_mps)
        else:
            wl, wr = target[0], target[1]
        v = 0.5 * (wl + wr)
        omega = (wr - wl) / wheel_base_m
        thm = th + 0.5 * h_s * omega
        th1 = th + h_s * omega
        k = h_s / 6.0 * v
        x += k * (math.cos(th) + 4.0 * math.cos(thm) + math.cos(th1))
        y += k * (math.sin(th) + 4.0 * math.sin(thm) + math.sin(th1))
        th = th + h_s * omega
        path_out[i, 0] = x
        path_out[i, 1] = y
        path_out[i, 2] = th
    state[0], state[1], state[2] = x, y, th
    wheels[0], wheels[1] = wl, wr


@nb.njit(cache=True)
def travel_and_turn(start, poses, wheel_base_m):
    """``(left_m, right_m, turn_rad)``: :func:`~ddmpc.sim.odometry.wheel_travel_from_poses` and
    :func:`~ddmpc.sim.odometry.heading_change_rad` in one compiled pass over ``poses`` ``(k, 3)``
    from ``start`` ``(3,)`` (the plant asks both every control period; in numpy they cost about
    25 us a period, a fifth of the sine's whole simulated tick). The same formulas, piece by
    piece (a test checks they agree)."""
    two_pi = 2.0 * math.pi
    left = 0.0
    right = 0.0
    turned = 0.0
    px, py, pth = start[0], start[1], start[2]
    for i in range(poses.shape[0]):
        x, y, th = poses[i, 0], poses[i, 1], poses[i, 2]
        turn = (th - pth + math.pi) % two_pi - math.pi       # wrap_angle's formula
        mid = pth + 0.5 * turn
        ds = (x - px) * math.cos(mid) + (y - py) * math.sin(mid)
        half = 0.5 * wheel_base_m * turn
        left += ds - half
        right += ds + half
        turned += turn
        px, py, pth = x, y, th
    return left, right, turned
