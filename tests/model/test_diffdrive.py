import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddmpc.model import (
    PRESETS,
    RobotParams,
    align_angles,
    discrete_jacobians,
    discrete_step,
    preset,
    rk4_step,
    twist_to_wheels,
    wheel_rates_to_speeds,
    wheel_speeds_to_rates,
    wheels_to_twist,
    wrap_angle,
)

finite = st.floats(-50, 50, allow_nan=False)


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_jacobians_match_finite_differences(method):
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform([-2, -2, -4], [2, 2, 4])
        u = rng.uniform(-0.5, 0.5, 2)
        a, b = discrete_jacobians(x, u, 0.1, 0.16, method)
        eps = 1e-6
        a_fd = np.column_stack([(discrete_step(x + eps * e, u, 0.1, 0.16, method)
                                 - discrete_step(x - eps * e, u, 0.1, 0.16, method)) / (2 * eps) for e in np.eye(3)])
        b_fd = np.column_stack([(discrete_step(x, u + eps * e, 0.1, 0.16, method)
                                 - discrete_step(x, u - eps * e, 0.1, 0.16, method)) / (2 * eps) for e in np.eye(2)])
        np.testing.assert_allclose(a, a_fd, atol=1e-8)
        np.testing.assert_allclose(b, b_fd, atol=1e-8)


def test_jacobians_broadcast_over_a_horizon():
    rng = np.random.default_rng(4)
    x, u = rng.normal(size=(7, 3)), rng.normal(size=(7, 2))
    a, b = discrete_jacobians(x, u, 0.1, 0.2, "rk4")
    a3, b3 = discrete_jacobians(x[3], u[3], 0.1, 0.2, "rk4")
    np.testing.assert_allclose(a[3], a3)
    np.testing.assert_allclose(b[3], b3)


def test_rk4_matches_exact_arc_for_constant_twist():
    v, omega, wheel_base = 0.2, 0.8, 0.16
    u = twist_to_wheels([v, omega], wheel_base)
    x = np.array([0.3, -0.1, 0.5])
    t_total, n = 5.0, 50
    for _ in range(n):
        x = rk4_step(x, u, t_total / n, wheel_base)
    th0, th1 = 0.5, 0.5 + omega * t_total
    exact = np.array([0.3 + v / omega * (math.sin(th1) - math.sin(th0)),
                      -0.1 - v / omega * (math.cos(th1) - math.cos(th0)), th1])
    np.testing.assert_allclose(x, exact, atol=1e-7)
    # Euler at the same step is visibly worse: the test can tell the two apart.
    xe = np.array([0.3, -0.1, 0.5])
    for _ in range(n):
        xe = discrete_step(xe, u, t_total / n, wheel_base, "euler")
    assert np.linalg.norm(xe[:2] - exact[:2]) > 1e-3


@given(finite, finite)
def test_twist_wheel_round_trip(v, omega):
    w = twist_to_wheels([v, omega], 0.287)
    np.testing.assert_allclose(wheels_to_twist(w, 0.287), [v, omega], atol=1e-9)
    np.testing.assert_allclose(wheel_rates_to_speeds(wheel_speeds_to_rates(w, 0.033), 0.033), w, atol=1e-9)


def test_wheel_definitions():
    v, omega = wheels_to_twist([0.1, 0.3], 0.16)
    assert v == pytest.approx(0.2) and omega == pytest.approx(0.2 / 0.16)


@settings(max_examples=300)
@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_angle_range_and_equivalence(a):
    w = float(wrap_angle(a))
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6) and math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)


def test_align_angles_keeps_first_within_pi_of_target():
    seq = np.array([3.1, -3.1, -3.0])  # crosses +-pi
    out = align_angles(seq, to_rad=-9.4)
    assert abs(out[0] - (-9.4)) <= math.pi
    assert np.all(np.abs(np.diff(out)) < 0.2)


def test_presets_have_the_published_figures():
    assert preset("burger").wheel_base_m == 0.160 and preset("burger").max_wheel_speed_mps == 0.22
    assert preset("burger").max_angular_speed_radps == 2.84
    assert preset("waffle").wheel_base_m == 0.287 and preset("waffle").max_wheel_speed_mps == 0.26
    assert preset("jackal").wheel_radius_m == 0.098 and preset("jackal").max_wheel_speed_mps == 2.0
    assert preset("tiago").wheel_base_m == 0.4044
    assert set(PRESETS) >= {"burger", "waffle", "jackal", "tiago"}


