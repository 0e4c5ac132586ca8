"""External baselines written the way users write them today, behind ddmpc's controller
interface so they run in the same closed loop and are timed the same way.

* :class:`CvxpyLtvMpc` - a CVXPY LTV MPC: linearise about the reference, a parametrised
  problem (cp.Parameter, so CVXPY compiles it once), solved by OSQP every step.
* :class:`DoMpcController` - do-mpc's MPC with a discrete RK4 model, time-varying
  parameters for the reference, IPOPT.

Both need their optional packages (``make bench`` installs them).
"""

from __future__ import annotations

import numpy as np

from ddmpc.control.base import Controller, Solution, SolveStatus
from ddmpc.control.lmpc import error_dynamics
from ddmpc.control.nmpc import casadi_step
from ddmpc.control.weights import MpcWeights
from ddmpc.model import RobotParams, wrap_angle
from ddmpc.reference import RefWindow

__all__ = ["CvxpyLtvMpc", "DoMpcController"]


class CvxpyLtvMpc(Controller):
    """LTV MPC in CVXPY: error dynamics about the reference, states and inputs as variables."""

    name = "cvxpy-ltv"

    def __init__(self, robot: RobotParams, horizon: int, dt_s: float, weights: MpcWeights) -> None:
        super().__init__(robot, dt_s, horizon)
        import cvxpy as cp

        self._cp = cp
        n, w = horizon, weights
        self._a = [cp.Parameter((3, 3)) for _ in range(n)]
        self._b = [cp.Parameter((3, 2)) for _ in range(n)]
        self._c = cp.Parameter((n, 3))
        self._e0 = cp.Parameter(3)
        self._ur = cp.Parameter((n, 2))
        self._u_prev = cp.Parameter(2)
        self._du = cp.Variable((n, 2))
        self._e = cp.Variable((n + 1, 3))
        cons = [self._e[0] == self._e0]
        cost = 0
        rate = robot.max_wheel_accel_mps2 * dt_s
        for k in range(n):
            cons.append(self._e[k + 1] == self._a[k] @ self._e[k] + self._b[k] @ self._du[k] + self._c[k])
            q = w.q_e if k == n - 1 else w.q
            cost += cp.sum(cp.multiply(np.array(q), cp.square(self._e[k + 1])))
            cost += cp.sum(cp.multiply(np.array(w.r), cp.square(self._du[k])))
            uk = self._ur[k] + self._du[k]
            prev = self._u_prev if k == 0 else self._ur[k - 1] + self._du[k - 1]
            cons += [cp.abs(uk) <= robot.max_wheel_speed_mps, cp.abs(uk - prev) <= rate]
        self._problem = cp.Problem(cp.Minimize(cost), cons)

    def _solve(self, state, ref: RefWindow):
        a, b, c = error_dynamics(ref, self.dt_s, self.robot.wheel_base_m)
        for k in range(self.horizon):
            self._a[k].value = a[k]
            self._b[k].value = b[k]
        self._c.value = c
        e0 = state - ref.states[0]
        e0[2] = wrap_angle(e0[2])
        self._e0.value = e0
        self._ur.value = ref.wheels
        self._u_prev.value = self.last_command
        self._problem.solve(solver=self._cp.OSQP, warm_start=True, eps_abs=1e-6, eps_rel=1e-6)
        if self._problem.status not in ("optimal", "optimal_inaccurate"):
            return Solution(np.zeros((1, 2)), None, SolveStatus.FAILED, 0, self._problem.status)
        inputs = ref.wheels + self._du.value
        return Solution(inputs, ref.states + self._e.value, SolveStatus.OK, 0)


class DoMpcController(Controller):
    """do-mpc's MPC (IPOPT, orthogonal collocation off: a discrete model), as its docs show."""

    name = "do-mpc"

    def __init__(self, robot: RobotParams, horizon: int, dt_s: float, weights: MpcWeights) -> None:
        super().__init__(robot, dt_s, horizon)
        import do_mpc

        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", (3, 1))
        u = model.set_variable("_u", "u", (2, 1))
        xr = model.set_variable("_tvp", "xr", (3, 1))
        ur = model.set_variable("_tvp", "ur", (2, 1))
        model.set_rhs("x", casadi_step(x, u, dt_s, robot.wheel_base_m, "rk4"))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = horizon
        mpc.settings.t_step = dt_s
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
        e = x - xr
        q, r, qe = np.array(weights.q), np.array(weights.r), np.array(weights.q_e)
        lterm = sum(q[i] * e[i] ** 2 for i in range(3)) + sum(r[i] * (u[i] - ur[i]) ** 2 for i in range(2))
        mterm = sum(qe[i] * e[i] ** 2 for i in range(3))
        mpc.set_objective(lterm=lterm, mterm=mterm)
        mpc.set_rterm(u=np.array(weights.r_delta) + 1e-9)
        mpc.bounds["lower", "_u", "u"] = -robot.max_wheel_speed_mps
        mpc.bounds["upper", "_u", "u"] = robot.max_wheel_speed_mps
        template = mpc.get_tvp_template()
        self._window: RefWindow | None = None

        def tvp_fun(_t_now):
            w = self._window
            if w is None:          # do-mpc calls this once during setup
                return template
            for k in range(horizon + 1):
                # do-mpc's stage k costs x_k against tvp k: shift by one so stage k sees x_ref_{k+1}
                template["_tvp", k, "xr"] = w.states[min(k + 1, horizon)]
                template["_tvp", k, "ur"] = w.wheels[min(k, horizon - 1)]
            return template

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        self._mpc = mpc
        self._initialised = False

    def _reset(self):
        self._initialised = False

    def _solve(self, state, ref: RefWindow):
        self._window = ref
        if not self._initialised:
            self._mpc.x0 = state.reshape(3, 1)
            self._mpc.set_initial_guess()   # without it do-mpc sleeps inside make_step
            self._initialised = True
        u0 = np.asarray(self._mpc.make_step(state.reshape(3, 1))).reshape(-1)
        return Solution(u0.reshape(1, 2), None, SolveStatus.OK, 0)
