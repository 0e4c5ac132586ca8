import numpy as np
import pytest

from ddmpc.metrics import cross_track_errors_m, jerk, summary_stats_ms


def test_cross_track_is_exact_for_a_polyline():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.3], [1.2, 0.5], [2.0, -1.0], [0.5, 0.0]])
    np.testing.assert_allclose(cross_track_errors_m(pts, path), [0.3, 0.2, np.hypot(1, 1), 0.0], atol=1e-12)


def test_jerk_is_second_difference_over_dt_squared():
    v = np.array([0.0, 0.1, 0.3, 0.6])
    np.testing.assert_allclose(jerk(v, 0.1), [10.0, 10.0])
    assert jerk(np.array([1.0]), 0.1).size == 0


def test_summary_stats():
    s = summary_stats_ms(np.array([0.001, 0.002, 0.003]))
    assert s["median"] == pytest.approx(2.0) and s["max"] == pytest.approx(3.0)


def test_cross_track_is_the_true_distance_to_the_whole_polyline():
    """The nearest vertex of (5, 1.2) is (6, 3) or (10, 0), but the nearest segment is the first."""
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 3.0], [6.0, 3.0]])
    pts = np.array([[5.0, 1.2], [8.0, 1.6], [11.0, 1.5], [7.0, 2.9], [-1.0, 0.0]])
    np.testing.assert_allclose(cross_track_errors_m(pts, path), [1.2, 1.4, 1.0, 0.1, 1.0], atol=1e-12)


def test_cross_track_agrees_with_brute_force_on_random_polylines():
    rng = np.random.default_rng(3)
    for _ in range(20):
        path = np.cumsum(rng.normal(size=(rng.integers(2, 40), 2)) * rng.choice([0.01, 1.0, 10.0]), axis=0)
        pts = rng.normal(scale=5.0, size=(200, 2))
        a, b = path[:-1], path[1:]
        ab = b - a
        s = np.clip(np.einsum("pij,ij->pi", pts[:, None] - a, ab) / np.maximum(np.sum(ab * ab, 1), 1e-18), 0, 1)
        brute = np.min(np.linalg.norm(a + s[..., None] * ab - pts[:, None], axis=2), axis=1)
        np.testing.assert_allclose(cross_track_errors_m(pts, path), brute, atol=1e-9)


def test_time_to_goal_is_null_when_never_reached_and_the_arrival_time_otherwise():
    from ddmpc.control.registry import build_controller
    from ddmpc.metrics import compute_metrics
    from ddmpc.model import preset
    from ddmpc.reference import PointTracking
    from ddmpc.sim import ClosedLoop

    robot = preset("burger")
    c = build_controller({"type": "nmpc-rti"}, robot, 0.1)
    far = ClosedLoop(robot, c, PointTracking([3.0, 0.0, 0.0]), [0, 0, 0], 2.0).run()
    assert compute_metrics(far)["time_to_goal_s"] is None
    # driven on after arrival: the time is the arrival, not the run length
    near = ClosedLoop(robot, c, PointTracking([0.5, 0.0, 0.0]), [0, 0, 0], 20.0, stop_when_finished=False).run()
    m = compute_metrics(near)
    assert near.steps == 200 and m["finished"]
    assert 2.0 < m["time_to_goal_s"] < 15.0
    assert np.hypot(*(near.states[near.finished_step + 1, :2] - [0.5, 0.0])) < 0.02


def test_cross_track_large_problems_take_the_kd_tree_path_and_agree():
    """Above a million point-segment pairs the KD-tree candidates are used: same distances."""
    s = np.linspace(0, 40, 4000)
    path = np.column_stack([s, np.sin(s)])
    pts = np.random.default_rng(1).uniform([-1, -2], [41, 2], size=(400, 2))
    big = cross_track_errors_m(pts, path)                       # 400 x 3999 > 1e6: KD-tree
    small = np.concatenate([cross_track_errors_m(pts[i:i + 100], path) for i in range(0, 400, 100)])
    np.testing.assert_allclose(big, small, atol=1e-12)
