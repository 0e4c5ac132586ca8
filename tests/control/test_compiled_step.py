"""The compiled controller step (LmpcConfig.compiled_step) against the Python path: both
controllers are stepped in lockstep on the same state and reference window, every step, and
must agree on the plan, the prediction, the status and the QP iterations."""

import ctypes
import ctypes.util
import sys
from pathlib import Path

import numpy as np
import pytest

from ddmpc.control import compiled_step as cs
from ddmpc.control.base import SolveStatus
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.control.rti import RealTimeNmpc
from ddmpc.model import preset, rollout
from ddmpc.reference import RefWindow, SineReference, TrajectoryTracking

BURGER, JACKAL = preset("burger"), preset("jackal")
TOL = 1e-9

pytestmark = pytest.mark.skipif(bool(cs.compiled_step_unavailable()), reason=cs.compiled_step_unavailable())


def pair(cls, robot=BURGER, horizon=20, **kw):
    """The Python path and the compiled one, the same config otherwise."""
    return [cls(robot, LmpcConfig(horizon=horizon, dt_s=0.1, qp_solver="daqp", compiled_step=c, **kw))
            for c in (False, True)]


def assert_same_step(old, new, state, window, k):
    """One step of each; returns the Python path's command and status."""
    u0, r0 = old.step(state, window)
    u1, r1 = new.step(state, window)
    assert (r0.status, r0.iterations) == (r1.status, r1.iterations), f"step {k}"
    np.testing.assert_allclose(u1, u0, atol=TOL, rtol=0, err_msg=f"step {k}")
    np.testing.assert_allclose(new._plan, old._plan, atol=TOL, rtol=0, err_msg=f"step {k}")
    if r0.predicted is not None:
        np.testing.assert_allclose(r1.predicted, r0.predicted, atol=TOL, rtol=0, err_msg=f"step {k}")
    else:
        assert r1.predicted is None
    return u0, r0


def lockstep(old, new, robot, x0, steps, obstacles=None, t0=0.0):
    """Both controllers on the sine, the state moved by the Python path's command; returns the
    statuses, the total QP iterations and, per step, how many soft rows had an obstacle in reach."""
    tracking = TrajectoryTracking(SineReference(0.15 if robot is BURGER else 0.8, 0.5, 1.0, 60.0), robot.wheel_base_m)
    x, statuses, iterations, in_reach = np.asarray(x0, dtype=float), [], 0, []
    calls = new._compiled.calls
    for k in range(steps):
        if obstacles is not None:
            now = obstacles(k * 0.1)
            old.set_obstacles(now)
            new.set_obstacles(now)
        window = tracking.window(t0 + k * 0.1, x, old.horizon, 0.1)
        u, rec = assert_same_step(old, new, x, window, k)
        statuses.append(rec.status)
        iterations += rec.iterations
        in_reach.append(int(np.sum(old._soft_lb > -1e19)))
        x = rollout(x, u[None], 0.1, robot.wheel_base_m)[1]
    assert new.compiled and not old.compiled
    assert new._compiled.calls - calls == steps            # the compiled path really ran, every step
    return statuses, iterations, in_reach


@pytest.mark.parametrize("cls", [RealTimeNmpc, LinearMpc])
@pytest.mark.parametrize("horizon", [20, 40])
def test_sine_through_both_paths_agrees_every_step(cls, horizon):
    old, new = pair(cls, horizon=horizon)
    statuses, iterations, _ = lockstep(old, new, BURGER, [0.0, -0.2, 0.0], 200)
    assert set(statuses) == {SolveStatus.OK} and iterations > 200      # a real QP every step, warm


