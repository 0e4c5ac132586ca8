"""Computation costs time: a command takes effect only after the time it took to compute
(:mod:`ddmpc.sim.latency`), the wheels keeping the previous one meanwhile."""

import math
import time

import numpy as np
import pytest

from ddmpc.control.base import Controller, Solution
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.control.weights import MpcWeights
from ddmpc.model import preset
from ddmpc.reference import LineReference, SineReference, TrajectoryTracking
from ddmpc.sim import ClosedLoop, LatencyConfig, PlantConfig

BURGER = preset("burger")
DT_S = 0.1


class Scripted(Controller):
    """Open loop: the ``k``-th step returns ``commands[k]`` whatever the pose, after sleeping
    ``sleep_s`` (a slow computation)."""

    name = "scripted"

    def __init__(self, commands, sleep_s: float = 0.0) -> None:
        super().__init__(BURGER, DT_S, 5)
        self.commands = np.asarray(commands, dtype=float)
        self.sleep_s = sleep_s
        self._k = 0

    def _reset(self) -> None:
        self._k = 0

    def _solve(self, state, ref):
        if self.sleep_s:
            time.sleep(self.sleep_s)
        u = self.commands[min(self._k, len(self.commands) - 1)]
        self._k += 1
        return Solution(inputs=u.reshape(1, 2), predicted=None)


def _commands(n: int) -> np.ndarray:
    """Distinct wheel speeds each tick, within the burger's 0.22 m/s (a turn that changes)."""
    k = np.arange(n)
    return np.column_stack([0.05 + 0.01 * (k % 7), 0.12 - 0.008 * (k % 5)])


def _run(commands, latency=None, plant=None, sleep_s=0.0, steps=None):
    steps = len(commands) if steps is None else steps
    tracking = TrajectoryTracking(LineReference([0.0, 0.0], 0.0, 0.1, 100.0), BURGER.wheel_base_m)
    loop = ClosedLoop(BURGER, Scripted(commands, sleep_s), tracking, [0.0, 0.0, 0.0], steps * DT_S,
                      plant or PlantConfig(), stop_when_finished=False, latency=latency)
    return loop.run()


@pytest.mark.parametrize("k", [1, 3])
def test_a_fixed_latency_of_k_ticks_delays_the_command_by_exactly_k_ticks(k):
    cmds = _commands(12)
    now = _run(cmds, LatencyConfig("none"))
    late = _run(cmds, LatencyConfig("fixed", k * DT_S))
    np.testing.assert_array_equal(late.commands, now.commands)       # the same computed commands
    np.testing.assert_array_equal(now.applied, now.commands)         # none: applied at once
    np.testing.assert_array_equal(late.applied[:k], 0.0)             # nothing has arrived yet
    np.testing.assert_array_equal(late.applied[k:], cmds[:-k])       # each k ticks late
    np.testing.assert_allclose(late.latency_s, k * DT_S, rtol=0, atol=1e-12)
    # the plant driven by the late commands is the plant driven at once by the commands shifted by k
    shifted = _run(np.vstack([np.zeros((k, 2)), cmds[:-k]]), LatencyConfig("none"))
    np.testing.assert_array_equal(late.states, shifted.states)
    assert not np.allclose(late.states, now.states)


def _exact_arc(pose, v_mps, omega_radps, t_s):
    """The unicycle's exact motion at constant ``v``, ``omega`` for ``t_s``."""
    x, y, th = pose
    if abs(omega_radps) < 1e-12:
        return np.array([x + v_mps * t_s * math.cos(th), y + v_mps * t_s * math.sin(th), th])
    th1 = th + omega_radps * t_s
    r = v_mps / omega_radps
    return np.array([x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)), th1])


def test_a_latency_shorter_than_a_tick_drives_the_old_command_for_that_part_of_the_tick():
    lat_s = 0.04
    cmds = _commands(8)
    plant = PlantConfig(accel_limit=False)        # wheels follow their command at once: exact arcs
    run = _run(cmds, LatencyConfig("fixed", lat_s), plant)
    np.testing.assert_array_equal(run.applied, cmds)    # each in effect by the end of its own tick
    # by hand: in tick j the wheels drive command j-1 for 0.04 s, then command j for 0.06 s
    pose = np.zeros(3)
    wheel_base = BURGER.wheel_base_m
    for j, u in enumerate(cmds):
        prev = cmds[j - 1] if j else np.zeros(2)
        for w, t_s in ((prev, lat_s), (u, DT_S - lat_s)):
            pose = _exact_arc(pose, 0.5 * (w[0] + w[1]), (w[1] - w[0]) / wheel_base, t_s)
        np.testing.assert_allclose(run.states[j + 1, :2], pose[:2], rtol=0, atol=1e-9)
        assert math.remainder(run.states[j + 1, 2] - pose[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    # a command applied for the whole tick (no latency) would be 1 to 2 mm elsewhere after 8 ticks
    at_once = _run(cmds, LatencyConfig("none"), plant)
    assert np.hypot(*(at_once.states[-1, :2] - run.states[-1, :2])) > 5e-4


def test_a_measured_latency_is_the_time_a_slow_computation_took():
    sleep_s = 0.12           # longer than a tick of 0.1 s: each command arrives in the next tick
    cmds = _commands(6)
    run = _run(cmds, LatencyConfig("measured"), sleep_s=sleep_s)
    assert np.all(run.latency_s >= sleep_s)
    assert np.all(run.latency_s < 2 * DT_S), "each command should arrive within the tick after its own"
    np.testing.assert_array_equal(run.applied[0], 0.0)
    np.testing.assert_array_equal(run.applied[1:], cmds[:-1])
    quick = _run(cmds, LatencyConfig("measured"))    # the same, computed at once: about no latency
    np.testing.assert_array_equal(quick.applied, cmds)
    assert np.max(quick.latency_s) < 0.05


def _mpc_loop(latency):
    ctrl = LinearMpc(BURGER, LmpcConfig(horizon=15, dt_s=DT_S, weights=MpcWeights(q=(10, 10, 1), r=(0.1, 0.1))))
    ref = SineReference(0.15, 0.5, 1.0, 8.0)
    return ClosedLoop(BURGER, ctrl, TrajectoryTracking(ref, BURGER.wheel_base_m), [0.0, -0.2, 0.0], 8.0,
                      latency=latency)


def test_a_fixed_latency_gives_the_same_run_twice_and_it_differs_from_none():
    latency = LatencyConfig("fixed", 0.13)       # a tick and a part of one, with feedback
    a, b = _mpc_loop(latency).run(), _mpc_loop(latency).run()
    for field in ("states", "commands", "applied", "latency_s", "wheels"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    free = _mpc_loop(LatencyConfig("none")).run()
    assert np.max(np.abs(a.states - free.states)) > 1e-3


@pytest.mark.parametrize("mode, fixed_s, match", [("soon", 0.0, "latency.mode"), ("fixed", -0.1, "latency.fixed_s"),
                                                  ("fixed", math.nan, "latency.fixed_s"),
                                                  ("measured", 0.2, "latency.fixed_s")])
def test_a_latency_config_names_its_bad_field(mode, fixed_s, match):
    with pytest.raises(ValueError, match=match):
        LatencyConfig(mode, fixed_s)
