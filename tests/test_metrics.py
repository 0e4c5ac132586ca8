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
