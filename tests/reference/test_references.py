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
