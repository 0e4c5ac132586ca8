"""Real-time NMPC by the real-time iteration (RTI) scheme.

One Gauss-Newton SQP iteration per control step, as in Diehl's RTI: the previous plan is
shifted by one step, rolled out from the measured state, the nonlinear model is
linearised along that rollout (all stages at once, in closed form), the problem is
condensed into a dense QP in the input increments (the same condensing as the lifted
LMPC, which is the special case "linearise about the reference"), and one QP is solved
warm from the previous active set. Across steps the iterations continue the
optimisation, so the closed loop tracks like the converged NMPC at a fraction of the
cost. Where one iteration moves the plan a lot (far off the path, a new reference) the step
iterates further, re-linearising about its own plan while the nonlinear cost falls, up to
``MAX_EXTRA_ITERATIONS``. Near the path that is rare (28 of the 300 steps of ``sine``, from its
0.2 m start), and the median step rose 2 % (0.159 -> 0.163 ms, one A/B run). The cost, the
bounds and the weights are those of :class:`~ddmpc.control.nmpc.NonlinearMpc`.

Where it can (``LmpcConfig.compiled_step``), the whole step, the extra iterations included, runs
as one compiled call (:mod:`ddmpc.control.compiled_step`, the same increments); the Python code
below is the other path, and the reference the compiled one is tested against.
"""

from __future__ import annotations

import numpy as np

from ddmpc.control.condensing import held_back, max_abs_difference, shift_and_rollout
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.model import RobotParams, rollout
from ddmpc.reference import RefWindow

__all__ = ["RealTimeNmpc"]


class RealTimeNmpc(LinearMpc):
    """Real-time-iteration NMPC (name ``nmpc-rti``); configured by an :class:`LmpcConfig`
    whose control horizon is the full horizon."""

    supports_point_tracking = True
    _COMPILED_RTI = True

    def __init__(self, robot: RobotParams, config: LmpcConfig) -> None:
        if config.control_horizon not in (0, config.horizon):
            raise ValueError("controller.control_horizon: the real-time NMPC uses the full horizon")
        if not config.constrained:
            raise ValueError("controller.constrained: the real-time NMPC always solves the constrained QP")
        super().__init__(robot, config)
        self.name = "nmpc-rti"
        self._guess: np.ndarray | None = None
        self._relinearise_at: np.ndarray | None = None
        self._lin_u = np.zeros((config.horizon, 2))
        self._lin_x = np.zeros((config.horizon + 1, 3))

    def _reset(self):
        super()._reset()
        self._guess = None

    def _hold_warm_start(self):
        # the next step shifts the plan by one period: held back (its first input repeated), the
        # shift gives it back where it was (as the feed-forward guess of a first step)
        if self._compiled is not None:
            self._compiled.hold_guess()
        elif self._guess is not None:
            self._guess = held_back(self._guess)

    #: extra Gauss-Newton iterations in a step whose first iteration moved the plan by more
    #: than ``EXTRA_ITERATION_STEP_MPS`` (far off the path, or a new reference): there one
    #: linearisation is far from the solution and the closed loop lags the converged NMPC.
    #: Near the path the first step is small and nothing extra is done.
    MAX_EXTRA_ITERATIONS = 10
    EXTRA_ITERATION_STEP_MPS = 0.01

    def _linearisation_point(self, state: np.ndarray, ref: RefWindow):
        if self._relinearise_at is not None:
            # an extra iteration: linearise about this step's own plan, not the shifted one
            self._lin_u[:] = self._relinearise_at
            self._lin_x[:] = rollout(state, self._lin_u, self.dt_s, self.robot.wheel_base_m,
                                     self.config.integrator)
            return self._lin_x, self._lin_u
        if self._guess is None:
            # First step: the feed-forward (within the wheel bound) is the best guess there is;
            # held back (its first input repeated) so that the shift below starts it at its first input.
            ff = np.clip(ref.wheels, -self.robot.max_wheel_speed_mps, self.robot.max_wheel_speed_mps)
            self._guess = held_back(ff)
        shift_and_rollout(self._guess, state, self.dt_s, 1.0 / self.robot.wheel_base_m,
                          self.config.integrator == "rk4", self._lin_u, self._lin_x)
        return self._lin_x, self._lin_u

    def _nonlinear_cost(self, state: np.ndarray, ref: RefWindow, inputs: np.ndarray) -> float:
        """The NMPC's cost of ``inputs`` ``(f, 2)`` on the nonlinear model from ``state``."""
        sw = self._stage_weights
        q = sw.q if ref.state_weight_scale is None else sw.q * ref.state_weight_scale
        x = rollout(state, inputs, self.dt_s, self.robot.wheel_base_m, self.config.integrator)
        e = x[1:] - ref.states[1:]
        du = np.diff(np.vstack([self._last_u, inputs]), axis=0)
        return float(np.sum(q * e * e) + np.sum(sw.r * (inputs - ref.wheels) ** 2) + np.sum(sw.r_delta * du * du))

    def _solve(self, state, ref):
        if self._compiled is not None:
            return self._solve_compiled(state, ref)
        self._relinearise_at = None
        sol = super()._solve(state, ref)
        iterations = sol.iterations
        cost = None
        for _ in range(self.MAX_EXTRA_ITERATIONS):
            if sol.status.is_fallback or max_abs_difference(sol.inputs, self._lin_u) < self.EXTRA_ITERATION_STEP_MPS:
                break
            # Gauss-Newton has no globalisation: keep an iterate only if it lowers the true
            # (nonlinear) cost, or the iterations may cycle between two linearisations.
            cost = self._nonlinear_cost(state, ref, sol.inputs) if cost is None else cost
            self._relinearise_at = sol.inputs.copy()
            trial = super()._solve(state, ref)
            iterations += trial.iterations
            if trial.status.is_fallback:
                break
            trial_cost = self._nonlinear_cost(state, ref, trial.inputs)
            if trial_cost >= cost:
                break
            sol, cost = trial, trial_cost
        self._relinearise_at = None
        sol.iterations = iterations
        self._guess = None if sol.status.is_fallback else sol.inputs
        return sol
