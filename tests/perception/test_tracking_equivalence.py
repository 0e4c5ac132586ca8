"""The compiled tracker (one numba pass per scan, the tracks in arrays) against a reference: the
tracker as it was before, per cluster and per track in Python (kept here, small), on recorded
scan sequences. Every scan's keep-out mask, moving circles and tracks must be the same, bit
for bit; so must the clusters of :func:`cluster_returns`."""

import math

import numpy as np
import pytest

from ddmpc.navigation.tasks import default_dynabarn_file
from ddmpc.perception import LASER_PRESETS, LaserWorld, LogOddsMap, MoverTracker, Track, TrackerConfig, cast_scan, cluster_returns
from ddmpc.perception.tracking import _fit_centre, _kf_correct, _kf_predict
from ddmpc.planning import Movers

LASER = LASER_PRESETS["jackal"]
RATE_S = 1.0 / LASER.rate_hz
DYNABARN = default_dynabarn_file()          # ../shared/datasets/dynabarn, None where absent


# --- the reference: the tracker before it was compiled ----------------------------------------
def _ref_cluster_returns(points, gap_m, ranges_m=None, notch_m=0.05):
    if not len(points):
        return []
    jumps = np.flatnonzero(np.hypot(*np.diff(points, axis=0).T) > gap_m) + 1
    clusters = np.split(np.arange(len(points)), jumps)
    if ranges_m is None:
        return clusters
    out = []
    for idx in clusters:
        r = ranges_m[idx]
        if len(r) < 5:
            out.append(idx)
            continue
        before = np.minimum.accumulate(r)
        after = np.minimum.accumulate(r[::-1])[::-1]
        peak = np.flatnonzero((r[1:-1] >= r[:-2]) & (r[1:-1] >= r[2:])
                              & (r[1:-1] - before[:-2] > notch_m) & (r[1:-1] - after[2:] > notch_m)) + 1
        if not len(peak):
            out.append(idx)
            continue
        cuts = peak[np.concatenate([[True], np.diff(peak) > 1])]
        out.extend(part for part in np.split(idx, cuts) if len(part))
    return out


def _ref_centre(points, origin, radius_m):
    return np.array(_fit_centre(np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
                                float(origin[0]), float(origin[1]), float(radius_m), 3))


