"""Tracking what moves from scans alone: clusters, the constant-velocity filter against the
true motion (a crossing and a head-on mover), movers kept out of the static map."""

import math

import numpy as np
import pytest

from ddmpc.perception import LASER_PRESETS, LaserWorld, LogOddsMap, MoverTracker, TrackerConfig, cast_scan, cluster_returns
from ddmpc.planning import Movers

LASER = LASER_PRESETS["jackal"]
RATE_S = 1.0 / LASER.rate_hz


def _run(movers: Movers, pose, duration_s: float, tracker: MoverTracker, live: LogOddsMap | None = None):
    """Scans from a robot standing at ``pose`` while ``movers`` move; returns the errors
    ``(position_m, velocity_mps)`` of the confirmed mover track nearest each true mover, per scan."""
    world = LaserWorld(np.zeros((0, 3)), movers=movers)
    errors = []
    for k in range(int(duration_s / RATE_S)):
        t = k * RATE_S
        scan = cast_scan(world, pose, LASER, t)
        keep_out = tracker.update(scan, live)
        if live is not None:
            live.update(scan, keep_out)
        truth = movers.state_at(t)
        for tr in tracker.movers():
            d = np.hypot(truth[:, 0] - tr.x[0], truth[:, 1] - tr.x[1])
            j = int(np.argmin(d))
            errors.append((d[j], float(np.hypot(*(truth[j, 3:5] - tr.x[2:])))))
    return np.array(errors).reshape(-1, 2)


@pytest.mark.parametrize("case, row", [
    ("crossing", [3.0, -3.0, 0.0, 1.2, 0.3]),      # 3 m ahead, crossing left to right at 1.2 m/s
    ("head-on", [6.0, 0.0, -1.0, 0.0, 0.3]),       # straight at the robot at 1 m/s
])
def test_a_mover_is_tracked_within_a_few_centimetres_and_its_velocity_found(case, row):
    tracker = MoverTracker()
    err = _run(Movers.constant_velocity([row]), [0.0, 0.0, 0.0], 4.0, tracker)
    assert len(err) > 0.6 * 4.0 / RATE_S, f"{case}: the mover was a confirmed mover in too few scans ({len(err)})"
    pos, vel = err[:, 0], err[:, 1]
    assert np.median(pos) < 0.06 and np.percentile(pos, 95) < 0.15, f"{case}: position error {np.median(pos):.3f} m"
    assert np.median(vel) < 0.15 and np.percentile(vel, 95) < 0.5, f"{case}: velocity error {np.median(vel):.3f} m/s"
    assert len(tracker.movers()) == 1 and tracker.born <= 2


def test_a_post_that_stands_still_is_never_a_mover():
    tracker = MoverTracker()
    world = LaserWorld(np.array([[3.0, 0.5, 0.2]]))
    for k in range(40):
        tracker.update(cast_scan(world, [0.0, 0.0, 0.0], LASER, k * RATE_S))
    assert not tracker.movers()
    assert len(tracker.obstacles()) == 0          # judged static: the map holds it, not the tracker


def test_two_cylinders_side_by_side_are_two_clusters_and_a_wall_one():
    # two cylinders touching in the view (one passing behind the other), then a wall
    world = LaserWorld(np.array([[3.0, 0.3, 0.5], [3.4, -0.6, 0.5]]))
    scan = cast_scan(world, [0.0, 0.0, 0.0], LASER)
    ok = np.isfinite(scan.ranges_m)
    pts = scan.points()
    assert len(cluster_returns(pts, 0.3)) == 1                   # one run of returns ...
    assert len(cluster_returns(pts, 0.3, scan.ranges_m[ok])) == 2   # ... split at the notch between them
    wall = LaserWorld(np.zeros((0, 3)), np.ones((1, 40), dtype=bool), np.array([3.0, -4.0]), 0.2)
    scan = cast_scan(wall, [0.0, 0.0, 0.0], LASER)
    ok = np.isfinite(scan.ranges_m)
    assert len(cluster_returns(scan.points(), 0.3, scan.ranges_m[ok])) == 1


