"""The controller contract shared by every ddmpc controller.

A controller is built once (solver set up, buffers allocated), then called once per
control tick with :meth:`Controller.step`. It returns wheel-speed commands and a
:class:`StepRecord`. A solver that fails, returns non-finite numbers or overruns its
time budget never raises out of :meth:`step`: the controller falls back to the next
input of its previous plan (clipped to the limits) or, when there is none, to a stop,
and the record says why. Only contract misuse (wrong shapes) raises.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ddmpc.control.condensing import all_finite
from ddmpc.model import RobotParams, clip_wheels
from ddmpc.reference import RefWindow

__all__ = ["SolveStatus", "StepRecord", "Solution", "Controller", "as_moving_circles"]

log = logging.getLogger(__name__)

#: the safety clip counts as having acted when it moves a wheel speed by more than this (m/s)
CLIP_TOLERANCE_MPS = 1e-6


def as_moving_circles(circles) -> np.ndarray:
    """Obstacle circles as the controllers take them, ``(k, 6)``
    ``[x_m, y_m, radius_m, vx_mps, vy_mps, growth_mps]``, from ``(k, 3)`` static circles (at
    rest, no growth) or ``(k, 6)`` moving ones. Raises ValueError naming ``obstacles``."""
    if (isinstance(circles, np.ndarray) and circles.dtype == np.float64 and circles.ndim == 2 and circles.shape[1] == 6
            and circles.shape[0] and circles.flags.c_contiguous):
        return circles              # as the obstacle selector hands them, every tick
    arr = np.asarray(circles, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 6))
    if arr.ndim != 2 or arr.shape[1] not in (3, 6):
        raise ValueError(f"obstacles: must be circles (k, 3) [x, y, r] or moving circles (k, 6), got shape {arr.shape}")
    if arr.shape[1] == 3:
        arr = np.hstack([arr, np.zeros((len(arr), 3))])
    return np.ascontiguousarray(arr)


class SolveStatus(enum.IntEnum):
    """Outcome of one controller step."""

    OK = 0            #: solved to tolerance
    MAX_ITER = 1      #: iteration limit hit; the solution was still usable and applied
    INFEASIBLE = 2    #: solver reported infeasibility; fallback applied
    FAILED = 3        #: solver raised or reported an error; fallback applied
    NAN = 4           #: solver returned non-finite numbers; fallback applied
    TIMEOUT = 5       #: the time budget was exceeded; fallback applied

    @property
    def is_fallback(self) -> bool:
        return self in (SolveStatus.INFEASIBLE, SolveStatus.FAILED, SolveStatus.NAN, SolveStatus.TIMEOUT)


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What happened in one controller step.

    status : :class:`SolveStatus`.
    solve_time_s : wall time of the whole controller step (s).
    iterations : solver iterations (QP or NLP), 0 where not applicable.
    predicted : ``(N+1, 3)`` predicted states, or None.
    message : why a fallback happened, else empty.
    planned : ``(2,)`` the first input as the solver returned it, before the safety clip to
        the wheel bound (m/s); the fallback command on a fallback step.
    clipped : True when the safety clip changed ``planned`` by more than
        ``CLIP_TOLERANCE_MPS``: the solver asked for more than
        the wheels allow (a bound missing from, or violated by, the optimisation).
    """

    status: SolveStatus
    solve_time_s: float
    iterations: int
    predicted: np.ndarray | None
    message: str = ""
    planned: np.ndarray | None = None
    clipped: bool = False


