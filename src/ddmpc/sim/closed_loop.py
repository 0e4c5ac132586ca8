"""Closed-loop simulation: plant, tracking mode and controller, every step recorded.

:class:`ClosedLoop` has a Gymnasium-style life cycle: ``reset(seed=)`` returns the first
observation and ``step()`` advances one control period and returns
``(observation, terminated, truncated, info)``. :meth:`ClosedLoop.run` drives it to the
end and returns a :class:`RunResult` of plain arrays.

What the robot computes each tick is either a controller along a fixed tracking mode (with
``supervisors`` before it), or a *policy*: an object with ``controller``, ``tracking`` (what it
follows now, or None), ``finished(stamp_s, pose)`` (its goal reached: the run's end) and
``compute_velocity_commands(pose, velocity, stamp_s) -> (command, record)``,
as :class:`~ddmpc.navigation.Navigator` and its simulator driver have. The loop then only
applies, records and checks: it never re-implements what the policy does.

Computation costs time where ``latency`` says so (:class:`~ddmpc.sim.latency.LatencyConfig`):
the command a tick computes takes effect that long after the tick's start, the wheels keeping
the previous command meanwhile (integrated within the tick's substeps); a latency longer than
a tick delays the command by whole ticks. A policy may say what part of its computation was
the simulator's own (a simulated laser's cast) as ``simulation_time_s``: it is not the robot's
computation and is left out of a measured latency.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ddmpc.control.base import Controller, SolveStatus, StepRecord
from ddmpc.model import RobotParams, rollout, wheels_to_twist, wrap_angle
from ddmpc.reference import PathTable, TrackingMode
from ddmpc.sim.latency import CommandSchedule, LatencyConfig
from ddmpc.sim.plant import PlantConfig
from ddmpc.sim.plants import make_plant

__all__ = ["ClosedLoop", "RunResult", "MAX_PREDICTED_POSES"]

#: the most predicted poses a run may record, steps x (horizon + 1): about 1.2 GB
MAX_PREDICTED_POSES = 5e7


@dataclass
class RunResult:
    """Everything recorded in a run; arrays have one row per control step ``n``.

    t_s ``(n,)``; states ``(n+1, 3)`` true poses (row 0 the start); measured ``(n, 3)``;
    reference ``(n, 3)`` first row of each reference window; reference_time ``(n, 3)``
    time-indexed reference or None; commands ``(n, 2)`` controller wheel speeds (m/s);
    wheels ``(n, 2)`` achieved wheel speeds; predicted ``(n, N+1, 3)`` (NaN where none);
    applied ``(n, 2)`` the command on the wheels at each step's end (the computed one, later
    where computing it costs time); latency_s ``(n,)`` how long after its tick's start each
    computed command took effect (s; 0 with no latency);
    status ``(n,)`` :class:`SolveStatus` codes; solve_time_s ``(n,)`` the controller's step,
    step_time_s ``(n,)`` what a robot computes each tick (reference window, supervisors and the
    controller), and its parts window_time_s and supervise_time_s; plant_time_s and
    check_time_s (the simulated robot, the collision and goal checks); tick_time_s the whole
    simulated tick, recording included (all s);
    iterations ``(n,)``; plant_fault ``(n,)`` True where an injected plant fault acted;
    messages: non-empty fallback reasons by step; prepare_time_s: the controller's preparation
    before the first tick (s; :meth:`~ddmpc.control.base.Controller.prepare`, 0 where none ran).
    """

    robot: RobotParams
    dt_s: float
    controller: str
    t_s: np.ndarray
    states: np.ndarray
    measured: np.ndarray
    reference: np.ndarray
    reference_time: np.ndarray | None
    commands: np.ndarray
    planned: np.ndarray
    clipped: np.ndarray
    wheels: np.ndarray
    predicted: np.ndarray
    status: np.ndarray
    solve_time_s: np.ndarray
    step_time_s: np.ndarray
    iterations: np.ndarray
    window_time_s: np.ndarray
    supervise_time_s: np.ndarray
    plant_time_s: np.ndarray
    check_time_s: np.ndarray
    tick_time_s: np.ndarray
    path: PathTable | None
    plant_fault: np.ndarray | None = None
    applied: np.ndarray | None = None
    latency_s: np.ndarray | None = None
    goal: np.ndarray | None = None
    finished: bool = False
    finished_step: int | None = None
    collided: bool = False
    messages: dict[int, str] = field(default_factory=dict)
    prepare_time_s: float = 0.0

    @property
    def steps(self) -> int:
        return len(self.t_s)


class ClosedLoop:
    """A controller driving a plant along a tracking mode for ``duration_s``."""

    def __init__(self, robot: RobotParams, controller: Controller, tracking: TrackingMode,
                 initial_state, duration_s: float, plant: PlantConfig | None = None,
                 stop_when_finished: bool = True, supervisors=(), collision=None,
                 delay_compensation_steps: int = 0, hold_at_goal: bool = True, world=None,
                 laser_mount_m=(0.0, 0.0), policy=None, latency: LatencyConfig | None = None,
                 localisation: str = "truth") -> None:
        """``supervisors``: callables ``(t_s, observation, window, controller)`` run before each
        controller step (adaptive weights, obstacle selection: they may call the controller's
        ``set_weights`` / ``set_obstacles``). ``collision``: a callable ``(state) -> bool`` on the
        true state after each step; a collision ends the run. ``delay_compensation_steps``: the
        actuator delay the controller assumes; the measured pose is rolled forward through the
        commands still in flight (nominal model) and the controller plans from there, for the
        time its command will take effect (a Smith-predictor-style compensation). ``world``
        and ``laser_mount_m``: the obstacles a physics plant makes solid, and its laser's mount
        (see :func:`~ddmpc.sim.make_plant`). ``policy``: computes each tick's command in place of
        ``controller`` x ``tracking`` x ``supervisors`` (see the module's doc); ``controller``
        must then be the policy's. ``latency``: how long each tick's computation delays its
        command (default: none, the command acts at once). ``localisation``: the pose the robot
        is given, its ``'odometry'`` (wheel encoders and gyro, drifting) or the ``'truth'`` (the
        default here: the tracking tutorials' assumption; navigation asks for odometry)."""
        self.robot = robot
        self.controller = controller
        self.policy = policy
        if policy is not None and supervisors:
            raise ValueError("supervisors: a policy computes the whole tick; give it none")
        self._tracking = tracking
        self.dt_s = controller.dt_s
        self.initial_state = np.asarray(initial_state, dtype=float)
        if self.initial_state.shape != (3,) or not np.all(np.isfinite(self.initial_state)):
            raise ValueError(f"initial_state: must be three finite numbers [x_m, y_m, theta_rad], got {initial_state!r}")
        self.n_steps = int(round(duration_s / self.dt_s))
        if self.n_steps < 1:
            raise ValueError(f"duration_s: must be at least one control period ({self.dt_s} s), got {duration_s!r}")
        if self.n_steps * (controller.horizon + 1) > MAX_PREDICTED_POSES:
            raise ValueError(f"duration_s: {self.n_steps} steps x horizon {controller.horizon} is more than the "
                             f"{MAX_PREDICTED_POSES:g} predicted poses a run may record")
        self.plant = make_plant(robot, plant or PlantConfig(), self.dt_s, world=world, laser_mount_m=laser_mount_m,
                                localisation=localisation)
        self.stop_when_finished = stop_when_finished
        self.supervisors = tuple(supervisors)
        if not (isinstance(delay_compensation_steps, int) and 0 <= delay_compensation_steps <= 100):
            raise ValueError("controller.delay_compensation_steps: must be an integer in [0, 100]")
        self.delay_compensation_steps = delay_compensation_steps
        self.collision = collision
        self.hold_at_goal = hold_at_goal
        self.latency = latency or LatencyConfig()
        self._schedule = CommandSchedule(self.dt_s)
        self._k = -1
        self._prepare_time_s = 0.0

    @property
    def steps_done(self) -> int:
        """The control periods run so far: the simulated clock is ``steps_done * dt_s``."""
        return max(self._k, 0)

    @property
    def tracking(self) -> TrackingMode | None:
        """What is followed now (a policy's current route, None while it is idle)."""
        if self.policy is not None:
            return self.policy.tracking
        return self._tracking

    def reset(self, seed: int | None = 0):
        """Start a run; returns ``(observation (3,), info)``."""
        self.controller.reset()
        if self.policy is None:
            self.replace_tracking(self._tracking)
        self._obs = self.plant.reset(self.initial_state, seed)
        n, h = self.n_steps, self.controller.horizon
        self._rec = {
            "t_s": np.zeros(n), "states": np.zeros((n + 1, 3)), "measured": np.zeros((n, 3)),
            "reference": np.zeros((n, 3)), "commands": np.zeros((n, 2)),
            "planned": np.zeros((n, 2)), "clipped": np.zeros(n, dtype=bool), "wheels": np.zeros((n, 2)),
            "predicted": np.full((n, h + 1, 3), np.nan), "status": np.zeros(n, dtype=int),
            "solve_time_s": np.zeros(n), "step_time_s": np.zeros(n), "iterations": np.zeros(n, dtype=int),
            "window_time_s": np.zeros(n), "supervise_time_s": np.zeros(n), "plant_time_s": np.zeros(n),
            "check_time_s": np.zeros(n), "tick_time_s": np.zeros(n),
            "plant_fault": np.zeros(n, dtype=bool), "applied": np.zeros((n, 2)), "latency_s": np.zeros(n),
        }
        self._rec["states"][0] = self.plant.state
        self._messages: dict[int, str] = {}
        self._k = 0
        self._finished = False
        self._finished_step: int | None = None
        self._collided = False
        self._in_flight = np.zeros((self.delay_compensation_steps, 2))
        self._velocity = np.zeros(2)
        self._schedule.reset()
        self._prepare_time_s = 0.0
        if self.policy is None:
            # the preparation phase: the first pose and window are known now, so the first
            # solve is done here, before the clock starts, and the first tick starts warm
            window = self.tracking.window(self.delay_compensation_steps * self.dt_s, self._obs,
                                          self.controller.horizon, self.dt_s)
            self._prepare_time_s = self.controller.prepare(self._obs, window)
        return self._obs.copy(), {"state": self.plant.state.copy()}

    def replace_tracking(self, tracking: TrackingMode) -> None:
        """Follow ``tracking`` from the next step on (a re-planned route); the run, its
        record and its clock go on."""
        tracking.reset()
        tracking.prepare(self.dt_s, self.n_steps + self.delay_compensation_steps + self.controller.horizon + 1)
        self._tracking = tracking

    def step(self):
        """One control period. Returns ``(observation, terminated, truncated, info)``."""
        if self._k < 0:
            raise RuntimeError("ClosedLoop.step() called before reset()")
        if self._k >= self.n_steps:
            raise RuntimeError("ClosedLoop.step() called after the run ended; call reset()")
        k, rec = self._k, self._rec
        t = k * self.dt_s
        t0 = time.perf_counter()
        plan_from, t_plan = self._obs, t
        if self.delay_compensation_steps:
            plan_from = rollout(self._obs, self._in_flight, self.dt_s, self.robot.wheel_base_m)[-1]
            plan_from[2] = wrap_angle(plan_from[2])
            t_plan = t + self.delay_compensation_steps * self.dt_s
        if self.policy is not None:
            command, nav = self.policy.compute_velocity_commands(plan_from, self._velocity, t_plan)
            u = np.asarray(command.wheels_mps, dtype=float)
            record = nav.step if nav.step is not None else _idle_record(u)
            reference = nav.window.states[0] if nav.window is not None else plan_from
            t_window = t0 + nav.sense_time_s + nav.window_time_s
            t_supervise = t_window + nav.shape_time_s
        else:
            window = self.tracking.window(t_plan, plan_from, self.controller.horizon, self.dt_s)
            reference = window.states[0]
            t_window = time.perf_counter()
            for supervise in self.supervisors:
                supervise(t, plan_from, window, self.controller)
            t_supervise = time.perf_counter()
            u, record = self.controller.step(plan_from, window)
        if self._finished and self.hold_at_goal:
            u = np.zeros(2)  # goal reached: hold still (Nav2's goal checker does the same)
        t_step = time.perf_counter()
        step_time = t_step - t0
        simulation_s = float(getattr(self.policy, "simulation_time_s", 0.0)) if self.policy is not None else 0.0
        latency_s = self._schedule.push(t, u, self.latency.latency_s(step_time - simulation_s))
        wheels = self.plant.apply_segments(self._schedule.segments(t))
        t_plant = time.perf_counter()
        if self.delay_compensation_steps:
            self._in_flight = np.vstack([self._in_flight[1:], u])
        rec["t_s"][k] = t
        rec["measured"][k] = self._obs
        rec["reference"][k] = reference
        rec["commands"][k] = u
        rec["applied"][k] = self._schedule.current
        rec["latency_s"][k] = latency_s
        rec["planned"][k] = record.planned if record.planned is not None else u
        rec["clipped"][k] = record.clipped
        rec["wheels"][k] = wheels
        if record.predicted is not None:
            rec["predicted"][k] = record.predicted
        rec["status"][k] = int(record.status)
        rec["solve_time_s"][k] = record.solve_time_s
        rec["step_time_s"][k] = step_time
        rec["window_time_s"][k] = t_window - t0
        rec["supervise_time_s"][k] = t_supervise - t_window
        rec["plant_time_s"][k] = t_plant - t_step
        rec["iterations"][k] = record.iterations
        rec["plant_fault"][k] = self.plant.fault_active
        rec["states"][k + 1] = self.plant.state
        if record.message:
            self._messages[k] = record.message
        self._obs = self.plant.measure()
        if self.policy is not None:     # the measured twist a policy is handed (a controller needs none)
            self._velocity = np.array(wheels_to_twist(self._schedule.current, self.robot.wheel_base_m), dtype=float)
        self._k += 1
        t_check = time.perf_counter()
        done = (self.policy.finished(t + self.dt_s, self._obs) if self.policy is not None
                else self.tracking.finished(t + self.dt_s, self._obs))
        if not self._finished and done:
            self._finished, self._finished_step = True, k
        if self.collision is not None and self.collision(self.plant.substep_states):
            self._collided = True
        t_end = time.perf_counter()
        rec["check_time_s"][k] = t_end - t_check
        rec["tick_time_s"][k] = t_end - t0
        terminated = (self._finished and self.stop_when_finished) or self._collided
        truncated = self._k >= self.n_steps
        return self._obs.copy(), terminated, truncated, {"state": self.plant.state.copy(), "record": record}

    def result(self) -> RunResult:
        """The run so far as a :class:`RunResult`."""
        n = self._k
        rec = {key: (val[: n + 1] if key == "states" else val[:n]) for key, val in self._rec.items()}
        tracking = self.tracking          # a policy's may be None (idle)
        ref_time = tracking.at_time(rec["t_s"]) if n and tracking is not None else None
        return RunResult(robot=self.robot, dt_s=self.dt_s, controller=self.controller.name,
                         reference_time=ref_time, path=tracking.path if tracking is not None else None,
                         goal=getattr(tracking, "goal", None), finished=self._finished,
                         finished_step=self._finished_step,
                         collided=self._collided, prepare_time_s=self._prepare_time_s,
                         messages=dict(self._messages), **rec)

    def run(self, seed: int | None = 0, progress=None, on_step=None) -> RunResult:
        """Reset and run to the end; ``progress`` is an optional callable taking no argument
        called once per step (a progress bar's ``update``); ``on_step(t_s, info)`` is called
        after each step with the step's time and :meth:`step`'s info (a live view)."""
        self.reset(seed)
        while True:
            _, terminated, truncated, info = self.step()
            if progress is not None:
                progress()
            if on_step is not None:
                on_step(self._k * self.dt_s, info)
            if terminated or truncated:
                break
        return self.result()


def _idle_record(u: np.ndarray) -> StepRecord:
    """The record of a tick on which a policy stepped no controller (idle, or arrived)."""
    return StepRecord(SolveStatus.OK, 0.0, 0, None, planned=u)