@pytest.mark.parametrize("x0", [[0.0, -0.5, 1.0], [0.0, -1.0, 3.0]], ids=["off-path", "backwards"])
def test_the_extra_iterations_run_and_agree_from_far_off(x0):
    """Off the path the RTI iterates further in its first steps (several QPs per step); facing
    backwards a metre off, some trial iterates raise the nonlinear cost and are dropped. The
    compiled loop must take the same iterations and keep the same iterates."""
    old, new = pair(RealTimeNmpc)
    solve, cost, qps, costs = old.qp.solve, old._nonlinear_cost, [], []

    def counted(*args):
        qps[-1] += 1
        return solve(*args)

    def logged(*args):
        costs[-1].append(cost(*args))
        return costs[-1][-1]

    old.qp.solve, old._nonlinear_cost = counted, logged     # the Python path's QPs and costs per step
    tracking = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 60.0), BURGER.wheel_base_m)
    x = np.array(x0)
    for k in range(40):
        qps.append(0)
        costs.append([])
        window = tracking.window(k * 0.1, x, 20, 0.1)
        u, rec = assert_same_step(old, new, x, window, k)
        x = rollout(x, u[None], 0.1, BURGER.wheel_base_m)[1]
    assert new._compiled.calls == 40
    assert max(qps) > 2 and sum(q > 1 for q in qps) >= 3, qps      # extra iterations did run
    dropped = sum(len(c) >= 2 and c[-1] >= c[-2] for c in costs)   # a trial that raised the cost
    if x0[2] == 3.0:
        assert dropped > 0, dropped


def moving_posts(t):
    """Posts beside and on the sine, two of them moving across it, growing a little."""
    posts = np.array([[1.0, 0.45, 0.15, 0.0, 0.0, 0.0],
                      [2.0, -0.4, 0.2, 0.0, 0.0, 0.0],
                      [3.0, 1.2, 0.15, 0.0, -0.25, 0.01],
                      [4.5, -1.0, 0.2, -0.05, 0.2, 0.0]])
    now = posts.copy()
    now[:, :2] += posts[:, 3:5] * t
    return now


@pytest.mark.parametrize("robot", [BURGER, JACKAL], ids=["burger", "jackal-twist-rows"])
def test_navigation_like_moving_obstacle_rows_agree_every_step(robot):
    """Soft obstacle rows (DAQP's sense 8) against moving, growing circles, two footprint circles,
    two rows each: the navigation stack's configuration; the Jackal adds the twist rows."""
    kw = dict(obstacle_rows=True, obstacles_per_circle=2, footprint_offsets_m=((0.05, 0.0), (-0.05, 0.0)))
    old, new = pair(RealTimeNmpc, robot, **kw)
    if robot is JACKAL:
        assert len(old._twist_limits)                     # the twist rows are in the QP
    statuses, _, in_reach = lockstep(old, new, robot, [0.0, -0.2, 0.0], 150, obstacles=moving_posts)
    assert sum(n > 0 for n in in_reach) > 50            # obstacles within reach on many steps


def test_infeasible_and_failed_steps_fall_back_alike_and_drop_the_warm_start():
    """A previous command far outside the wheel bound makes the rate rows infeasible; a NaN in the
    reference makes the QP fail. Both paths report the same fallback, and the steps after it
    (set up anew, cold) agree too."""
    old, new = pair(RealTimeNmpc)
    tracking = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 60.0), BURGER.wheel_base_m)
    x = np.array([0.0, -0.2, 0.0])
    seen = []
    for k in range(30):
        window = tracking.window(k * 0.1, x, 20, 0.1)
        if k == 10:
            old._last_u = new._last_u = np.array([1.0, 1.0])       # 0.78 m/s above the bound: no u within rate
        if k == 20:
            window = RefWindow(window.states.copy(), window.wheels.copy())
            window.states[5, 0] = np.nan
        u, rec = assert_same_step(old, new, x, window, k)
        seen.append(rec.status)
        if k in (10, 20):
            assert rec.status.is_fallback, (k, rec.status)
            assert new._compiled.flags[0] == 0                 # the warm start is dropped
        x = rollout(x, u[None], 0.1, BURGER.wheel_base_m)[1]
    assert seen[10] == SolveStatus.INFEASIBLE and seen[20] in (SolveStatus.FAILED, SolveStatus.NAN)
    assert new._compiled.calls == 30


