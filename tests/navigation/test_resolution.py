"""The variable-resolution hack in its two forms: the MPC tracks the kept waypoints (dense
in turns, sparse on straights), or only the speed profile follows them."""

import numpy as np
import pytest

from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.model import preset
from ddmpc.navigation import NavConfig, navigate
from ddmpc.navigation.route import plan_route
from ddmpc.planning import from_ascii, polyline_path, rounded_path, variable_resolution
from ddmpc.planning.waypoints import waypoints_along
from ddmpc.reference import PathTracking, RefWindow, TrackedWaypoints
from ddmpc.sim import LatencyConfig

#: a long straight, then a right-angle turn (4-connected A*: one corner)
STRAIGHT_THEN_TURN = """
################
#..............#
#S.............#
#..............#
###########....#
###########....#
###########....#
###########..G.#
################
"""


def _world():
    grid = from_ascii(STRAIGHT_THEN_TURN, cell_size_m=0.8)
    return grid, [*grid.cell_center(grid.start_cell), 0.3], grid.cell_center(grid.goal_cell)


def _cfg(**kw) -> NavConfig:
    return NavConfig(connectivity=4, latency=LatencyConfig("none"), **kw)


def test_resolution_form_is_validated_naming_the_field():
    with pytest.raises(ValueError, match=r"^navigation\.resolution_form: must be one of waypoints, profile"):
        NavConfig(resolution_form="geometry")
    with pytest.raises(ValueError, match=r"^navigation\.free_waypoint_weight"):
        NavConfig(free_waypoint_weight=1.5)
    with pytest.raises(ValueError, match=r"^waypoints\.s_m"):
        TrackedWaypoints(np.array([0.0, 0.0]), 0.1)


def test_waypoints_along_a_polyline_are_the_variable_resolution_waypoints():
    vertices = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    expected, _ = variable_resolution(vertices, 0.1, 0.5, 0.6)
    path = polyline_path(vertices)
    s = waypoints_along(path, [4.0], 0.1, 0.5, 0.6)
    xy = path.at(s)[0]
    assert len(xy) == len(expected)
    np.testing.assert_allclose(xy, expected, atol=0.02)       # the path's samples are 1 cm apart
    gaps = np.diff(s)
    near = np.abs(s[:-1] - 4.0) < 0.6 - 1e-6
    assert np.allclose(gaps[near], 0.1, atol=0.011) and np.max(gaps[~near]) == pytest.approx(0.5, abs=0.011)


def test_waypoints_along_a_rounded_path_are_dense_through_its_arc():
    """A 1.5 m arc (far longer than the turn zone): dense all through it, sparse before and after."""
    vertices = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0]])
    path = rounded_path(vertices, [0.0, 1.0, 0.0])
    s = waypoints_along(path, [path.length_m / 2], 0.1, 0.5, 0.3)
    curved = np.abs(path.at(s[:-1])[2]) > 0
    assert curved.sum() >= 14                                   # pi/2 x 1 m of arc at 0.1 m
    assert np.all(np.diff(s)[curved] <= 0.1 + 1e-9)
    assert np.max(np.diff(s)) == pytest.approx(0.5, abs=0.011)


def test_stage_weights_pin_dense_waypoints_and_free_the_stretch_between_sparse_ones():
    wp = TrackedWaypoints(np.array([0.0, 0.1, 0.2, 0.3, 0.8, 1.3]), reach_m=0.1, free_weight=0.2)
    s = np.linspace(0.0, 1.3, 1301)
    w = wp.stage_position_weights(s)
    assert np.all(w[s <= 0.3] == pytest.approx(1.0))           # dense: pinned whatever the phase
    np.testing.assert_allclose(wp.stage_position_weights(np.array([0.8, 0.85, 0.55, 1.05])), [1.0, 0.6, 0.2, 0.2])
    assert np.all((w >= 0.2 - 1e-12) & (w <= 1.0 + 1e-12))


