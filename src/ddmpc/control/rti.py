"""Real-time NMPC by the real-time iteration (RTI) scheme.

One Gauss-Newton SQP iteration per control step, as in Diehl's RTI: the previous plan is
shifted by one step, rolled out from the measured state, the nonlinear model is
linearised along that rollout (all stages at once, in closed form), the problem is
condensed into a dense QP in the input increments (the same condensing as the lifted
LMPC, which is the special case "linearise about the reference"), and one QP is solved
warm from the previous active set. Across steps the iterations continue the
optimisation, so the closed loop tracks like the converged NMPC at a fraction of the
cost. The cost, the bounds and the weights are those of :class:`~ddmpc.control.nmpc.NonlinearMpc`.
"""

from __future__ import annotations

import numpy as np

from ddmpc.control.condensing import shift_and_rollout
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.model import RobotParams
from ddmpc.reference import RefWindow

__all__ = ["RealTimeNmpc"]


class RealTimeNmpc(LinearMpc):
    """Real-time-iteration NMPC (name ``nmpc-rti``); configured by an :class:`LmpcConfig`
    whose control horizon is the full horizon."""

    supports_point_tracking = True

    def __init__(self, robot: RobotParams, config: LmpcConfig) -> None:
        if config.control_horizon not in (0, config.horizon):
            raise ValueError("controller.control_horizon: the real-time NMPC uses the full horizon")
        if not config.constrained:
            raise ValueError("controller.constrained: the real-time NMPC always solves the constrained QP")
        super().__init__(robot, config)
        self.name = "nmpc-rti"
        self._guess: np.ndarray | None = None
        self._lin_u = np.zeros((config.horizon, 2))
        self._lin_x = np.zeros((config.horizon + 1, 3))

    def _reset(self):
        super()._reset()
        self._guess = None

    def _linearisation_point(self, state: np.ndarray, ref: RefWindow):
        if self._guess is None:
            # First step: the feed-forward (within the wheel bound) is the best guess there is;
            # prepend it so that the shift below keeps all of it.
            ff = np.clip(ref.wheels, -self.robot.max_wheel_speed_mps, self.robot.max_wheel_speed_mps)
            self._guess = np.vstack([ff[:1], ff[:-1]])
        shift_and_rollout(self._guess, state, self.dt_s, 1.0 / self.robot.wheel_base_m,
                          self.config.integrator == "rk4", self._lin_u, self._lin_x)
        return self._lin_x, self._lin_u

    def _solve(self, state, ref):
        sol = super()._solve(state, ref)
        if not sol.status.is_fallback:
            self._guess = sol.inputs
        else:
            self._guess = None
        return sol
