"""The kinematic plant's integration, compiled: the substeps of one control period.

In numpy the four RK4 substeps of a control step (with the wheel acceleration limit) cost about
0.25 ms, more than the real-time NMPC's step; this loop computes the same numbers as
:func:`ddmpc.model.rk4_step` applied substep by substep (tested). Cached on disk by numba.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["advance_unicycle"]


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
