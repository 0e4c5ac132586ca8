import math

import numpy as np
import pytest

from ddmpc.model import rk4_step, twist_to_wheels, wrap_angle
from ddmpc.reference import (
    CircleReference,
    CsvTrajectory,
    FigureEightReference,
    LineReference,
    PathTracking,
    PointTracking,
    SineReference,
    TrajectoryTracking,
    WaypointReference,
)

REFS = [
    SineReference(0.15, 0.5, 1.0, 30.0),
    CircleReference([0, 0], 1.0, 0.15, laps=1.0),
    FigureEightReference(1.0, 60.0),
    LineReference([0, 0], 0.3, 0.5, 3.0),
    WaypointReference([[0, 0], [1, 0.5], [2, 0], [3, 1]], 0.2),
]


@pytest.mark.parametrize("ref", REFS, ids=lambda r: type(r).__name__)
def test_feed_forward_drives_the_model_along_the_reference(ref):
    """Integrating the feed-forward twist from the first state reproduces the reference."""
    dt = 0.01
    t = np.arange(0, min(ref.duration_s, 10.0), dt)
    states, twist = ref.sample(t)
    wheels = twist_to_wheels(twist, 0.2)
    x = states[0].copy()
    for k in range(len(t) - 1):
        # feed-forward is instantaneous: use the midpoint's input
        x = rk4_step(x, 0.5 * (wheels[k] + wheels[k + 1]), dt, 0.2)
    assert np.linalg.norm(x[:2] - states[-1, :2]) < 5e-3
    assert abs(wrap_angle(x[2] - states[-1, 2])) < 5e-3


def test_sine_is_the_tutorial_curve():
    ref = SineReference(0.15, 0.5, 1.0, 30.0)
    states, twist = ref.sample(np.array([0.0, 10.0]))
    np.testing.assert_allclose(states[1, :2], [1.5, 0.5 * math.sin(1.5)])
    assert states[0, 2] == pytest.approx(math.atan(0.5))


def test_circle_heading_is_continuous_over_laps():
    ref = CircleReference([0, 0], 1.0, 0.2, laps=3)
    states, twist = ref.sample(np.linspace(0, ref.duration_s, 2000))
    assert np.all(np.abs(np.diff(states[:, 2])) < 0.1)
    assert states[-1, 2] - states[0, 2] == pytest.approx(6 * math.pi, rel=1e-6)
    np.testing.assert_allclose(twist[:, 1], 0.2, atol=1e-9)


def test_waypoints_are_driven_at_constant_speed():
    ref = WaypointReference([[0, 0], [1, 0.5], [2, 0], [3, 1]], 0.2)
    _, twist = ref.sample(np.linspace(0, ref.duration_s, 500))
    np.testing.assert_allclose(twist[:, 0], 0.2, rtol=0.02)
    with pytest.raises(ValueError, match="reference.points"):
        WaypointReference([[0, 0]], 0.2)
    with pytest.raises(ValueError, match="reference.speed_mps"):
        WaypointReference([[0, 0], [1, 0]], -1.0)


def test_csv_trajectory(tmp_path):
    f = tmp_path / "traj.csv"
    t = np.linspace(0, 10, 51)
    rows = ["t,x,y"] + [f"{ti},{0.1 * ti},{0.2 * math.sin(0.3 * ti)}" for ti in t]
    f.write_text("\n".join(rows))
    ref = CsvTrajectory(f)
    states, twist = ref.sample(np.array([5.0]))
    np.testing.assert_allclose(states[0, :2], [0.5, 0.2 * math.sin(1.5)], atol=1e-4)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n1,nan,0\n")
    with pytest.raises(ValueError, match="line 3"):
        CsvTrajectory(bad)


def test_path_tracking_window_starts_at_the_projection_and_moves_at_speed():
    ref = LineReference([0, 0], 0.0, 0.5, 10.0)
    mode = PathTracking(ref, speed_mps=0.2, wheel_base_m=0.16)
    w = mode.window(0.0, np.array([1.0, 0.3, 0.0]), 10, 0.1)
    assert w.states[0, 0] == pytest.approx(1.0, abs=0.01)   # projection, not the time-indexed point
    np.testing.assert_allclose(np.diff(w.states[:, 0]), 0.02, atol=1e-6)
    np.testing.assert_allclose(w.wheels, 0.2)
    # time does not matter: a late robot is not pulled back
    w2 = mode.window(100.0, np.array([1.0, 0.3, 0.0]), 10, 0.1)
    np.testing.assert_allclose(w.states, w2.states)


def test_trajectory_window_heading_is_aligned_to_the_robot():
    ref = CircleReference([0, 0], 1.0, 0.2, laps=3)
    mode = TrajectoryTracking(ref, 0.16)
    t = ref.duration_s * 0.9
    w = mode.window(t, np.array([0.0, -1.0, 0.1]), 20, 0.1)
    assert abs(w.states[0, 2] - 0.1) < math.pi


def test_point_tracking_window():
    mode = PointTracking([1.0, 2.0, 3.0])
    w = mode.window(0.0, np.array([0.0, 0.0, -3.0]), 5, 0.1)
    assert w.is_goal and np.all(w.wheels == 0)
    assert abs(w.states[0, 2] - (-3.0)) < math.pi
    assert mode.finished(0, np.array([1.0, 2.0, 3.0])) and not mode.finished(0, np.array([1.1, 2.0, 3.0]))