def test_reset_forgets_the_plan_and_the_warm_start_alike():
    old, new = pair(RealTimeNmpc)
    lockstep(old, new, BURGER, [0.0, -0.2, 0.0], 20)
    old.reset()
    new.reset()
    assert new._compiled.flags.tolist() == [0, 0]
    lockstep(old, new, BURGER, [0.5, 0.3, 0.5], 20, t0=3.0)


def test_a_copy_of_the_compiled_step_sets_daqp_up_anew():
    """A deep copy or a pickle (of the step's buffers: the controllers keep a ``daqp`` module and
    do not copy) must not share or free the original's DAQP memory: it starts with no model and
    steps like the original reset."""
    import copy
    import pickle

    old, new = pair(RealTimeNmpc)
    lockstep(old, new, BURGER, [0.0, -0.2, 0.0], 10)
    c = new._compiled
    x, sw = np.array([0.1, -0.1, 0.2]), new._stage_weights
    window = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 60.0), BURGER.wheel_base_m).window(1.0, x, 20, 0.1)
    args = (x, window.states, window.wheels, new._last_u, sw.q, sw.r, sw.r_delta, new._obstacles, new._offsets,
            new._twist_rows, new._twist_limits, new._step_params, new._step_iparams)
    twins = [copy.deepcopy(c), pickle.loads(pickle.dumps(c))]
    c.reset()
    want = c.step(*args), c.out_u.copy()
    for twin in twins:
        assert twin.flags.tolist() == [0, 0] and not twin.structs[1].any() and twin.ws is not c.ws
        assert twin.step(*args) == want[0]
        np.testing.assert_array_equal(twin.out_u, want[1])


def test_the_switch_and_its_errors():
    assert LinearMpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="daqp")).compiled     # automatic: on
    assert not LinearMpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="osqp")).compiled
    assert not LinearMpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, control_horizon=5)).compiled
    with pytest.raises(ValueError, match=r"^controller\.compiled_step: it solves with DAQP, not 'osqp'"):
        LinearMpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="osqp", compiled_step=True))
    with pytest.raises(ValueError, match=r"^controller\.compiled_step: it needs control_horizon = horizon"):
        LinearMpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, control_horizon=5, compiled_step=True))
    with pytest.raises(ValueError, match=r"^controller\.compiled_step: must be true, false or null"):
        LmpcConfig(horizon=20, dt_s=0.1, compiled_step="yes")


def test_another_daqp_version_keeps_the_python_path(monkeypatch):
    monkeypatch.setattr(cs, "_ADDRESSES", None)
    monkeypatch.setattr(cs, "_daqp_version", lambda: "0.7.2")
    assert "DAQP 0.7.2 is not a version whose C structs are mirrored" in cs.compiled_step_unavailable()
    assert not RealTimeNmpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="daqp")).compiled
    with pytest.raises(ValueError, match=r"^controller\.compiled_step: DAQP 0\.7\.2"):
        RealTimeNmpc(BURGER, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="daqp", compiled_step=True))


def test_struct_mirrors_have_the_header_layout():
    """Sizes and offsets printed by a C program compiled against DAQP 0.11.0's types.h and api.h
    (x86-64): the memory handed to DAQP and every field read or written here."""
    assert cs.DAQP_LAYOUT_VERSIONS == ("0.11.0",)
    assert ctypes.sizeof(cs.DaqpProblem) == 80 and cs.DaqpProblem.sense.offset == 56
    assert [getattr(cs.DaqpProblem, k).offset for k in ("H", "f", "A", "bupper", "blower", "nh")] == \
        [16, 24, 32, 40, 48, 72]
    assert ctypes.sizeof(cs.DaqpResult) == 64
    assert (cs.DaqpResult.exitflag.offset, cs.DaqpResult.iter.offset, cs.DaqpResult.solve_time.offset) == (32, 36, 48)
    assert ctypes.sizeof(cs.DaqpWorkspace) == 328
    w = cs.DaqpWorkspace
    assert (w.sense.offset, w.x.offset, w.iterations.offset, w.settings.offset, w.state.offset) == (64, 88, 188, 224, 320)


