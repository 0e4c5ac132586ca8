"""Linear MPC in the lifted (condensed) form of the classic MPC tutorial.

Each step the model is linearised about the reference window, giving the error dynamics
``e_{k+1} = A_k e_k + B_k du_k + c_k`` with ``e = x - x_ref`` (heading wrapped),
``du = u - u_ref`` and ``c_k`` the model's residual along the reference. Stacking the
horizon gives the lifted prediction

    E = O e_0 + M dU + w,

with ``E = [e_1 .. e_f]`` over the prediction horizon ``f`` and ``dU = [du_0 .. du_{v-1}]``
over the control horizon ``v`` (``du`` held constant after ``v``). The cost is

    E' W4 E + dDelta' W3 dDelta + dU' R dU,

with W4 the tracking weight, W3 the input-change weight and R the weight on u - u_ref.
The unconstrained problem has the closed form ``dU = -H^{-1} g``; the constrained one
adds wheel-speed bounds and input-change (acceleration) bounds and goes to a dense QP
solver.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from ddmpc.control.base import Controller, Solution, SolveStatus
from ddmpc.control.qp import make_qp_solver
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.model import RobotParams, discrete_linearize, wrap_angle
from ddmpc.reference import RefWindow

__all__ = ["LmpcConfig", "LinearMpc", "lifted_matrices", "unicycle_lifted_matrices", "error_dynamics"]


@dataclass(frozen=True)
class LmpcConfig:
    """Configuration of :class:`LinearMpc`.

    horizon : prediction horizon f (steps), >= 1.
    control_horizon : control horizon v (steps), 1 <= v <= f; 0 means v = f.
    dt_s : control period (s).
    weights : :class:`MpcWeights`.
    constrained : solve the QP with bounds (True) or the closed form (False).
    qp_solver : 'daqp' (dense active set, default: measured fastest here) or 'osqp'.
    integrator : 'rk4' or 'euler', the discretisation that is linearised.
    time_budget_s : a step slower than this falls back to the previous plan.
    """

    horizon: int
    dt_s: float
    control_horizon: int = 0
    weights: MpcWeights = field(default_factory=MpcWeights)
    constrained: bool = True
    qp_solver: str = "daqp"
    integrator: str = "rk4"
    time_budget_s: float = math.inf

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 1000):
            raise ValueError(f"controller.horizon: must be an integer in [1, 1000], got {self.horizon!r}")
        v = self.control_horizon
        if not (isinstance(v, int) and 0 <= v <= self.horizon):
            raise ValueError(f"controller.control_horizon: must be an integer in [1, horizon={self.horizon}] "
                             f"(0 = horizon), got {v!r}")
        if self.integrator not in ("rk4", "euler"):
            raise ValueError(f"controller.integrator: must be 'rk4' or 'euler', got {self.integrator!r}")

    @property
    def v(self) -> int:
        return self.control_horizon or self.horizon


def error_dynamics(ref: RefWindow, dt_s: float, wheel_base_m: float, integrator: str = "rk4",
                   horizon: int | None = None):
    """Linearise the discrete model about ``ref``.

    Returns ``A`` ``(f, 3, 3)``, ``B`` ``(f, 3, 2)`` and ``c`` ``(f, 3)`` such that
    ``e_{k+1} ~= A_k e_k + B_k du_k + c_k``; ``c_k`` is the model's step from the
    reference point minus the next reference point (heading wrapped).
    """
    f = horizon or len(ref.wheels)
    xr, ur = ref.states[: f + 1], ref.wheels[:f]
    x_next, a, b = discrete_linearize(xr[:-1], ur, dt_s, wheel_base_m, integrator)
    c = x_next - xr[1:]
    c[:, 2] = wrap_angle(c[:, 2])
    return a, b, c


def lifted_matrices(a: np.ndarray, b: np.ndarray, control_horizon: int, c: np.ndarray | None = None):
    """Lifted prediction matrices of a linear time-varying system.

    For ``x_{k+1} = A_k x_k + B_k u_k (+ c_k)`` with ``a`` ``(f, n, n)``, ``b`` ``(f, n, m)``,
    returns ``O`` ``(f n, n)``, ``M`` ``(f n, v m)`` and ``w`` ``(f n,)`` such that
    ``[x_1 .. x_f] = O x_0 + M [u_0 .. u_{v-1}] + w``, inputs after ``v`` held at ``u_{v-1}``.
    """
    f, n, m = b.shape
    v = control_horizon
    # (I - S) X = [A_0 x0; 0..] + blkdiag(B) U + c, with S the block sub-diagonal of A_1..A_{f-1}:
    # one triangular solve gives all of O, M and w at once.
    lower = np.eye(f * n)
    for k in range(1, f):
        lower[k * n:(k + 1) * n, (k - 1) * n:k * n] = -a[k]
    rhs = np.zeros((f * n, n + f * m + 1))
    rhs[:n, :n] = a[0]
    for k in range(f):
        rhs[k * n:(k + 1) * n, n + k * m:n + (k + 1) * m] = b[k]
    if c is not None:
        rhs[:, -1] = c.reshape(-1)
    sol = solve_triangular(lower, rhs, lower=True, unit_diagonal=True, check_finite=False)
    o = sol[:, :n]
    m_full = sol[:, n:n + f * m]
    mm = m_full[:, : v * m].copy()
    if v < f:
        mm[:, (v - 1) * m:] += m_full[:, v * m:].reshape(f * n, f - v, m).sum(axis=1)
    return o, mm, sol[:, -1]


@functools.lru_cache(maxsize=16)
def _causal_mask(f: int) -> np.ndarray:
    mask = np.tri(f)[:, None, :, None]
    mask.setflags(write=False)
    return mask


def unicycle_lifted_matrices(a: np.ndarray, b: np.ndarray, control_horizon: int, c: np.ndarray):
    """:func:`lifted_matrices` for the unicycle's Jacobians, in closed form.

    The unicycle's ``A_k`` is the identity plus a third column ``g_k`` with ``g_k[2] = 0``
    (the heading rate does not depend on the position), and such matrices multiply by
    adding their columns: ``A_i ... A_j = I + (g_i + ... + g_j) e_3'``. So every block of
    the lifted matrices follows from prefix sums, with no products and no solve:
    ``M[i, j] = B_j + (G_{i+1} - G_{j+1}) B_j[2]`` for ``j <= i``.
    """
    f = b.shape[0]
    v = control_horizon
    d = np.cumsum(a[:, :, 2], axis=0)                  # G_{k+1}, (f, 3); heading entry fixed below
    d[:, 2] = 0.0
    b2 = b[:, 2, :]                                    # (f, 2)
    # M[i, :, j, :] = (B_j - G_{j+1} B_j[2]) + G_{i+1} B_j[2], masked to j <= i
    part_j = b.transpose(1, 0, 2) - d.T[:, :, None] * b2[None, :, :]      # (3, f, 2)
    m4 = part_j[None] + d[:, :, None, None] * b2[None, None, :, :]       # (f, 3, f, 2)
    m4 *= _causal_mask(f)
    m_full = m4.reshape(3 * f, 2 * f)
    mm = m_full[:, : 2 * v].copy() if v < f else m_full
    if v < f:
        mm[:, 2 * (v - 1):] += m4[:, :, v:, :].sum(axis=2).reshape(3 * f, 2)
    o = np.zeros((f, 3, 3))
    o[:, 0, 0] = o[:, 1, 1] = o[:, 2, 2] = 1.0
    o[:, :, 2] += d
    c_heading = c[:, 2]
    w = np.cumsum(c, axis=0) + d * np.cumsum(c_heading)[:, None] - np.cumsum(d * c_heading[:, None], axis=0)
    return o.reshape(3 * f, 3), mm, w.reshape(-1)


class LinearMpc(Controller):
    """Lifted linear MPC (names ``lmpc`` and ``lmpc-unconstrained``)."""

    # Linearised about a reference at rest, the unicycle cannot move sideways: no point goals.
    supports_point_tracking = False

    def __init__(self, robot: RobotParams, config: LmpcConfig) -> None:
        super().__init__(robot, config.dt_s, config.horizon, config.time_budget_s)
        self.config = config
        self.name = "lmpc" if config.constrained else "lmpc-unconstrained"
        f, v = config.horizon, config.v
        self._f, self._v = f, v
        # Expansion T: full dU (2f) from the control-horizon dU (2v).
        t = np.zeros((2 * f, 2 * v))
        for k in range(f):
            j = min(k, v - 1)
            t[2 * k:2 * k + 2, 2 * j:2 * j + 2] = np.eye(2)
        self._t = t
        # Differencing D: Delta_k = u_k - u_{k-1}.
        self._d = np.eye(2 * f) - np.eye(2 * f, k=-2)
        self.set_weights(config.weights)
        d = self._d
        # Rate rows: Delta_k for k < v in terms of z, bounds shifted by the reference's change.
        self._a_rate = (d @ t)[: 2 * v]
        self._rate_max = robot.max_wheel_accel_mps2 * config.dt_s
        self._twist_rows, self._twist_limits = self._twist_constraint_rows(robot, v)
        m = len(self._a_rate) + len(self._twist_rows)
        self._a = np.vstack([self._a_rate, self._twist_rows]) if len(self._twist_rows) else self._a_rate
        self.qp = make_qp_solver(config.qp_solver, 2 * v, m) if config.constrained else None
        self._delta0 = np.zeros(2 * f)

    @staticmethod
    def _twist_constraint_rows(robot: RobotParams, v: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows bounding v and omega over the control horizon, where they are tighter than the
        wheel bound (otherwise they could never be active), and their limits."""
        rows, limits = [], []
        wheel = robot.max_wheel_speed_mps
        if robot.max_linear_speed_mps < wheel:
            rows.append([0.5, 0.5])
            limits.append(robot.max_linear_speed_mps)
        if robot.max_angular_speed_radps * robot.wheel_base_m < 2 * wheel:
            rows.append([-1.0 / robot.wheel_base_m, 1.0 / robot.wheel_base_m])
            limits.append(robot.max_angular_speed_radps)
        if not rows:
            return np.zeros((0, 2 * v)), np.zeros(0)
        return np.kron(np.eye(v), np.array(rows)), np.tile(limits, v)

    def set_weights(self, weights: MpcWeights | StageWeights) -> None:
        """Change the weights from the next step on (adaptive weights); nothing is rebuilt,
        only the input part of the Hessian (a few small products) is recomputed."""
        sw = weights if isinstance(weights, StageWeights) else StageWeights.from_weights(weights, self._f)
        sw.check(self._f)
        t, d = self._t, self._d
        self._w4 = sw.q.reshape(-1)
        w3 = sw.r_delta.reshape(-1)
        r = sw.r.reshape(-1)
        # The input part of the Hessian does not depend on the linearisation.
        self._h_input = 2.0 * t.T @ (d.T @ (w3[:, None] * d) + np.diag(r)) @ t
        self._g_delta = 2.0 * t.T @ d.T * w3   # (2v, 2f): times the input change at dU = 0
        self._g_r = 2.0 * t.T * r              # (2v, 2f): times u_lin - u_ref
        self._stage_weights = sw

    def _reset(self):
        if self.qp is not None:
            self.qp.reset()

    def condensed_qp(self, state: np.ndarray, ref: RefWindow, lin_states: np.ndarray | None = None,
                     lin_inputs: np.ndarray | None = None):
        """The condensed problem of this step in ``z``, the input deviation from the
        linearisation inputs over the control horizon.

        The model is linearised about ``lin_states`` ``(f+1, 3)`` / ``lin_inputs`` ``(f, 2)``;
        by default about the reference itself (the tutorial's LMPC). The real-time NMPC passes
        the rollout of its previous plan instead.

        Returns ``(H (2v, 2v), g (2v,), prediction)`` where ``prediction(z)`` gives the
        predicted states ``(f+1, 3)`` and the inputs ``(f, 2)`` for a solution ``z``.
        """
        cfg, f = self.config, self._f
        xl = ref.states[: f + 1] if lin_states is None else lin_states
        ul = ref.wheels[:f] if lin_inputs is None else lin_inputs
        a, b, c = error_dynamics(RefWindow(xl, ul), cfg.dt_s, self.robot.wheel_base_m, cfg.integrator, f)
        dx0 = state - xl[0]
        dx0[2] = wrap_angle(dx0[2])
        o, mm, w = unicycle_lifted_matrices(a, b, self._v, c)
        lin_err = (xl[1:] - ref.states[1:f + 1])
        lin_err[:, 2] = wrap_angle(lin_err[:, 2])
        drift = o @ dx0 + w
        free = lin_err.reshape(-1) + drift
        w4 = self._w4 if ref.state_weight_scale is None else self._w4 * np.tile(ref.state_weight_scale, f)
        mw = mm.T * w4
        h = 2.0 * (mw @ mm) + self._h_input
        delta0 = self._delta0
        delta0[:2] = ul[0] - self.last_command
        delta0[2:] = (ul[1:] - ul[:-1]).reshape(-1)
        g = 2.0 * (mw @ free) + self._g_delta @ delta0
        if lin_inputs is not None:
            g += self._g_r @ (ul - ref.wheels[:f]).reshape(-1)

        def prediction(z):
            predicted = np.empty((f + 1, 3))
            predicted[0] = state
            predicted[1:] = xl[1:] + (drift + mm @ z).reshape(f, 3)
            return predicted, ul + (self._t @ z).reshape(f, 2)

        return h, g, prediction

    def _linearisation_point(self, state: np.ndarray, ref: RefWindow):
        """``(states, inputs)`` to linearise about, or ``(None, None)`` for the reference."""
        return None, None

    def _solve(self, state, ref):
        f, v = self._f, self._v
        xl, ul = self._linearisation_point(state, ref)
        h, g, prediction = self.condensed_qp(state, ref, xl, ul)
        u_lin = ref.wheels[:f] if ul is None else ul
        iterations, status = 0, SolveStatus.OK
        if self.qp is None:
            z = cho_solve(cho_factor(h, check_finite=False), -g, check_finite=False)
        else:
            umax = self.robot.max_wheel_speed_mps
            lb_z = (-umax - u_lin[:v]).reshape(-1)
            ub_z = (umax - u_lin[:v]).reshape(-1)
            # z is held after v, so the last block must keep every tail input in bounds.
            tail = u_lin[v - 1:]
            lb_z[-2:] = -umax - tail.min(axis=0)
            ub_z[-2:] = np.maximum(umax - tail.max(axis=0), lb_z[-2:])
            delta0 = self._delta0[: 2 * v]
            lb_a = -self._rate_max - delta0
            ub_a = self._rate_max - delta0
            if len(self._twist_rows):
                twist_lin = self._twist_rows @ u_lin[:v].reshape(-1)
                lim = self._twist_limits
                lb_a = np.concatenate([lb_a, -lim - twist_lin])
                ub_a = np.concatenate([ub_a, lim - twist_lin])
            res = self.qp.solve(h, g, self._a, lb_a, ub_a, lb_z, ub_z)
            z, status, iterations = res.z, res.status, res.iterations
        predicted, inputs = prediction(z)
        return Solution(inputs, predicted, status, iterations)