class _ReferenceTracker:
    def __init__(self, cfg):
        self.cfg, self.tracks, self.born, self.time_s = cfg, [], 0, -math.inf

    def update(self, scan, static_map=None):
        cfg = self.cfg
        t_s = float(scan.time_s)
        keep_out = np.zeros(len(scan.ranges_m), dtype=bool)
        beams = np.flatnonzero(np.isfinite(scan.ranges_m) & (scan.ranges_m <= cfg.max_range_m))
        for tr in self.tracks:
            dt = t_s - tr.time_s
            if dt > 0:
                _kf_predict(tr.x, tr.p, dt, cfg.accel_std_mps2 ** 2)
                tr.time_s = t_s
        self.time_s = t_s
        if len(beams):
            a = scan.angles_rad[beams] + scan.pose[2]
            o = scan.origin()
            r = scan.ranges_m[beams]
            pts = np.column_stack([o[0] + r * np.cos(a), o[1] + r * np.sin(a)])
            firm = static_map.firmly_occupied(pts) if static_map is not None else np.zeros(len(pts), dtype=bool)
            candidates = []
            for idx in _ref_cluster_returns(pts, cfg.cluster_gap_m, r):
                if len(idx) < cfg.min_points:
                    continue
                c = pts[idx]
                width = float(np.hypot(*(c[-1] - c[0])))
                if width > cfg.max_object_m or np.count_nonzero(firm[idx]) * 2 > len(idx):
                    continue
                radius = float(np.clip(0.5 * width, 0.05, 0.5 * cfg.max_object_m))
                near = c[np.argmin(r[idx])]
                ray = near - o
                candidates.append((near + ray / max(float(np.hypot(*ray)), 1e-9) * radius, radius, beams[idx], c))
            candidates.sort(key=lambda c: float(np.hypot(*(c[0] - o))))
            self._associate(candidates[: cfg.max_tracks], t_s, keep_out, o)
        self.tracks = [tr for tr in self.tracks if t_s - tr.last_seen_s <= cfg.max_unseen_s]
        self._merge()
        return keep_out

    def _associate(self, candidates, t_s, keep_out, origin):
        cfg = self.cfg
        if not candidates:
            return
        centres = np.array([c[0] for c in candidates]).reshape(-1, 2)
        pos = np.array([tr.x[:2] for tr in self.tracks]).reshape(-1, 2)
        dist = np.hypot(pos[:, None, 0] - centres[None, :, 0], pos[:, None, 1] - centres[None, :, 1])
        gate = cfg.gate_m + 2.0 * np.sqrt(np.array([max(tr.p[0, 0], tr.p[1, 1]) for tr in self.tracks]))
        ti_all, ci_all = np.nonzero(dist < gate[:, None])
        order = np.lexsort((ci_all, ti_all, dist[ti_all, ci_all]))
        used_t, used_c = set(), set()
        for ti, ci in zip(ti_all[order].tolist(), ci_all[order].tolist()):
            if ti in used_t or ci in used_c:
                continue
            used_t.add(ti)
            used_c.add(ci)
            tr = self.tracks[ti]
            _, radius, idx, pts = candidates[ci]
            tr.radius_m = max(tr.radius_m, radius)
            z = _ref_centre(pts, origin, tr.radius_m)
            _kf_correct(tr.x, tr.p, float(z[0]), float(z[1]), cfg.measurement_std_m ** 2)
            tr.hits += 1
            tr.last_seen_s = t_s
            if tr.hits >= cfg.confirm_hits:
                tr._confirmed = True
                speed = tr.speed_mps
                tr.moving = speed > cfg.moving_speed_mps or (tr.moving and speed > 0.5 * cfg.moving_speed_mps)
            if tr.moving or not tr.confirmed:
                keep_out[idx] = True
        radii = np.array([tr.radius_m for tr in self.tracks]) + cfg.measurement_std_m * 3
        for ci, (centre, radius, idx, _) in enumerate(candidates):
            if ci in used_c:
                continue
            inside = np.flatnonzero(dist[:, ci] < radii) if len(radii) else ()
            owner = self.tracks[int(inside[0])] if len(inside) else None
            if owner is not None:
                if owner.moving or not owner.confirmed:
                    keep_out[idx] = True
                continue
            if len(self.tracks) >= cfg.max_tracks:
                continue
            p = np.diag([cfg.measurement_std_m ** 2] * 2 + [2.0 ** 2] * 2)
            centre = _ref_centre(candidates[ci][3], origin, radius)
            self.tracks.append(Track(self.born, np.array([centre[0], centre[1], 0.0, 0.0]), p, t_s, radius,
                                     last_seen_s=t_s))
            self.born += 1
            keep_out[idx] = True

    def _merge(self):
        if len(self.tracks) < 2:
            return
        order = sorted(self.tracks, key=lambda t: (-t.hits, t.id))
        xy = np.array([t.x[:2] for t in order])
        radius = np.array([t.radius_m for t in order])
        dist = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        inside = dist < np.maximum(radius[:, None], radius[None, :])
        kept = np.zeros(len(order), dtype=bool)
        for i in range(len(order)):
            kept[i] = not np.any(inside[i] & kept)
        self.tracks = sorted((t for t, k in zip(order, kept) if k), key=lambda t: t.id)

    def obstacles(self, t_s=None):
        t_s = self.time_s if t_s is None else t_s
        sig = self.cfg.uncertainty_sigmas
        rows = []
        for tr in self.tracks:
            if tr.confirmed and not tr.moving:
                continue
            dt = max(0.0, t_s - tr.time_s)
            v = tr.x[2:] if tr.moving else np.zeros(2)
            pos = tr.x[:2] + v * dt
            pos_sd = math.sqrt(max(tr.p[0, 0], tr.p[1, 1]))
            vel_sd = math.sqrt(max(tr.p[2, 2], tr.p[3, 3])) if tr.moving else 0.0
            margin = self.cfg.mover_margin_m if tr.moving else 0.0
            rows.append([pos[0], pos[1], tr.radius_m + sig * pos_sd + margin, v[0], v[1], min(sig * vel_sd, 1.0)])
        return np.array(rows, dtype=float).reshape(-1, 6)


