"""Nonlinear MPC with CasADi and IPOPT: single shooting and multiple shooting.

The NLP is built once, at construction. Everything that changes at run time is a
parameter of that one NLP: the measured state, the reference window (states and
feed-forward inputs), the previous command (for the input-change cost), the stage-wise
weights and the obstacle circles. Changing any of them, the weights included, never
rebuilds the solver (:attr:`NonlinearMpc.build_count` stays 1).

Problem, with ``e_k = x_k - x_ref_k`` (reference headings aligned to the robot's)::

    min  sum_{k=1}^{N-1} e_k' Q_k e_k + e_N' Q_e e_N
       + sum_{k=0}^{N-1} (u_k - u_ref_k)' R_k (u_k - u_ref_k) + (u_k - u_{k-1})' Rd_k (u_k - u_{k-1})
       + rho * sum(slack)
    s.t. x_{k+1} = F(x_k, u_k)                 (RK4 or Euler; constraints in multiple shooting,
                                                 substituted in single shooting)
         |u_k| <= wheel bound, |u_k - u_{k-1}| <= a_max dt, optional |v|, |omega| bounds
         ||p_k - c_j||^2 >= (r_j + margin)^2 - slack_kj, slack >= 0   (soft obstacle circles)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ddmpc.control.base import Controller, Solution, SolveStatus, as_moving_circles
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.model import RobotParams
from ddmpc.reference import RefWindow

#: an unused obstacle slot: far away, at rest
PARKED_OBSTACLE = (1e6, 1e6, 0.0, 0.0, 0.0, 0.0)

__all__ = ["NmpcConfig", "NonlinearMpc", "casadi_step"]


@dataclass(frozen=True)
class NmpcConfig:
    """Configuration of :class:`NonlinearMpc`.

    horizon : N (steps), [1, 1000].
    control_horizon : v (steps), 1 <= v <= N; 0 means v = N. After v the input is held,
        ``u_k = u_{v-1}`` (the tutorial's definition): only 2 v input variables.
    dt_s : control period (s).
    weights : initial :class:`MpcWeights`; change at run time with ``set_weights``.
    shooting : 'multiple' or 'single'.
    integrator : 'rk4' or 'euler' inside the prediction.
    max_iter : IPOPT iteration limit per step.
    warm_start : start from the shifted previous solution.
    warm_start_duals : also pass the previous multipliers and use IPOPT's warm-start mode
        (``warm_start_init_point``, small bound pushes, ``mu_init`` 1e-3); without it only the
        primal guess is shifted and IPOPT starts its barrier from ``mu_init`` 0.1.
    linear_solver : IPOPT's linear solver ('mumps' ships with CasADi).
    tol : IPOPT tolerance.
    n_obstacles : number of obstacle circles passed as parameters (0 = none).
    footprint_offsets_m : centres ``(c, 2)`` in the body frame of the circles that cover the
        robot (one circle at the centre for a round robot, a few along a rectangle); each must
        keep clear of every obstacle circle.
    obstacle_penalty : exact-penalty weight rho on the obstacle slacks.
    time_budget_s : a step slower than this falls back (IPOPT's wall-time limit is set too).
    """

    horizon: int
    dt_s: float
    weights: MpcWeights = field(default_factory=MpcWeights)
    control_horizon: int = 0
    shooting: str = "multiple"
    integrator: str = "rk4"
    max_iter: int = 100
    warm_start: bool = True
    warm_start_duals: bool = True
    linear_solver: str = "mumps"
    tol: float = 1e-8
    n_obstacles: int = 0
    footprint_offsets_m: tuple = ((0.0, 0.0),)
    obstacle_penalty: float = 1e3
    time_budget_s: float = math.inf

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 1000):
            raise ValueError(f"controller.horizon: must be an integer in [1, 1000], got {self.horizon!r}")
        v = self.control_horizon
        if not (isinstance(v, int) and 0 <= v <= self.horizon):
            raise ValueError(f"controller.control_horizon: must be an integer in [1, horizon={self.horizon}] "
                             f"(0 = horizon), got {v!r}")
        if self.shooting not in ("multiple", "single"):
            raise ValueError(f"controller.shooting: must be 'multiple' or 'single', got {self.shooting!r}")
        if self.integrator not in ("rk4", "euler"):
            raise ValueError(f"controller.integrator: must be 'rk4' or 'euler', got {self.integrator!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"controller.max_iter: must be an integer >= 1, got {self.max_iter!r}")
        if not (isinstance(self.n_obstacles, int) and 0 <= self.n_obstacles <= 100):
            raise ValueError(f"controller.n_obstacles: must be an integer in [0, 100], got {self.n_obstacles!r}")


def casadi_step(x, u, dt_s: float, wheel_base_m: float, integrator: str):
    """The discrete model as CasADi expressions (same closed-form RK4 as ``ddmpc.model``)."""
    v = 0.5 * (u[0] + u[1])
    omega = (u[1] - u[0]) / wheel_base_m
    if integrator == "euler":
        return ca.vertcat(x[0] + dt_s * v * ca.cos(x[2]), x[1] + dt_s * v * ca.sin(x[2]), x[2] + dt_s * omega)
    thm = x[2] + 0.5 * dt_s * omega
    th1 = x[2] + dt_s * omega
    k = dt_s / 6.0 * v
    return ca.vertcat(x[0] + k * (ca.cos(x[2]) + 4 * ca.cos(thm) + ca.cos(th1)),
                      x[1] + k * (ca.sin(x[2]) + 4 * ca.sin(thm) + ca.sin(th1)),
                      th1)


class NonlinearMpc(Controller):
    """CasADi + IPOPT NMPC (names ``nmpc-ms`` and ``nmpc-ss``)."""

    def __init__(self, robot: RobotParams, config: NmpcConfig) -> None:
        super().__init__(robot, config.dt_s, config.horizon, config.time_budget_s)
        self.config = config
        self.name = "nmpc-ms" if config.shooting == "multiple" else "nmpc-ss"
        self.build_count = 0
        self._stage_weights = StageWeights.from_weights(config.weights, config.horizon)
        self._obstacles = np.tile(PARKED_OBSTACLE, (config.n_obstacles, 1))
        self._build()
        self._warm: dict | None = None

    # --- problem construction (once) ------------------------------------------------
    def _build(self) -> None:
        cfg, robot = self.config, self.robot
        n, n_obs = cfg.horizon, cfg.n_obstacles
        self._dual_warm = cfg.warm_start and cfg.warm_start_duals
        x0 = ca.SX.sym("x0", 3)
        xref = ca.SX.sym("xref", 3, n + 1)
        uref = ca.SX.sym("uref", 2, n)
        u_prev = ca.SX.sym("u_prev", 2)
        q = ca.SX.sym("q", 3, n)
        r = ca.SX.sym("r", 2, n)
        rd = ca.SX.sym("rd", 2, n)
        obs = ca.SX.sym("obs", 6, n_obs)     # [x, y, r, vx, vy, growth] each
        # parameter layout: the order of _pack()
        p = ca.vertcat(x0, ca.vec(xref), ca.vec(uref), u_prev, ca.vec(q.T), ca.vec(r.T), ca.vec(rd.T), ca.vec(obs))

        v = cfg.control_horizon or n
        self._v = v
        u_free = ca.SX.sym("u", 2, v)
        # held after the control horizon: stage k uses input min(k, v - 1)
        u = ca.horzcat(*[u_free[:, min(k, v - 1)] for k in range(n)])
        if cfg.shooting == "multiple":
            xs = ca.SX.sym("x", 3, n + 1)
            states = [xs[:, k] for k in range(n + 1)]
        else:
            xs = None
            states = [x0]
            for k in range(n):
                states.append(casadi_step(states[-1], u[:, k], cfg.dt_s, robot.wheel_base_m, cfg.integrator))
        slack = ca.SX.sym("s", n_obs, n) if n_obs else ca.SX(0, n)

        cost = 0
        g, lbg, ubg = [], [], []
        rate = robot.max_wheel_accel_mps2 * cfg.dt_s
        if cfg.shooting == "multiple":
            g.append(states[0] - x0)
            lbg += [0.0] * 3
            ubg += [0.0] * 3
        for k in range(n):
            uk = u[:, k]
            prev = u_prev if k == 0 else u[:, k - 1]
            if cfg.shooting == "multiple":
                g.append(states[k + 1] - casadi_step(states[k], uk, cfg.dt_s, robot.wheel_base_m, cfg.integrator))
                lbg += [0.0] * 3
                ubg += [0.0] * 3
            e = states[k + 1] - xref[:, k + 1]
            cost += ca.dot(q[:, k] * e, e)
            du = uk - uref[:, k]
            cost += ca.dot(r[:, k] * du, du)
            dd = uk - prev
            cost += ca.dot(rd[:, k] * dd, dd)
            g.append(dd)
            lbg += [-rate] * 2
            ubg += [rate] * 2
            if robot.twist_limits_tighter:
                g.append(ca.vertcat(0.5 * (uk[0] + uk[1]), (uk[1] - uk[0]) / robot.wheel_base_m))
                v_low, v_high = robot.linear_speed_range_mps
                lbg += [v_low, -robot.max_angular_speed_radps]
                ubg += [v_high, robot.max_angular_speed_radps]
            xk = states[k + 1]
            t_ahead = (k + 1) * cfg.dt_s
            for j in range(n_obs):
                # a moving obstacle stands where its velocity takes it by then, its margin grown
                centre = obs[:2, j] + obs[3:5, j] * t_ahead
                radius = obs[2, j] + obs[5, j] * t_ahead
                for ox, oy in cfg.footprint_offsets_m:
                    pos = ca.vertcat(xk[0] + ca.cos(xk[2]) * ox - ca.sin(xk[2]) * oy,
                                     xk[1] + ca.sin(xk[2]) * ox + ca.cos(xk[2]) * oy)
                    d2 = ca.sumsqr(pos - centre)
                    g.append(d2 - radius ** 2 + slack[j, k])
                    lbg.append(0.0)
                    ubg.append(ca.inf)
                cost += cfg.obstacle_penalty * slack[j, k]

        parts = [ca.vec(u_free)]
        if xs is not None:
            parts.append(ca.vec(xs))
        if n_obs:
            parts.append(ca.vec(slack))
        w = ca.vertcat(*parts)
        self._nu = 2 * v
        self._nx = 3 * (n + 1) if xs is not None else 0
        self._ns = n_obs * n
        umax = robot.max_wheel_speed_mps
        self._lbx = np.concatenate([np.full(self._nu, -umax), np.full(self._nx, -np.inf), np.zeros(self._ns)])
        self._ubx = np.concatenate([np.full(self._nu, umax), np.full(self._nx, np.inf), np.full(self._ns, np.inf)])
        self._lbg = np.array(lbg)
        self._ubg = np.array(ubg)
        opts = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": cfg.max_iter, "ipopt.tol": cfg.tol,
            "ipopt.acceptable_tol": 1e-6,
            # Warm starts are only worth it if IPOPT does not push the guess back into the interior.
            "ipopt.warm_start_init_point": "yes" if self._dual_warm else "no",
            "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
            "ipopt.mu_init": 1e-3 if self._dual_warm else 0.1,
            "ipopt.linear_solver": cfg.linear_solver,
        }
        if math.isfinite(cfg.time_budget_s):
            opts["ipopt.max_wall_time"] = max(cfg.time_budget_s, 1e-6)
        self.solver = ca.nlpsol("nmpc", "ipopt", {"x": w, "f": cost, "g": ca.vertcat(*g), "p": p}, opts)
        self._predict = ca.Function("predict", [w, p], [ca.horzcat(*states)])
        self.build_count += 1

    # --- runtime parameters ---------------------------------------------------------
    def set_weights(self, weights: MpcWeights | StageWeights) -> None:
        """Change the weights from the next step on; the solver is not rebuilt."""
        if isinstance(weights, MpcWeights):
            weights = StageWeights.from_weights(weights, self.horizon)
        weights.check(self.horizon)
        self._stage_weights = weights

    @property
    def stage_weights(self) -> StageWeights:
        """The weights the next step will use."""
        return self._stage_weights

    def set_obstacles(self, circles: np.ndarray) -> None:
        """Obstacle circles ``(k, 3)`` of ``[x_m, y_m, radius_m]``, the radius already grown by the
        footprint circles' radius and the safety margin, or moving ones ``(k, 6)`` with
        ``[vx_mps, vy_mps, growth_mps]`` (stage ``k`` is kept from where each will be then); at
        most ``n_obstacles`` are used (pass the nearest first), the rest are parked far away.
        Takes effect at the next step."""
        circles = as_moving_circles(circles)
        n = self.config.n_obstacles
        self._obstacles = np.tile(PARKED_OBSTACLE, (n, 1))
        self._obstacles[: min(n, len(circles))] = circles[:n]

    def _pack(self, state: np.ndarray, ref: RefWindow) -> np.ndarray:
        sw = self._stage_weights
        q = sw.q if ref.state_weight_scale is None else sw.q * ref.state_weight_scale
        return np.concatenate([state, ref.states.reshape(-1), ref.wheels.reshape(-1), self.last_command,
                               q.T.reshape(-1), sw.r.T.reshape(-1), sw.r_delta.T.reshape(-1),
                               self._obstacles.reshape(-1)])

    def _reset(self):
        self._warm = None

    def _initial_guess(self, state: np.ndarray, ref: RefWindow) -> np.ndarray:
        n = self.horizon
        if self._warm is not None and self.config.warm_start:
            prev = self._warm["x"]
            u = prev[: self._nu].reshape(self._v, 2)
            u = np.vstack([u[1:], u[-1:]])
            parts = [u.reshape(-1)]
            if self._nx:
                xs = prev[self._nu:self._nu + self._nx].reshape(n + 1, 3)
                xs = np.vstack([state, xs[2:], xs[-1:]])
                # The measured heading is wrapped to (-pi, pi]; the previous plan's headings are
                # continuous. Shift them by the 2 pi the measurement jumped, or at a wrap the
                # guess is a full turn off and IPOPT needs tens of iterations to undo it.
                xs[1:, 2] += 2 * np.pi * np.round((state[2] - xs[1, 2]) / (2 * np.pi))
                parts.append(xs.reshape(-1))
            if self._ns:
                parts.append(np.zeros(self._ns))
            return np.concatenate(parts)
        u = np.clip(ref.wheels[: self._v], -self.robot.max_wheel_speed_mps, self.robot.max_wheel_speed_mps)
        parts = [u.reshape(-1)]
        if self._nx:
            parts.append(ref.states.reshape(-1))
        if self._ns:
            parts.append(np.zeros(self._ns))
        return np.concatenate(parts)

    def _solve(self, state, ref):
        n = self.horizon
        p = self._pack(state, ref)
        args = {"x0": self._initial_guess(state, ref), "p": p, "lbx": self._lbx, "ubx": self._ubx,
                "lbg": self._lbg, "ubg": self._ubg}
        if self._warm is not None and self._dual_warm:
            args["lam_x0"] = self._warm["lam_x"]
            args["lam_g0"] = self._warm["lam_g"]
        sol = self.solver(**args)
        stats = self.solver.stats()
        ret = stats.get("return_status", "")
        iterations = int(stats.get("iter_count", 0))
        x = np.asarray(sol["x"]).reshape(-1)
        if stats.get("success") or ret == "Solved_To_Acceptable_Level":
            status = SolveStatus.OK
        elif ret == "Maximum_Iterations_Exceeded":
            status = SolveStatus.MAX_ITER
        elif ret in ("Infeasible_Problem_Detected", "Restoration_Failed"):
            status = SolveStatus.INFEASIBLE
        elif ret == "Maximum_WallTime_Exceeded":
            status = SolveStatus.TIMEOUT
        else:
            status = SolveStatus.FAILED
        if status in (SolveStatus.OK, SolveStatus.MAX_ITER):
            self._warm = {"x": x, "lam_x": np.asarray(sol["lam_x"]).reshape(-1),
                          "lam_g": np.asarray(sol["lam_g"]).reshape(-1)}
        else:
            self._warm = None
        held = x[: self._nu].reshape(self._v, 2)
        inputs = held[np.minimum(np.arange(n), self._v - 1)]
        predicted = np.asarray(self._predict(x, p)).T
        return Solution(inputs, predicted, status, iterations, "" if status == SolveStatus.OK else ret)