def test_the_compiled_window_scale_is_the_numpy_definition():
    """``waypoint_scale`` (what each navigation tick runs) against the stages' arc lengths put
    through ``stage_position_weights``: wheels from rest to past the path's end, where s holds;
    waypoints closer than their reach too (where two hats overlap, the weight is held at 1)."""
    from ddmpc.reference.kernels import waypoint_scale

    wp = TrackedWaypoints(np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.8, 0.85, 1.3]), reach_m=0.1, free_weight=0.2)
    rng = np.random.default_rng(4)
    for s0 in (0.0, 0.27, 1.0, 1.3):
        wheels = np.abs(rng.normal(0.3, 0.2, size=(25, 2)))
        stage_s = np.minimum(s0 + 0.1 * np.cumsum(0.5 * (wheels[:, 0] + wheels[:, 1])), 1.3)
        out = np.empty((25, 3))
        waypoint_scale(s0, 0.1, wheels, 1.3, wp.s_m, wp.reach_m, wp.free_weight, out)
        np.testing.assert_allclose(out[:, 0], wp.stage_position_weights(stage_s), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(out[:, 1], out[:, 0])
        assert np.all(out[:, 2] == 1.0)


def _tracked_plan(form: str, **kw):
    grid, start, goal = _world()
    return plan_route(grid, start[:2], goal, preset("tiago"), _cfg(resolution_form=form, **kw))


@pytest.mark.parametrize("hacks", [("resolution",), ("resolution", "corrective", "adaptive")])
def test_in_the_waypoint_form_the_window_is_pinned_at_the_kept_waypoints(hacks):
    """The reference window's fully weighted stages are the kept waypoints: every stage through
    the turn (dense waypoints), on the straight only those beside a sparse waypoint. In the
    profile form the window has no per-stage weights at all."""
    plan = _tracked_plan("waypoints", hacks=hacks)
    path, wp = plan.path, plan.path.waypoints
    assert wp is not None
    np.testing.assert_allclose(path.at(wp.s_m)[0], plan.waypoints)       # the plan's waypoints are tracked
    # laid along the path tracked (the rounded one with corrective turns): from its start to its end,
    # dense all through its arc
    assert wp.s_m[0] == 0.0 and wp.s_m[-1] == pytest.approx(path.length_m, abs=1e-9)
    arc_s = path.s_m[np.abs(path.curvature_inv_m) > 0]
    if "corrective" in hacks:
        assert len(arc_s) > 10
    assert all(np.min(np.abs(wp.s_m - s)) <= 0.05 + 1e-9 for s in arc_s)
    tracking = PathTracking(path, float(np.max(plan.speed_mps)), 0.4, speed_profile_mps=plan.speed_mps)
    turn_s = float(path.s_m[np.argmin(np.hypot(*(path.xy_m - plan.vertices[1]).T))])
    pinned_straight, stages_straight, pinned_turn, stages_turn = 0, 0, 0, 0
    for s_robot in np.arange(0.0, path.length_m - 1.0, 0.05):
        xy, th, _ = path.at(np.array([s_robot]))
        window = tracking.window(0.0, np.array([xy[0, 0], xy[0, 1], th[0]]), 20, 0.1)
        scale = window.state_weight_scale
        assert scale.shape == (20, 3) and np.all(scale[:, 2] == 1.0)
        full = scale[:, 0] > 1.0 - 1e-9
        for k in np.flatnonzero(full):                 # a pinned stage stands at a kept waypoint
            d = np.min(np.hypot(*(plan.waypoints - window.states[k + 1, :2]).T))
            assert d <= 0.1 + 1e-6
        stage_s = np.array([path.s_m[np.argmin(np.hypot(*(path.xy_m - p).T))] for p in window.states[1:, :2]])
        in_turn = np.abs(stage_s - turn_s) < 0.5
        pinned_turn += int(np.sum(full & in_turn))
        stages_turn += int(np.sum(in_turn))
        on_straight = stage_s < turn_s - 1.0
        pinned_straight += int(np.sum(full & on_straight))
        stages_straight += int(np.sum(on_straight))
    assert stages_turn > 100 and pinned_turn == stages_turn
    assert stages_straight > 500 and pinned_straight < 0.35 * stages_straight
    profile = _tracked_plan("profile", hacks=hacks)
    assert profile.path.waypoints is None
    window = PathTracking(profile.path, 0.5, 0.4, speed_profile_mps=profile.speed_mps).window(
        0.0, np.array([*profile.path.xy_m[0], 0.0]), 20, 0.1)
    assert window.state_weight_scale is None


@pytest.mark.slow
@pytest.mark.parametrize("hacks", [("resolution",), ("resolution", "corrective", "adaptive")])
def test_the_sparse_spacing_changes_the_driven_path_only_in_the_waypoint_form(hacks):
    """Straight then a turn, the robot starting 0.3 rad off the straight: with the waypoints
    tracked, sparser waypoints leave it freer on the straight and it drives another path; in
    the profile form the waypoints reach neither the path nor the weights: the same path. And
    the profile form is the waypoint form with nothing freed (a free weight of 1). (A free
    weight of 0.1, more freedom than the default 0.5, whose paths differ by under a mm here.)"""
    from scipy.spatial import cKDTree

    grid, start, goal = _world()
    driven = {}
    for form, free in (("waypoints", 0.1), ("profile", 0.1), ("waypoints", 1.0)):
        for spacing in (0.5, 1.5):
            r = navigate(grid, start, goal, preset("tiago"), _cfg(hacks=hacks, resolution_form=form,
                                                                  sparse_spacing_m=spacing, free_waypoint_weight=free))
            assert r.metrics["success"]
            driven[form, free, spacing] = r.run.states[:, :2]
    gap = {(form, free): float(np.max(cKDTree(driven[form, free, 0.5]).query(driven[form, free, 1.5])[0]))
           for form, free in (("waypoints", 0.1), ("profile", 0.1))}
    assert gap["profile", 0.1] < 1e-9, gap
    assert gap["waypoints", 0.1] > 2e-3, gap
    np.testing.assert_allclose(driven["waypoints", 1.0, 0.5], driven["profile", 0.1, 0.5], atol=1e-9)


@pytest.mark.parametrize("controller", ["nmpc-rti", "lmpc", "nmpc-ms"])
def test_per_stage_weight_scales_act_as_the_scaled_stage_weights(controller):
    """A window's ``(N, 3)`` state-weight scale is the same as those stage weights set on the
    controller: every controller reads it stage by stage."""
    robot = preset("tiago")
    n = 10
    spec = {"type": controller, "horizon": n, "weights": {"q": [10, 10, 1], "r": [0.1, 0.1], "r_delta": [0.05, 0.05]}}
    t = 0.1 * np.arange(n + 1)
    states = np.column_stack([0.5 * t, 0.05 + 0.0 * t, 0.0 * t])
    wheels = np.full((n, 2), 0.5)
    scale = np.ones((n, 3))
    scale[1::3, :2] = 0.05
    state = np.array([0.0, 0.0, 0.1])
    scaled = build_controller(spec, robot, 0.1)
    _, rec_scaled = scaled.step(state, RefWindow(states, wheels, state_weight_scale=scale))
    direct = build_controller(spec, robot, 0.1)
    sw = StageWeights.from_weights(MpcWeights(q=(10, 10, 1), r=(0.1, 0.1), r_delta=(0.05, 0.05)), n)
    direct.set_weights(StageWeights(sw.q * scale, sw.r, sw.r_delta))
    _, rec_direct = direct.step(state, RefWindow(states, wheels))
    np.testing.assert_allclose(rec_scaled.predicted, rec_direct.predicted, atol=1e-6)
    plain = build_controller(spec, robot, 0.1)
    _, rec_plain = plain.step(state, RefWindow(states, wheels))
    assert np.max(np.abs(rec_plain.predicted - rec_scaled.predicted)) > 1e-3


@pytest.mark.slow
def test_the_sood_ablation_runs_both_forms_and_the_density_rows(capsys):
    from ddmpc.bench.nav import bench_sood

    rows = bench_sood(n_worlds=1, latency=LatencyConfig("none"), sparse_spacings_m=(1.0,))["sood"]
    labels = [r["hacks"] for r in rows]
    assert labels == ["none", "AR", "AR(p)", "TC", "AW", "AR+TC", "AR(p)+TC", "AR+AW", "AR(p)+AW", "TC+AW",
                      "AR+TC+AW", "AR(p)+TC+AW", "AR@1m+TC+AW"]
    assert all(r["runs"] == 1 for r in rows)
    assert "| AR(p)+TC+AW | " in capsys.readouterr().out