# --- the recorded sequences -------------------------------------------------------------------
def _same_tracks(a, b):
    return len(a) == len(b) and all(
        s.id == t.id and np.array_equal(s.x, t.x) and np.array_equal(s.p, t.p) and s.time_s == t.time_s
        and s.radius_m == t.radius_m and s.hits == t.hits and s.last_seen_s == t.last_seen_s
        and s.moving == t.moving and s.confirmed == t.confirmed for s, t in zip(a, b))


def _replay(world, poses, cfg, shape, origin_m, quantum_m=0.0):
    """Scan ``world`` from each of ``poses`` (one scan period apart), each tracker with its own
    map updated with its own keep-out mask; asserts each scan's outputs are equal. Returns how
    many scans had a mover and how many tracks were born. ``quantum_m``: ranges rounded to it
    (ties: flat-topped notches, two returns as near)."""
    ref, new = _ReferenceTracker(cfg), MoverTracker(cfg)
    ref_map, new_map = LogOddsMap(shape, 0.05, origin_m), LogOddsMap(shape, 0.05, origin_m)
    with_movers = 0
    for k, pose in enumerate(poses):
        scan = cast_scan(world, pose, LASER, k * RATE_S)
        if quantum_m:
            scan.ranges_m = np.round(scan.ranges_m / quantum_m) * quantum_m
        ko_ref, ko_new = ref.update(scan, ref_map), new.update(scan, new_map)
        assert np.array_equal(ko_ref, ko_new), f"scan {k}: keep-out masks differ"
        assert np.array_equal(ref.obstacles(), new.obstacles()), f"scan {k}: moving circles differ"
        assert np.array_equal(ref.obstacles(scan.time_s + 0.7), new.obstacles(scan.time_s + 0.7)), f"scan {k}"
        assert _same_tracks(ref.tracks, new.tracks), f"scan {k}: tracks differ"
        assert [t.id for t in new.movers()] == [t.id for t in ref.tracks if t.confirmed and t.moving]
        ref_map.update(scan, ko_ref)
        new_map.update(scan, ko_new)
        with_movers += bool(new.movers())
        # the clusters of every scan, with and without the ranges' notches
        ok = np.isfinite(scan.ranges_m)
        pts, r = scan.points(), scan.ranges_m[ok]
        for args in ((pts, 0.3), (pts, 0.3, r), (pts, 0.3, r, 0.02)):
            got, want = cluster_returns(*args), _ref_cluster_returns(*args)
            assert len(got) == len(want) and all(np.array_equal(g, w) for g, w in zip(got, want)), f"scan {k}: clusters"
    assert new.born == ref.born
    return with_movers, new.born


def _street():
    """A robot driving along x past posts and a wall while cylinders cross, come head-on and
    pass behind one another (pieces, notches, merges), one too slow to be a mover."""
    movers = Movers.constant_velocity([
        [3.0, -3.0, 0.0, 1.2, 0.3], [8.0, 0.4, -1.0, 0.0, 0.3], [5.0, 2.5, 0.0, -1.0, 0.5],
        [5.6, -2.5, 0.0, 1.1, 0.5], [4.0, 1.5, 0.15, 0.0, 0.25], [6.5, 3.5, -0.8, -0.9, 0.4]])
    wall = np.zeros((260, 200), dtype=bool)
    wall[40:240, 10:14] = True                      # a wall at y ~ -4.4 m, x 1..11 m
    posts = np.array([[4.0, -1.4, 0.2], [6.0, 1.2, 0.15], [9.0, -0.8, 0.3]])
    return LaserWorld(posts, wall, np.array([-1.0, -5.0]), 0.05, movers=movers)