@pytest.mark.parametrize("value, compiled", [(False, False), (True, True), (None, True)])
def test_a_scenario_file_chooses_the_path(value, compiled):
    """``controller.compiled_step`` in a scenario reaches the controller (an A/B from YAML)."""
    from ddmpc.config import ConfigError, scenario_from_dict
    from ddmpc.runner import build_loop

    spec = {"robot": "burger", "duration_s": 1.0, "reference": {"type": "sine", "speed_mps": 0.15},
            "controller": {"type": "nmpc-rti", "compiled_step": value}}
    assert build_loop(scenario_from_dict(spec)).controller.compiled is compiled
    with pytest.raises(ConfigError, match=r"^controller\.compiled_step: must be true, false or null, got 1$"):
        scenario_from_dict({**spec, "controller": {"type": "nmpc-rti", "compiled_step": 1}})


@pytest.mark.slow
def test_hostile_inputs_neither_crash_nor_part_the_paths():
    """The compiled step calls C by address: random, huge, infinite and NaN states, references,
    weights and obstacles (horizons 1-120, both robots, soft rows or not) must never crash the
    process, and where the numbers are sane (|x| <= 1 km) both paths give the same command and
    status; beyond that DAQP's iterations on ill-conditioned QPs (gradients of 1e10) may part
    over a last-bit difference (a BLAS dot with FMA against the kernel's loop in the twist rows)."""
    rng = np.random.default_rng(5)
    for trial in range(60):
        cls = (LinearMpc, RealTimeNmpc)[trial % 2]
        robot = (BURGER, JACKAL)[(trial // 2) % 2]
        h = int(rng.integers(1, 30)) if trial % 5 else int(rng.integers(30, 120))
        kw = dict(obstacle_rows=True, obstacles_per_circle=int(rng.integers(1, 5)),
                  footprint_offsets_m=((0.0, 0.0), (0.1, 0.0))) if trial % 3 == 0 else {}
        old, new = pair(cls, robot, h, **kw)
        scale = 10.0 ** rng.uniform(-3, 6)
        for _ in range(4):
            state = rng.normal(size=3) * scale
            states = np.cumsum(rng.normal(size=(h + 1, 3)) * scale * 0.1, axis=0)
            if rng.random() < 0.15:
                states[rng.integers(h + 1), rng.integers(3)] = rng.choice([np.nan, np.inf, 1e308])
            if rng.random() < 0.05:
                state[0] = np.nan
            window = RefWindow(states, rng.normal(size=(h, 2)) * scale * 0.1,
                               state_weight_scale=np.abs(rng.normal(size=(h, 3))) if rng.random() < 0.3 else None)
            if kw:
                obstacles = np.column_stack([state[:2] + rng.normal(size=(5, 2)), np.abs(rng.normal(size=5)) * 0.3,
                                             rng.normal(size=(5, 2)), np.abs(rng.normal(size=5)) * 0.1])
                if rng.random() < 0.1:
                    obstacles[0, 0] = 1e300
                old.set_obstacles(obstacles)
                new.set_obstacles(obstacles)
            u0, r0 = old.step(state, window)
            u1, r1 = new.step(state, window)
            assert np.all(np.abs(u1) <= robot.max_wheel_speed_mps + 1e-9)
            if scale <= 1e3:
                assert r0.status == r1.status
                np.testing.assert_allclose(u1, u0, atol=1e-6)


def test_a_daqp_library_from_a_path_is_what_later_compiled_steps_call(tmp_path):
    """``use_daqp_library``: a second copy of the installed DAQP (a file of its own, so loaded
    at other addresses) drives the compiled steps built after it, which still agree with the
    Python path; a library without DAQP's functions is refused and changes nothing."""
    import shutil

    import daqp

    before = cs._ADDRESSES.copy()
    copy = tmp_path / "libdaqp-copy.so"
    shutil.copy(daqp.__file__, copy)
    try:
        with pytest.raises(AttributeError):
            cs.use_daqp_library(ctypes.util.find_library("m") or "libm.so.6")
        np.testing.assert_array_equal(cs._ADDRESSES, before)
        cs.use_daqp_library(str(copy))
        assert not np.any(np.isin(cs._ADDRESSES, before))
        old, new = pair(RealTimeNmpc)
        assert np.array_equal(new._compiled.fns, cs._ADDRESSES)
        tracking = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 20.0), BURGER.wheel_base_m)
        x = np.array([0.0, -0.2, 0.0])
        for k in range(20):
            u, _ = assert_same_step(old, new, x, tracking.window(k * 0.1, x, 20, 0.1), k)
            x = rollout(x, u[None], 0.1, BURGER.wheel_base_m)[1]
    finally:
        cs.use_daqp_library(daqp.__file__)