def test_a_crossing_mover_is_kept_out_of_the_static_map():
    """With the tracker the mover's returns are not mapped (beyond the few scans before it is
    first seen as a cluster); without, its path is smeared into the map."""
    movers = Movers.constant_velocity([[3.0, -3.0, 0.0, 1.2, 0.3]])
    tracked = LogOddsMap((120, 120), 0.05, (-1.0, -3.0))
    _run(movers, [0.0, 0.0, 0.0], 5.0, MoverTracker(), tracked)
    world = LaserWorld(np.zeros((0, 3)), movers=movers)
    plain = LogOddsMap((120, 120), 0.05, (-1.0, -3.0))
    for k in range(int(5.0 / RATE_S)):
        plain.update(cast_scan(world, [0.0, 0.0, 0.0], LASER, k * RATE_S))
    assert np.count_nonzero(tracked.ever_occupied) == 0
    assert np.count_nonzero(plain.ever_occupied) > 20


def test_the_mpc_gets_a_mover_with_its_velocity_and_a_margin():
    cfg = TrackerConfig()
    tracker = MoverTracker(cfg)
    _run(Movers.constant_velocity([[3.0, -3.0, 0.0, 1.2, 0.3]]), [0.0, 0.0, 0.0], 2.0, tracker)
    rows = tracker.obstacles()
    assert rows.shape == (1, 6)
    assert abs(rows[0, 4] - 1.2) < 0.2 and abs(rows[0, 3]) < 0.2        # its velocity
    assert rows[0, 2] >= 0.3 - 0.05 + cfg.mover_margin_m               # its radius, and the mover margin
    ahead = tracker.obstacles(tracker.time_s + 1.0)                     # predicted a second on
    assert abs(ahead[0, 1] - rows[0, 1] - rows[0, 4]) < 1e-9


@pytest.mark.parametrize("field, value", [("gate_m", 0.0), ("confirm_hits", 0), ("max_tracks", 10**6),
                                          ("accel_std_mps2", math.nan), ("mover_margin_m", -1.0)])
def test_tracker_settings_are_bounded_and_named(field, value):
    with pytest.raises(ValueError, match=f"sensing.tracking.{field}"):
        TrackerConfig(**{field: value})


def test_a_cylinder_that_turns_at_a_keyframe_is_followed_within_a_few_scans():
    """A DynaBARN cylinder (0.5 m, 1.7 m/s) crossing 4 m ahead turns by 90 degrees at a
    keyframe, towards the robot, in an instant: the filter's velocity follows the turn within
    a few scans (with 4 m/s^2 of white acceleration it lagged), and before the turn it is as
    steady as on a straight."""
    movers = Movers.from_keyframes([(0.5, math.inf, [[0.0, 3.0, -3.4], [2.0, 3.0, 0.0], [4.0, -0.4, 0.0]])])
    world = LaserWorld(np.zeros((0, 3)), movers=movers)
    tracker = MoverTracker()
    before, after = [], []
    for k in range(int(2.5 / RATE_S) + 1):
        t = k * RATE_S
        tracker.update(cast_scan(world, [-1.0, 0.0, 0.0], LASER, t))
        truth = movers.state_at(t)[0]
        tracks = tracker.movers()
        assert tracks or t < 0.3, f"no mover track at {t:.2f} s"
        if tracks:
            tr = min(tracks, key=lambda m: math.hypot(*(m.x[:2] - truth[:2])))
            err = math.hypot(*(tr.x[2:] - truth[3:5]))
            (before if 1.0 <= t < 2.0 else after if t >= 2.2 else []).append(err)
    assert np.median(before) < 0.15, np.median(before)
    assert max(after) < 0.45, max(after)          # 0.2-0.5 s after the turn: 0.82 m/s at 4 m/s^2, 0.27 at 8