def test_bad_robot_parameters_name_the_field():
    with pytest.raises(ValueError, match="robot.wheel_base_m"):
        RobotParams("x", wheel_base_m=-1, wheel_radius_m=0.03, max_wheel_speed_mps=1, max_wheel_accel_mps2=1)
    with pytest.raises(ValueError, match="robot.max_wheel_speed_mps"):
        RobotParams("x", wheel_base_m=0.2, wheel_radius_m=0.03, max_wheel_speed_mps=float("nan"),
                    max_wheel_accel_mps2=1)
    with pytest.raises(ValueError, match="unknown preset"):
        preset("roomba")


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_vectorised_rollout_equals_stepping(method):
    from ddmpc.model import rollout

    rng = np.random.default_rng(7)
    u = rng.uniform(-0.3, 0.3, size=(40, 2))
    x = np.array([0.2, -0.4, 3.0])
    states = [x]
    for k in range(40):
        states.append(discrete_step(states[-1], u[k], 0.1, 0.16, method))
    np.testing.assert_allclose(rollout(x, u, 0.1, 0.16, method), np.array(states), atol=1e-12)


@settings(max_examples=200, deadline=None)   # the first call loads the compiled function
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_compiled_wrap_agrees_with_wrap_angle(a):
    from ddmpc.control.condensing import _wrap

    assert _wrap(a) == pytest.approx(float(wrap_angle(a)), abs=1e-9) or abs(abs(_wrap(a)) - math.pi) < 1e-9


def test_clip_wheels_of_one_command_is_the_array_form_bit_for_bit():
    """The per-tick path (a (2,) command, in floats) gives exactly what the array form does:
    the wheel bound, then v and omega where their bounds are tighter, NaN kept."""
    import dataclasses

    from ddmpc.model import PRESETS, clip_wheels, twist_to_wheels, wheels_to_twist

    rng = np.random.default_rng(4)
    slow = dataclasses.replace(preset("jackal"), max_linear_speed_mps=0.5)     # v's bound binds first
    back = dataclasses.replace(preset("jackal"), max_reverse_speed_mps=0.3)    # backwards only
    assert back.twist_limits_tighter and back.linear_speed_range_mps == (-0.3, 2.0)
    # the burger's own v and omega bounds never bind before its wheels': the reverse bound alone does
    burger_back = dataclasses.replace(preset("burger"), max_reverse_speed_mps=0.1)
    assert not preset("burger").twist_limits_tighter and burger_back.twist_limits_tighter
    np.testing.assert_allclose(clip_wheels(np.array([-0.2, -0.2]), burger_back), [-0.1, -0.1])
    np.testing.assert_allclose(clip_wheels(np.array([[-0.2, -0.2]]), burger_back), [[-0.1, -0.1]])
    for robot in [*(preset(name) for name in PRESETS), slow, back, burger_back]:
        for u in [*rng.uniform(-3, 3, size=(300, 2)), np.array([np.nan, 0.1]), np.array([0.1, np.nan]), np.array([-0.0, 0.0])]:
            w = robot.max_wheel_speed_mps
            expect = np.asarray(u, dtype=float).clip(-w, w)
            if robot.twist_limits_tighter:
                v, omega = wheels_to_twist(expect, robot.wheel_base_m)
                lowest = -min(robot.max_linear_speed_mps, robot.max_reverse_speed_mps)
                expect = twist_to_wheels([float(np.clip(v, lowest, robot.max_linear_speed_mps)),
                                          float(np.clip(omega, -robot.max_angular_speed_radps,
                                                        robot.max_angular_speed_radps))], robot.wheel_base_m)
            got = clip_wheels(u, robot)
            assert got.shape == (2,)
            np.testing.assert_array_equal(got, expect)
        assert any(not preset(n).twist_limits_tighter for n in PRESETS)   # both branches are reached
        # many commands at once: each as alone (the array form clipped a batch's v and omega only
        # where it could call float() on them, so a batch with tighter twist limits raised)
        batch = rng.uniform(-3, 3, size=(4, 5, 2))
        np.testing.assert_array_equal(clip_wheels(batch, robot),
                                      np.array([[clip_wheels(c, robot) for c in row] for row in batch]))


def test_wheels_to_twist_of_one_command_is_the_array_form_bit_for_bit():
    """The per-tick path (one float64 (2,) command, in floats) gives exactly the batch form's
    numbers, NaN and infinities and signed zeros included."""
    rng = np.random.default_rng(5)
    special = [np.array(c) for c in ([np.nan, 0.1], [np.inf, -np.inf], [-0.0, 0.0], [1e300, 1e300], [5e-324, 0.0])]
    for u in [*rng.normal(size=(500, 2)) * rng.choice([1e-8, 1.0, 1e8], size=(500, 1)), *special]:
        for wheel_base_m in (0.16, 0.43, 1.0 / 3.0):
            got = wheels_to_twist(u, wheel_base_m)
            expect = wheels_to_twist(u[None], wheel_base_m)[0]
            assert got.shape == (2,) and got.dtype == np.float64
            np.testing.assert_array_equal(got, expect)
            assert np.signbit(got).tolist() == np.signbit(expect).tolist()