def test_the_daqp_build_is_named_from_its_wheel_tag():
    """``daqp_build`` (printed by the benchmarks) says whether DAQP's C was compiled on this
    machine (make's set-up with a C compiler) or is PyPI's generic wheel."""
    import re

    from ddmpc.control.qp import build_from_wheel_metadata, daqp_build

    build = daqp_build()
    assert re.fullmatch(r"(built here|PyPI wheel) \(cp3\d+-.+\)|unknown", build), build
    # the WHEEL files of PyPI's DAQP 0.11.0 wheel and of one built by pip here
    pypi = ("Wheel-Version: 1.0\nGenerator: setuptools (84.2.1)\nRoot-Is-Purelib: false\n"
            "Tag: cp311-cp311-manylinux_2_17_x86_64\nTag: cp311-cp311-manylinux2014_x86_64\n")
    here = "Wheel-Version: 1.0\nGenerator: setuptools (84.2.1)\nRoot-Is-Purelib: false\nTag: cp311-cp311-linux_x86_64\n"
    assert build_from_wheel_metadata(pypi) == "PyPI wheel (cp311-cp311-manylinux_2_17_x86_64)"
    assert build_from_wheel_metadata(here) == "built here (cp311-cp311-linux_x86_64)"
    assert build_from_wheel_metadata("Tag: cp311-cp311-win_amd64").startswith("PyPI wheel")
    assert build_from_wheel_metadata("Wheel-Version: 1.0\n") == "unknown"
    for stamp in Path(sys.prefix).glob(".daqp-[01]"):
        # make's set-up wrote what it installed (.daqp-1: built here where it could; .daqp-0: the
        # wheel): nothing has replaced it since
        assert build == stamp.read_text().strip(), (stamp.name, build, stamp.read_text())


def test_the_compiled_finite_check_is_numpys():
    """``Controller.step``'s check of a plan and a prediction (compiled for C-contiguous float64
    matrices, numpy's otherwise) says what ``np.isfinite(a).all()`` says."""
    from ddmpc.control.base import _all_finite

    rng = np.random.default_rng(3)
    for shape in [(20, 2), (21, 3), (1, 2), (0, 2)]:
        a = rng.normal(size=shape)
        assert _all_finite(a) and _all_finite(np.asfortranarray(a)) and _all_finite(a.astype(np.float32))
        for bad in (np.nan, np.inf, -np.inf):
            for idx in ([(0, 0), (shape[0] // 2, shape[1] - 1), (shape[0] - 1, shape[1] - 1)] if shape[0] else []):
                b = a.copy()
                b[idx] = bad
                assert not _all_finite(b) and not _all_finite(np.asfortranarray(b)) and not _all_finite(b[:, ::-1])
    assert not _all_finite(np.array([1.0, np.nan])) and _all_finite([1.0, 2.0])