@pytest.mark.parametrize("cfg, quantum_m", [(TrackerConfig(), 0.0), (TrackerConfig(), 0.02),
                                            (TrackerConfig(max_tracks=3, confirm_hits=2, max_unseen_s=0.2), 0.0),
                                            (TrackerConfig(cluster_gap_m=0.6, max_object_m=3.0, gate_m=0.3), 0.0)],
                         ids=["default", "ranges in 2 cm steps", "few tracks", "wide clusters"])
def test_the_compiled_tracker_gives_the_reference_tracks_on_a_street(cfg, quantum_m):
    poses = [[0.5 * k * RATE_S, 0.1 * math.sin(0.05 * k), 0.05 * math.sin(0.03 * k)] for k in range(120)]
    with_movers, born = _replay(_street(), poses, cfg, (300, 240), (-1.0, -5.0), quantum_m)
    assert with_movers > 30 and born > 3                # the sequence did exercise the tracker


@pytest.mark.skipif(DYNABARN is None, reason="../shared/datasets/dynabarn not present")
@pytest.mark.parametrize("index", [341, 346])
def test_the_compiled_tracker_gives_the_reference_tracks_in_a_dynabarn_world(index):
    from ddmpc.planning.movers import load_dynabarn

    w = load_dynabarn(DYNABARN, index)
    world = LaserWorld.from_grid(w.grid, movers=w.movers)
    start = np.asarray(w.start_pose, dtype=float)
    # straight at the goal at 1 m/s, swaying a little: the robot's view turns as it would
    poses = [[start[0] - 1.0 * k * RATE_S, start[1] + 0.3 * math.sin(0.1 * k), start[2] + 0.1 * math.sin(0.07 * k)]
             for k in range(160)]
    with_movers, born = _replay(world, poses, TrackerConfig(), (480, 480), (-12.0, -12.0))
    assert with_movers > 20 and born > 3


def test_clusters_are_the_reference_ones_on_rough_ranges():
    """Ranges in coarse steps (flat-topped notches, plateaus, equal neighbours) and some nan:
    the compiled clustering splits where the reference does."""
    rng = np.random.default_rng(7)
    for case in range(300):
        m = int(rng.integers(1, 60))
        r = 2.0 + np.round(rng.normal(0.0, 0.15, m).cumsum() / 0.05) * 0.05
        if case % 5 == 0:
            r[rng.integers(0, m, 2)] = np.nan
        a = np.linspace(-0.5, 0.5, m)
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
        for args in ((pts, 0.15), (pts, 0.15, r), (pts, 0.4, r, 0.04), (pts, 0.4, r, 0.0)):
            got, want = cluster_returns(*args), _ref_cluster_returns(*args)
            assert len(got) == len(want) and all(np.array_equal(g, w) for g, w in zip(got, want)), f"case {case}"
    assert cluster_returns(np.zeros((0, 2)), 0.3) == []


def test_tracks_handed_to_another_tracker_go_on_the_same():
    """``tracks`` read and assigned (a snapshot restored) carry the whole state."""
    world = _street()
    a, b = MoverTracker(), MoverTracker()
    for k in range(30):
        a.update(cast_scan(world, [0.0, 0.0, 0.0], LASER, k * RATE_S))
    b.tracks, b.born, b.time_s = a.tracks, a.born, a.time_s
    assert _same_tracks(a.tracks, b.tracks) and a.tracks
    for k in range(30, 60):
        scan = cast_scan(world, [0.0, 0.0, 0.0], LASER, k * RATE_S)
        assert np.array_equal(a.update(scan), b.update(scan))
        assert np.array_equal(a.obstacles(), b.obstacles()) and _same_tracks(a.tracks, b.tracks)
    a.reset()
    assert a.tracks == [] and len(a.obstacles()) == 0 and a.born == 0
