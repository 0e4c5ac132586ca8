"""Linear MPC in the lifted (condensed) form of the classic MPC tutorial.

Each step the model is linearised about the reference window, giving the error dynamics
``e_{k+1} = A_k e_k + B_k du_k + c_k`` with ``e = x - x_ref`` (heading wrapped),
``du = u - u_ref`` and ``c_k`` the model's residual along the reference. Stacking the
horizon gives the lifted prediction

    E = O e_0 + M dU + w,

with ``E = [e_1 .. e_f]`` over the prediction horizon ``f`` and ``dU = [du_0 .. du_{v-1}]``
over the control horizon ``v``. After ``v`` the input itself is held, ``u_k = u_{v-1}``, as the
tutorial defines the control horizon (so ``du_k = du_{v-1} + u_ref_{v-1} - u_ref_k``). The cost is

    E' W4 E + dDelta' W3 dDelta + dU' R dU,

with W4 the tracking weight, W3 the input-change weight and R the weight on u - u_ref.
The unconstrained problem has the closed form ``dU = -H^{-1} g``; the constrained one
adds wheel-speed bounds and input-change (acceleration) bounds and goes to a dense QP
solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ddmpc.control.base import Controller, Solution, SolveStatus, as_moving_circles
from ddmpc.control.condensing import Workspace, condense, obstacle_rows, predict
from ddmpc.control.qp import make_qp_solver
from ddmpc.control.riccati import solve_tracking_qp
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.model import RobotParams, discrete_linearize, wrap_angle
from ddmpc.reference import RefWindow

__all__ = ["LmpcConfig", "LinearMpc", "lifted_matrices", "error_dynamics", "QP_SOLVER_NAMES"]

QP_SOLVER_NAMES = ("auto", "daqp", "osqp", "riccati")
#: above this horizon 'auto' uses the Riccati interior-point solver (measured crossover)
RICCATI_FROM_HORIZON = 31
#: obstacle rows are active only for obstacles nearer than this to a predicted circle (m): a
#: farther one cannot be reached within the horizon, and an inactive row costs the QP nothing
OBSTACLE_REACH_M = 1.5
#: two rows of one footprint circle must face obstacles more than 60 degrees apart
OBSTACLE_SEPARATION_COS = 0.5
#: the compiled step's status codes (those of SolveStatus), looked up without the enum's call
_STATUSES = tuple(SolveStatus)


@dataclass(frozen=True)
class LmpcConfig:
    """Configuration of :class:`LinearMpc`.

    horizon : prediction horizon f (steps), >= 1.
    control_horizon : control horizon v (steps), 1 <= v <= f; 0 means v = f.
    dt_s : control period (s).
    weights : :class:`MpcWeights`.
    constrained : solve the QP with bounds (True) or the closed form (False).
    qp_solver : 'auto' (default), 'daqp', 'osqp' or 'riccati'. 'daqp' and 'osqp' solve the
        condensed dense QP; 'riccati' is ddmpc's stage-wise interior-point solver, whose cost
        grows linearly with the horizon. 'auto' picks DAQP up to N = 30 and the Riccati
        solver beyond, where it measured faster (``ddmpc bench lmpc``).
    integrator : 'rk4' or 'euler', the discretisation that is linearised.
    time_budget_s : a step slower than this falls back to the previous plan.
    obstacle_rows : add soft, linearised obstacle-distance rows to the dense QP (per stage and
        footprint circle, against the obstacle circles nearest to the linearisation point);
        obstacles are given with ``set_obstacles``. Needs the dense solver (DAQP).
    obstacles_per_circle : how many rows per stage and footprint circle: the nearest obstacle,
        then the nearest in each other direction (more than 60 degrees apart), 1 to 4.
    footprint_offsets_m : body-frame centres of the circles covering the robot.
    compiled_step : do each step in one compiled call (:mod:`ddmpc.control.compiled_step`:
        condensing, obstacle rows and DAQP's C solver in numba) rather than the Python path
        of compiled pieces; same increments, a fraction of the time. None (default): where it
        can (DAQP of a mirrored version, the constrained QP over the full horizon); True:
        required (an error where it cannot); False: the Python path.
    """

    horizon: int
    dt_s: float
    control_horizon: int = 0
    weights: MpcWeights = field(default_factory=MpcWeights)
    constrained: bool = True
    qp_solver: str = "auto"
    integrator: str = "rk4"
    time_budget_s: float = math.inf
    obstacle_rows: bool = False
    obstacles_per_circle: int = 2
    footprint_offsets_m: tuple = ((0.0, 0.0),)
    compiled_step: bool | None = None

    def __post_init__(self) -> None:
        if self.compiled_step not in (None, True, False):
            raise ValueError(f"controller.compiled_step: must be true, false or null (automatic), got "
                             f"{self.compiled_step!r}")
        if not (isinstance(self.obstacles_per_circle, int) and 1 <= self.obstacles_per_circle <= 4):
            raise ValueError(f"controller.obstacles_per_circle: must be an integer in [1, 4], got "
                             f"{self.obstacles_per_circle!r}")
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 1000):
            raise ValueError(f"controller.horizon: must be an integer in [1, 1000], got {self.horizon!r}")
        v = self.control_horizon
        if not (isinstance(v, int) and 0 <= v <= self.horizon):
            raise ValueError(f"controller.control_horizon: must be an integer in [1, horizon={self.horizon}] "
                             f"(0 = horizon), got {v!r}")
        if self.integrator not in ("rk4", "euler"):
            raise ValueError(f"controller.integrator: must be 'rk4' or 'euler', got {self.integrator!r}")
        if self.qp_solver not in QP_SOLVER_NAMES:
            raise ValueError(f"controller.qp_solver: must be one of {', '.join(QP_SOLVER_NAMES)}, "
                             f"got {self.qp_solver!r}")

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
    from scipy.linalg import solve_triangular  # here: scipy.linalg adds 0.15 s to start-up

    sol = solve_triangular(lower, rhs, lower=True, unit_diagonal=True, check_finite=False)
    o = sol[:, :n]
    m_full = sol[:, n:n + f * m]
    mm = m_full[:, : v * m].copy()
    if v < f:
        mm[:, (v - 1) * m:] += m_full[:, v * m:].reshape(f * n, f - v, m).sum(axis=1)
    return o, mm, sol[:, -1]


class LinearMpc(Controller):
    """Lifted linear MPC (names ``lmpc`` and ``lmpc-unconstrained``)."""

    # Linearised about a reference at rest, the unicycle cannot move sideways: no point goals.
    supports_point_tracking = False
    #: the compiled step's mode: linearise about the reference (the LMPC), or the real-time
    #: NMPC's shifted plan with its extra iterations (set by :class:`~ddmpc.control.rti.RealTimeNmpc`)
    _COMPILED_RTI = False
    MAX_EXTRA_ITERATIONS = 0
    EXTRA_ITERATION_STEP_MPS = math.inf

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
        d = np.eye(2 * f) - np.eye(2 * f, k=-2)
        self.set_weights(config.weights)
        # Rate rows: Delta_k for k < v in terms of z, bounds shifted by the reference's change.
        self._a_rate = (d @ t)[: 2 * v]
        self._rate_max = robot.max_wheel_accel_mps2 * config.dt_s
        self._twist_rows, self._twist_limits = self._twist_constraint_rows(robot, v)
        rows = np.vstack([self._a_rate, self._twist_rows]) if len(self._twist_rows) else self._a_rate
        solver = config.qp_solver
        riccati_ok = v == f and not len(self._twist_rows) and not config.obstacle_rows
        if solver == "auto":
            solver = "riccati" if (riccati_ok and f >= RICCATI_FROM_HORIZON) else "daqp"
        if solver == "riccati" and not riccati_ok:
            raise ValueError("controller.qp_solver: 'riccati' needs control_horizon = horizon and no linear/"
                             "angular speed limit tighter than the wheels; use 'daqp'")
        self.qp_solver = solver if config.constrained else "closed-form"
        if config.obstacle_rows and (solver != "daqp" or v != f or not config.constrained):
            raise ValueError("controller.qp_solver: obstacle rows need the constrained DAQP solver over "
                             "the full horizon")
        self._offsets = np.asarray(config.footprint_offsets_m, dtype=float).reshape(-1, 2)
        n_soft = f * len(self._offsets) * config.obstacles_per_circle if config.obstacle_rows else 0
        self.qp = (make_qp_solver(solver, 2 * v, rows, n_soft)
                   if config.constrained and solver != "riccati" else None)
        self._obstacles = np.zeros((0, 6))
        self._soft_rows = np.zeros((n_soft, 2 * f))
        self._soft_lb = np.zeros(n_soft)
        self._z = np.zeros((f, 2))
        self.ws = Workspace(f)
        self._compiled = self._make_compiled_step(solver, rows, n_soft)

    def _make_compiled_step(self, solver: str, rows: np.ndarray, n_soft: int):
        """The one-call step (:class:`~ddmpc.control.compiled_step.CompiledStep`) where the config
        asks for it and it can run, else None (the Python path)."""
        cfg = self.config
        if cfg.compiled_step is False:
            return None
        if not cfg.constrained:
            reason = "the unconstrained LMPC has no QP to compile"
        elif solver != "daqp":
            reason = f"it solves with DAQP, not {solver!r}"
        elif self._v != self._f:
            reason = "it needs control_horizon = horizon"
        else:
            from ddmpc.control.compiled_step import compiled_step_unavailable

            reason = compiled_step_unavailable()
        if reason:
            if cfg.compiled_step:
                raise ValueError(f"controller.compiled_step: {reason}")
            return None
        from ddmpc.control.compiled_step import CompiledStep

        robot = self.robot
        self._step_params = np.array([cfg.dt_s, 1.0 / robot.wheel_base_m, robot.wheel_base_m,
                                      robot.max_wheel_speed_mps, self._rate_max, OBSTACLE_REACH_M,
                                      OBSTACLE_SEPARATION_COS, self.EXTRA_ITERATION_STEP_MPS])
        self._step_iparams = np.array([cfg.integrator == "rk4", cfg.obstacles_per_circle, n_soft,
                                       self._COMPILED_RTI, self.MAX_EXTRA_ITERATIONS], dtype=np.int64)
        return CompiledStep(self.ws, rows, len(self._twist_limits), n_soft)

    @property
    def compiled(self) -> bool:
        """Whether the steps run as one compiled call (``LmpcConfig.compiled_step``)."""
        return self._compiled is not None

    @staticmethod
    def _twist_constraint_rows(robot: RobotParams, v: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows bounding v and omega over the control horizon, where they are tighter than the
        wheel bound (otherwise they could never be active), and their limits ``(rows, 2)``
        ``[lowest, highest]``."""
        rows, limits = [], []
        wheel = robot.max_wheel_speed_mps
        v_low, v_high = robot.linear_speed_range_mps
        if min(-v_low, v_high) < wheel:
            rows.append([0.5, 0.5])
            limits.append([v_low, v_high])
        if robot.max_angular_speed_radps * robot.wheel_base_m < 2 * wheel:
            rows.append([-1.0 / robot.wheel_base_m, 1.0 / robot.wheel_base_m])
            limits.append([-robot.max_angular_speed_radps, robot.max_angular_speed_radps])
        if not rows:
            return np.zeros((0, 2 * v)), np.zeros((0, 2))
        return np.kron(np.eye(v), np.array(rows)), np.tile(np.array(limits), (v, 1))

    def set_weights(self, weights: MpcWeights | StageWeights) -> None:
        """Change the weights from the next step on (adaptive weights): they enter the
        condensing as numbers, so nothing is rebuilt."""
        sw = weights if isinstance(weights, StageWeights) else StageWeights.from_weights(weights, self._f)
        sw.check(self._f)
        self._stage_weights = sw if sw.is_contiguous(self._f) else StageWeights(
            *(np.ascontiguousarray(x, dtype=float) for x in (sw.q, sw.r, sw.r_delta)))

    @property
    def stage_weights(self) -> StageWeights:
        """The weights the next step will use."""
        return self._stage_weights

    def set_obstacles(self, circles: np.ndarray) -> None:
        """Obstacle circles ``(k, 3)`` ``[x_m, y_m, radius_m]``, radii already grown by the
        footprint circles' radius and the margin, or moving ones ``(k, 6)`` with
        ``[vx_mps, vy_mps, growth_mps]`` after them: stage ``i`` is kept from where each will be
        at ``(i + 1) dt`` (needs ``obstacle_rows``)."""
        if not self.config.obstacle_rows:
            raise ValueError("controller.obstacle_rows: this controller was built without obstacle rows")
        self._obstacles = as_moving_circles(circles)

    def _obstacle_rows(self, xl: np.ndarray):
        """Soft rows ``n' dp_{i+1} >= r - d`` linearised at the linearisation trajectory:
        returns ``(a (f*c*k, 2f), lb (f*c*k,))``, ``k`` rows per stage and footprint circle;
        rows with no obstacle within reach of the horizon are left inactive (compiled:
        :func:`~ddmpc.control.condensing.obstacle_rows`)."""
        ws = self.ws
        obstacle_rows(xl, self._offsets, self._obstacles, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec,
                      OBSTACLE_REACH_M, self._soft_rows, self._soft_lb, self.config.obstacles_per_circle,
                      OBSTACLE_SEPARATION_COS, self.config.dt_s)
        return self._soft_rows, self._soft_lb

    def prepare(self, state, ref):
        # the QP solver's working set (and the real-time NMPC's plan) ready for the first tick
        return self._solve_ahead(state, ref)

    def _reset(self):
        if self.qp is not None:
            self.qp.reset()
        if self._compiled is not None:
            self._compiled.reset()

    def condensed_qp(self, state: np.ndarray, ref: RefWindow, lin_states: np.ndarray | None = None,
                     lin_inputs: np.ndarray | None = None):
        """Condense this step's problem into the dense QP in ``z = u - u_lin`` over the full
        prediction horizon, linearising about ``lin_states`` ``(f+1, 3)`` / ``lin_inputs``
        ``(f, 2)`` (by default the reference itself: the tutorial's LMPC; the real-time
        NMPC passes the rollout of its previous plan).

        Fills the workspace ``self.ws`` (``h``, ``g``, bounds) and returns ``(h, g)``; it
        equals ``2 (M' W4 M + ...)`` built from :func:`lifted_matrices`, which a test checks.
        """
        cfg, f, ws = self.config, self._f, self.ws
        xl = ref.states[: f + 1] if lin_states is None else lin_states
        ul = ref.wheels[:f] if lin_inputs is None else lin_inputs
        sw = self._stage_weights
        q = sw.q if ref.state_weight_scale is None else sw.q * ref.state_weight_scale
        condense(xl, ul, ref.states, ref.wheels, state, self._last_u, q, sw.r, sw.r_delta, cfg.dt_s,
                 1.0 / self.robot.wheel_base_m, cfg.integrator == "rk4", self.robot.max_wheel_speed_mps,
                 self._rate_max, ws.h, ws.g, ws.lbz, ws.ubz, ws.lba, ws.uba, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec)
        return ws.h, ws.g

    def _linearisation_point(self, state: np.ndarray, ref: RefWindow):
        """``(states, inputs)`` to linearise about, or ``(None, None)`` for the reference."""
        return None, None

    def _solve_compiled(self, state, ref):
        """The whole step (for the real-time NMPC, its extra iterations too) in one call."""
        sw = self._stage_weights
        q = sw.q if ref.state_weight_scale is None else sw.q * ref.state_weight_scale
        c = self._compiled
        code, iterations = c.step(state, ref.states, ref.wheels, self._last_u, q, sw.r, sw.r_delta, self._obstacles,
                                  self._offsets, self._twist_rows, self._twist_limits, self._step_params,
                                  self._step_iparams)
        return Solution(c.out_u.copy(), c.out_x.copy(), _STATUSES[code], iterations)

    def _solve(self, state, ref):
        if self._compiled is not None:
            return self._solve_compiled(state, ref)
        f, v, ws = self._f, self._v, self.ws
        xl, ul = self._linearisation_point(state, ref)
        if self.qp_solver == "riccati":
            return self._solve_riccati(state, ref, xl, ul)
        h, g = self.condensed_qp(state, ref, xl, ul)
        xl = ref.states[: f + 1] if xl is None else xl
        ul = ref.wheels[:f] if ul is None else ul
        lbz, ubz, lba, uba = ws.lbz, ws.ubz, ws.lba, ws.uba
        if v < f:
            # The tutorial's control horizon: the *input* is held after v, u_k = u_{v-1}, so in
            # z = u - u_lin the tail is z_k = z_{v-1} + (ul_{v-1} - ul_k): z = T z_v + o.
            t = self._t
            o = np.zeros(2 * f)
            o[2 * v:] = (ul[v - 1] - ul[v:]).reshape(-1)
            h, g = t.T @ h @ t, t.T @ (g + h @ o)
            lbz = np.concatenate([lbz[: 2 * v - 2], (lbz - o)[2 * v - 2:].reshape(-1, 2).max(axis=0)])
            ubz = np.concatenate([ubz[: 2 * v - 2], (ubz - o)[2 * v - 2:].reshape(-1, 2).min(axis=0)])
            ubz = np.maximum(ubz, lbz)
            lba, uba = lba[: 2 * v], uba[: 2 * v]
        iterations, status = 0, SolveStatus.OK
        if not self.config.constrained:
            # the closed form: H is symmetric positive definite (numpy's solve, no scipy import)
            z = np.linalg.solve(h, -g)
        else:
            if len(self._twist_rows):
                twist_lin = self._twist_rows @ ul[:v].reshape(-1)
                lba = np.concatenate([lba, self._twist_limits[:, 0] - twist_lin])
                uba = np.concatenate([uba, self._twist_limits[:, 1] - twist_lin])
            if self.config.obstacle_rows:
                soft_a, soft_lb = self._obstacle_rows(xl)
                res = self.qp.solve(h, g, lba, uba, lbz, ubz, soft_a, soft_lb)
            else:
                res = self.qp.solve(h, g, lba, uba, lbz, ubz)
            z, status, iterations = res.z, res.status, res.iterations
        if v < f:
            z = self._t @ z + o
        predict(z, state, xl, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec, ws.pred)
        return Solution(ul + z.reshape(f, 2), ws.pred.copy(), status, iterations)

    def _solve_riccati(self, state, ref, xl, ul):
        cfg, f, ws = self.config, self._f, self.ws
        xl = ref.states[: f + 1] if xl is None else xl
        ul = ref.wheels[:f] if ul is None else ul
        sw = self._stage_weights
        q = sw.q if ref.state_weight_scale is None else sw.q * ref.state_weight_scale
        code, iterations = solve_tracking_qp(
            xl, ul, ref.states, ref.wheels, state, self._last_u, q, sw.r, sw.r_delta, cfg.dt_s,
            1.0 / self.robot.wheel_base_m, cfg.integrator == "rk4", self.robot.max_wheel_speed_mps,
            self._rate_max, self._z, ws.pred)
        status = (SolveStatus.OK, SolveStatus.MAX_ITER, SolveStatus.FAILED)[code]
        return Solution(ul + self._z, ws.pred.copy(), status, int(iterations))
