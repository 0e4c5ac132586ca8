"""The lifted LMPC's QP written plainly in CVXPY: the readable reference formulation.

Not for the control loop (it rebuilds the problem every call, as user scripts do); it
exists so the condensed, hand-assembled QP of :class:`~ddmpc.control.lmpc.LinearMpc` can
be checked against an independent, sparse formulation of the same problem:
states as variables, dynamics as equality constraints. Needs the ``cvxpy`` extra.
"""

from __future__ import annotations

import numpy as np

from ddmpc.control.lmpc import LinearMpc, error_dynamics
from ddmpc.model import wrap_angle
from ddmpc.reference import RefWindow

__all__ = ["solve_lmpc_with_cvxpy"]


def solve_lmpc_with_cvxpy(mpc: LinearMpc, state: np.ndarray, ref: RefWindow,
                          last_command: np.ndarray | None = None) -> np.ndarray:
    """Solve the step's QP of ``mpc`` with CVXPY; returns the wheel-speed plan ``(f, 2)`` (m/s)."""
    import cvxpy as cp

    cfg, robot = mpc.config, mpc.robot
    f, v = cfg.horizon, cfg.v
    w = cfg.weights
    a, b, c = error_dynamics(ref, cfg.dt_s, robot.wheel_base_m, cfg.integrator, f)
    ur = ref.wheels[:f]
    u_prev = mpc.last_command if last_command is None else last_command
    e0 = state - ref.states[0]
    e0[2] = wrap_angle(e0[2])

    u = cp.Variable((v, 2))               # wheel speeds over the control horizon
    e = cp.Variable((f + 1, 3))           # state error, stages 0..f
    cost = 0
    cons = [e[0] == e0]
    u_seq = []
    for k in range(f):
        uk = u[min(k, v - 1)]            # the input is held after the control horizon
        duk = uk - ur[k]
        cons.append(e[k + 1] == a[k] @ e[k] + b[k] @ duk + c[k])
        u_seq.append(uk)
        q = w.q_e if k == f - 1 else w.q
        cost += cp.sum(cp.multiply(q, cp.square(e[k + 1])))
        cost += cp.sum(cp.multiply(w.r, cp.square(duk)))
        delta = uk - (u_prev if k == 0 else u_seq[k - 1])
        cost += cp.sum(cp.multiply(w.r_delta, cp.square(delta)))
        if cfg.constrained:
            cons.append(cp.abs(uk) <= robot.max_wheel_speed_mps)
            if k < v:
                cons.append(cp.abs(delta) <= robot.max_wheel_accel_mps2 * cfg.dt_s)
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL)
    return np.array([u.value[min(k, v - 1)] for k in range(f)])