@pytest.mark.parametrize("make", [
    lambda: SineReference(0.15, 0.5, 1.0, 30.0),
    lambda: CircleReference([0, 0], 0.5, 0.2, laps=3),            # headings cross +-pi
    lambda: FigureEightReference(1.0, 20.0, 2.0),
    lambda: WaypointReference([[0, 0], [1, 0.5], [2, -0.5], [3, 0]], 0.2),
])
def test_trajectory_windows_from_the_grid_table_equal_the_sampled_ones(make):
    """The closed loop's windows come from a table sampled once per control grid; they are the
    windows sampled from the reference itself, to 1e-9, at every step and any measured heading."""
    ref = make()
    tracking = TrajectoryTracking(ref, 0.16)
    rng = np.random.default_rng(5)
    for dt in (0.1, 0.05):
        for k in list(range(0, int(ref.duration_s / dt) + 30, 7)):
            state = np.array([0.0, 0.0, rng.uniform(-8, 8)])
            table = tracking.window(k * dt, state, 20, dt)
            direct = tracking.direct_window(k * dt, state, 20, dt)
            np.testing.assert_allclose(table.states, direct.states, atol=1e-9)
            np.testing.assert_allclose(table.wheels, direct.wheels, atol=1e-9)
    off_grid = tracking.window(0.123, np.zeros(3), 10, 0.1)        # not on the grid: sampled directly
    np.testing.assert_allclose(off_grid.states, tracking.direct_window(0.123, np.zeros(3), 10, 0.1).states)


def _numpy_path_window(path, s0, speed, profile, horizon, dt, heading_to, wheel_base, decel=0.0, reverse=False):
    """The path window as numpy computed it before the compiled kernel (the reference form)."""
    from ddmpc.model import align_angles

    length = path.length_m
    s = np.empty(horizon + 1)
    v = np.empty(horizon)
    s[0] = s0
    for k in range(horizon):
        v[k] = speed if profile is None else float(np.interp(s[k], path.s_m, profile))
        if decel:
            v[k] = min(v[k], math.sqrt(2.0 * decel * max(length - s[k], 0.0)))
        s[k + 1] = s[k] + v[k] * dt
        if decel:
            s[k + 1] = min(length, s[k + 1])
    v = np.where(s[:-1] < length, v, 0.0)
    xy, theta, kappa = path.at(s)
    sign = -1.0 if reverse else 1.0
    theta = align_angles(theta + (math.pi if reverse else 0.0), heading_to)
    twist = np.column_stack([sign * v, v * kappa[:-1]])
    return np.column_stack([xy, theta]), twist_to_wheels(twist, wheel_base)


@pytest.mark.parametrize("profiled", [False, True])
def test_compiled_path_windows_equal_the_numpy_form(profiled):
    ref = FigureEightReference(1.0, 60.0, 1.0)
    probe = PathTracking(ref, 0.15, 0.16)
    rng = np.random.default_rng(7)
    profile = 0.05 + 0.2 * rng.random(len(probe.path.s_m)) if profiled else None
    tracking = PathTracking(ref, 0.15, 0.16, speed_profile_mps=profile)
    for s_robot in np.linspace(0.0, tracking.path.length_m + 0.3, 40):
        xy, _, _ = tracking.path.at(np.array([s_robot]))
        state = np.array([xy[0, 0] + 0.01, xy[0, 1] - 0.02, rng.uniform(-7, 7)])
        w = tracking.window(0.0, state, 20, 0.1)
        s0 = float(tracking.path.s_m[tracking._index])
        states, wheels = _numpy_path_window(tracking.path, s0, 0.15, profile, 20, 0.1, state[2], 0.16)
        np.testing.assert_allclose(w.states, states, atol=1e-9)
        np.testing.assert_allclose(w.wheels, wheels, atol=1e-9)


@pytest.mark.parametrize("goal", [[1.0, 0.5, 1.57], [-0.5, 0.3, 0.0]])
def test_compiled_docking_windows_equal_the_numpy_form(goal):
    from ddmpc.model import preset

    tracking = PointTracking.for_robot(goal, preset("burger"))
    state = np.array([0.0, 0.0, 0.0])
    for k in range(30):
        w = tracking.window(0.0, state, 20, 0.1)
        if tracking._aligning:                              # at the goal: turning in place, no curve
            break
        s0 = tracking._projected_s(state)
        states, wheels = _numpy_path_window(tracking._curve, s0, tracking.approach_speed_mps, None, 20, 0.1,
                                            state[2], 0.16, tracking.approach_decel_mps2, tracking._reverse)
        np.testing.assert_allclose(w.states, states, atol=1e-9)
        np.testing.assert_allclose(w.wheels, wheels, atol=1e-9)
        state = w.states[2] + [0.003, -0.002, 0.01]          # move along, a little off the curve


def test_the_trajectory_windows_heading_shift_is_wrap_angles_bit_for_bit():
    """``wrap_angle`` of a float (the window's heading alignment, the plants') wraps in floats;
    it gives what its numpy form gives, at random headings and at the wrap's edges."""
    import math

    from ddmpc.model import wrap_angle

    rng = np.random.default_rng(9)
    values = [*rng.uniform(-50, 50, 20_000), math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0, 1e-17, 2 * math.pi]
    for d in values:
        assert type(wrap_angle(float(d))) is float
        assert wrap_angle(float(d)) == float(wrap_angle(np.array(d))), d      # a 0-d array: numpy's form
    tr = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 20.0), 0.16)
    for heading in rng.uniform(-20, 20, 50):
        w = tr.window(1.0, np.array([0.0, 0.0, heading]), 10, 0.1)
        assert abs(w.states[0, 2] - heading) <= math.pi
