"""The preparation phase (``Controller.prepare``): the first QP solved before the first tick, so
that the first tick starts warm, with the command it would have computed cold."""

import numpy as np
import pytest

from ddmpc.config import load_scenario
from ddmpc.runner import build_loop


def _first_window(loop):
    loop.reset(0)
    c = loop.controller
    x0 = loop.plant.measure()
    return c, x0, loop.tracking.window(0.0, x0, c.horizon, c.dt_s)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled step", "python path"])
@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_a_prepared_first_step_starts_warm_and_computes_the_cold_command(kind, compiled):
    """The sine starts at rest off its moving reference: cold, the first QP takes 46-49 of
    DAQP's iterations; prepared, 1 (the real-time NMPC's plan held back a period: shifted as a
    next step's would be, it took 16), and the command is the cold one."""
    loop = build_loop(load_scenario("sine", {"controller": {"type": kind, "compiled_step": compiled}}))
    c, x0, window = _first_window(loop)
    c.reset()
    u_cold, cold = c.step(x0, window)
    c.reset()
    spent_s = c.prepare(x0, window)
    assert spent_s > 0.0
    np.testing.assert_array_equal(c.last_command, 0.0)        # nothing was sent
    u_warm, warm = c.step(x0, window)
    assert cold.iterations >= 20 and warm.iterations <= 2, (cold.iterations, warm.iterations)
    np.testing.assert_allclose(u_warm, u_cold, rtol=0, atol=1e-9)
    np.testing.assert_allclose(warm.predicted, cold.predicted, rtol=0, atol=1e-2 if kind == "nmpc-rti" else 1e-9)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled step", "python path"])
@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_a_failing_first_step_after_the_preparation_stops(kind, compiled):
    """The preparation leaves no plan behind: a first step whose solver fails ramps to a stop
    (from rest: zero), not along the prepared plan."""
    loop = build_loop(load_scenario("sine", {"controller": {"type": kind, "compiled_step": compiled}}))
    c, x0, window = _first_window(loop)
    c.reset()
    c.prepare(x0, window)
    c._solve = lambda state, ref: 1 / 0                       # a first step that fails falls back...
    u_fallback, failed = c.step(x0, window)
    assert failed.status.is_fallback
    np.testing.assert_array_equal(u_fallback, 0.0)            # ...to a stop: no prepared plan to follow


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled step", "python path"])
def test_the_preparation_is_not_cut_by_the_time_budget(compiled):
    """The cold solve is the one that overruns a time budget; the preparation, before the clock
    starts, has none (the budget cut it, and the real-time NMPC's plan went unheld: 16 QP
    iterations at the first tick), and the step's budget is the user's again afterwards."""
    loop = build_loop(load_scenario("sine", {"controller": {"type": "nmpc-rti", "compiled_step": compiled}}))
    c, x0, window = _first_window(loop)
    c.reset()
    c.time_budget_s = 1e-9
    c.prepare(x0, window)
    assert c.time_budget_s == 1e-9
    c.time_budget_s = float("inf")
    _, warm = c.step(x0, window)
    assert warm.iterations <= 2, warm.iterations


def test_the_tracking_loop_prepares_before_its_first_tick_and_drives_as_before():
    """ClosedLoop.reset prepares the controller on the first pose and window: the first tick's
    QP iterations are the median's, the time is reported, and the run is the unprepared run's."""
    scenario = load_scenario("sine", {"duration_s": 4.0, "controller": {"type": "lmpc"}})
    loop = build_loop(scenario)
    run = loop.run(seed=0)
    assert run.prepare_time_s > 0.0
    assert run.iterations[0] <= 2 and np.median(run.iterations) <= 2, run.iterations[:5]
    plain = build_loop(scenario)
    plain.controller.prepare = lambda state, ref: 0.0          # no preparation phase
    cold = plain.run(seed=0)
    assert cold.prepare_time_s == 0.0 and cold.iterations[0] >= 20
    np.testing.assert_allclose(run.states, cold.states, rtol=0, atol=1e-9)


def test_a_controller_with_no_warm_start_has_nothing_to_prepare():
    loop = build_loop(load_scenario("sine", {"duration_s": 1.0, "controller": {"type": "pure-pursuit"}}))
    assert loop.run(seed=0).prepare_time_s == 0.0