def _all_finite(a) -> bool:
    """``np.isfinite(a).all()``; for the C-contiguous float64 matrices a plan and a prediction
    are, one compiled pass (0.4 us; numpy's check costs 2.3 us, twice a step)."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous:
        return all_finite(a)
    return bool(np.isfinite(a).all())


@dataclass
class Solution:
    """What a controller's ``_solve`` returns: an input plan and optional prediction.

    inputs : ``(M, 2)`` wheel speeds (m/s) for the next M steps, M >= 1.
    predicted : ``(N+1, 3)`` predicted states or None.
    status : OK, MAX_ITER, INFEASIBLE or FAILED as reported by the solver.
    iterations : solver iterations.
    """

    inputs: np.ndarray
    predicted: np.ndarray | None
    status: SolveStatus = SolveStatus.OK
    iterations: int = 0
    message: str = ""


class Controller(ABC):
    """Base class of every controller: the fallback logic lives here, once.

    Subclasses implement :meth:`_solve` (and :meth:`_reset` if they keep a warm start).
    """

    #: registry name, e.g. 'lmpc'
    name: str = "controller"

    def __init__(self, robot: RobotParams, dt_s: float, horizon: int,
                 time_budget_s: float = math.inf) -> None:
        if not (isinstance(horizon, int) and horizon >= 1):
            raise ValueError(f"controller.horizon: must be an integer >= 1, got {horizon!r}")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s: must be > 0, got {dt_s!r}")
        if not time_budget_s > 0:
            raise ValueError(f"controller.time_budget_s: must be > 0, got {time_budget_s!r}")
        self.robot = robot
        self.dt_s = float(dt_s)
        self.horizon = int(horizon)
        self.time_budget_s = float(time_budget_s)
        self._plan = np.zeros((0, 2))
        self._last_u = np.zeros(2)

    # --- public contract --------------------------------------------------------------
    def reset(self) -> None:
        """Clear warm starts and the previous plan."""
        self._plan = np.zeros((0, 2))
        self._last_u = np.zeros(2)
        self._reset()

    def prepare(self, state: np.ndarray, ref: RefWindow) -> float:
        """The preparation phase, before the first :meth:`step` of a run (acados' real-time
        iteration has one): a loop calls it once it knows where the robot starts (``state``) and
        what it follows (``ref``), so that the first tick costs what the others do. The
        controllers that start a solver warm (the LMPC, the real-time NMPC) solve once there
        (:meth:`_solve_ahead`); the others have nothing to do. No command is sent. Returns the
        time it took (s)."""
        return 0.0

    def _solve_ahead(self, state: np.ndarray, ref: RefWindow) -> float:
        """:meth:`prepare` for a warm-started solver: one step at the first pose, keeping what
        it leaves the solver to start from (the QP's working set; a shifted plan held back a
        period, :meth:`_hold_warm_start`), the previous plan and command as they were. From
        rest off a moving reference the first QP from an empty working set took 49 of DAQP's
        iterations (the next ones 1)."""
        t0 = time.perf_counter()
        plan, last_u = self._plan, self._last_u.copy()
        # no time budget: the cold solve is the one that overruns it, and this is before the clock
        # starts (a step marked TIMEOUT here kept its plan unheld: the first tick then iterated 16 times)
        budget, self.time_budget_s = self.time_budget_s, math.inf
        try:
            _, record = self.step(state, ref)
        finally:
            self.time_budget_s = budget
        self._plan, self._last_u = plan, last_u
        if not record.status.is_fallback:
            self._hold_warm_start()
        return time.perf_counter() - t0

    def step(self, state: np.ndarray, ref: RefWindow) -> tuple[np.ndarray, StepRecord]:
        """Compute the wheel-speed command ``(2,)`` [v_left_mps, v_right_mps] for ``state``.

        state : ``(3,)`` measured ``[x_m, y_m, theta_rad]``.
        ref : reference window with ``states`` ``(N+1, 3)`` and ``wheels`` ``(N, 2)``.
        """
        t0 = time.perf_counter()        # the whole call, its checks too: what a caller waits for
        state = np.asarray(state, dtype=float)
        if state.shape != (3,):
            raise ValueError(f"state: must have shape (3,), got {state.shape}")
        if ref.states.shape != (self.horizon + 1, 3) or ref.wheels.shape != (self.horizon, 2):
            raise ValueError(f"ref: must have states ({self.horizon + 1}, 3) and wheels ({self.horizon}, 2), "
                             f"got {ref.states.shape} and {ref.wheels.shape}")
        try:
            # scalar checks: numpy's reductions cost microseconds on 3 numbers, at every tick
            if not (math.isfinite(state[0]) and math.isfinite(state[1]) and math.isfinite(state[2])):
                raise FloatingPointError("non-finite state")
            sol = self._solve(state, ref)
            status, message = sol.status, sol.message
            if not _all_finite(sol.inputs) or (sol.predicted is not None and not _all_finite(sol.predicted)):
                status, message = SolveStatus.NAN, "solver returned non-finite values"
        except Exception as exc:  # a failing solver must not stop the control loop
            sol, status, message = None, SolveStatus.FAILED, f"{type(exc).__name__}: {exc}"
        elapsed = time.perf_counter() - t0
        if sol is not None and not status.is_fallback and elapsed > self.time_budget_s:
            status = SolveStatus.TIMEOUT
            message = f"step took {elapsed * 1e3:.3f} ms > budget {self.time_budget_s * 1e3:.3f} ms"
        if status.is_fallback or sol is None:
            u = self._fallback_command()
            planned = u
            predicted = None
            log.debug("%s fallback: %s", self.name, message)
        else:
            self._plan = np.array(sol.inputs[1:], dtype=float)
            planned = np.array(sol.inputs[0], dtype=float)
            # The safety net: a solver's plan should already be within the bound; the record
            # says when it was not, so that tests and metrics see the solver, not the clip.
            u = clip_wheels(planned, self.robot)
            predicted = sol.predicted
        self._last_u = u
        # a change below the QP solvers' tolerance is round-off, not a clip
        clipped = bool(abs(u[0] - planned[0]) > CLIP_TOLERANCE_MPS or abs(u[1] - planned[1]) > CLIP_TOLERANCE_MPS)
        return u, StepRecord(status, time.perf_counter() - t0, sol.iterations if sol else 0,
                             predicted, message, planned, clipped)

    def warm_up(self) -> None:
        """Run one step on a synthetic window (a straight line at a third of the top speed) and
        reset, so that lazily loaded compiled kernels, solver workspaces and caches are ready
        before the first real tick (which otherwise took 300-500 ms in a fresh process)."""
        n = self.horizon
        speed = self.robot.max_wheel_speed_mps / 3.0
        t = self.dt_s * np.arange(n + 1)
        states = np.column_stack([speed * t, np.zeros(n + 1), np.zeros(n + 1)])
        self.step(np.array([0.0, 0.01, 0.0]), RefWindow(states, np.full((n, 2), speed)))
        self.reset()

    @property
    def last_command(self) -> np.ndarray:
        """The wheel speeds returned by the last :meth:`step` (m/s)."""
        return self._last_u.copy()

    # --- subclass hooks ---------------------------------------------------------------
    @abstractmethod
    def _solve(self, state: np.ndarray, ref: RefWindow) -> Solution:
        """Solve one step. May raise; may return a failed status."""

    def _reset(self) -> None:
        """Clear subclass warm starts."""

    def _hold_warm_start(self) -> None:
        """After :meth:`prepare`'s solve: make the warm start one for a step at the same time
        (a controller that shifts its previous plan by a period holds it back by one)."""

    def _fallback_command(self) -> np.ndarray:
        """Next input of the previous plan, or a stop ramped within the acceleration limit."""
        if len(self._plan):
            u, self._plan = self._plan[0], self._plan[1:]
            return clip_wheels(u, self.robot)
        max_change = self.robot.max_wheel_accel_mps2 * self.dt_s
        return self._last_u - np.clip(self._last_u, -max_change, max_change)
