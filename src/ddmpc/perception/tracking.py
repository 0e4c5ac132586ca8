"""Tracking what moves, from scans alone: the robot is not told the motions.

Each scan's returns are split into clusters (consecutive beams whose returns lie close
together); clusters small enough to be an object (a person, a DynaBARN cylinder) are
associated with tracks, each a constant-velocity Kalman filter over ``[x, y, vx, vy]``
(white-acceleration process noise), with gating, birth on an unmatched cluster,
confirmation after a few hits and death after a time unseen. A confirmed track faster than
``moving_speed_mps`` is a *mover*.

What a tracker says about a scan (:meth:`MoverTracker.update`) is which beams belong to a
mover or to a track not yet judged: those stay out of the static log-odds map (the map's free
space along them still counts), so that a mover is not smeared into the map and the route is
not re-planned round something that will have moved away. A beam on a cell the map already
holds as firmly occupied is static structure and is never tracked (a wall seen between two
movers is a short cluster whose ends move as they do). The movers and the tracks not yet
judged go to the MPC as moving circles (:meth:`MoverTracker.obstacles`), predicted over its
horizon with their uncertainty as a growing margin.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numba as nb
import numpy as np

__all__ = ["TrackerConfig", "Track", "MoverTracker", "cluster_returns"]


@dataclass(frozen=True)
class TrackerConfig:
    """Configuration of :class:`MoverTracker` (every field bounded; errors name it).

    cluster_gap_m : consecutive returns farther apart than this start a new cluster.
    max_object_m : a cluster wider than this (end to end) is structure (a wall), not tracked.
    min_points : fewer returns than this are not a cluster (noise).
    gate_m : a cluster is matched to a track only within this of its predicted position, plus
        the distance its speed uncertainty allows.
    confirm_hits : hits after which a track is judged (a mover or static).
    max_unseen_s : a track not seen for this long is dropped.
    moving_speed_mps : a confirmed track faster than this is a mover; one that has been a mover
        stays one until slower than half of it.
    accel_std_mps2 : the process noise, white acceleration (m/s^2): how sharply movers turn.
    measurement_std_m : the cluster centre's noise (m).
    max_tracks : at most this many tracks (the nearest clusters are kept): a bound on the cost.
    max_range_m : clusters farther than this are not tracked (their returns go to the map).
    uncertainty_sigmas : the MPC's margin round a predicted mover: this many standard
        deviations of its position, growing with those of its velocity over the horizon.
    mover_margin_m : and this much more round a mover (its shape is only half seen, and it
        will not wait for the robot).
    """

    cluster_gap_m: float = 0.3
    max_object_m: float = 1.4
    min_points: int = 2
    gate_m: float = 0.8
    confirm_hits: int = 3
    max_unseen_s: float = 0.6
    moving_speed_mps: float = 0.25
    accel_std_mps2: float = 4.0
    measurement_std_m: float = 0.06
    max_tracks: int = 64
    max_range_m: float = 12.0
    uncertainty_sigmas: float = 1.0
    mover_margin_m: float = 0.1

    def __post_init__(self) -> None:
        bounds = {"cluster_gap_m": (0.01, 5.0), "max_object_m": (0.05, 20.0), "gate_m": (0.01, 10.0),
                  "max_unseen_s": (0.01, 60.0), "moving_speed_mps": (0.0, 20.0), "accel_std_mps2": (0.01, 100.0),
                  "measurement_std_m": (1e-4, 5.0), "max_range_m": (0.1, 1000.0), "uncertainty_sigmas": (0.0, 10.0),
                  "mover_margin_m": (0.0, 5.0)}
        for name, (lo, hi) in bounds.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"sensing.tracking.{name}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
        for name, (lo, hi) in {"min_points": (1, 1000), "confirm_hits": (1, 100), "max_tracks": (1, 1000)}.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"sensing.tracking.{name}: must be an integer in [{lo}, {hi}], got {v!r}")


@dataclass
class Track:
    """One tracked object: the filter's state ``x`` ``[x_m, y_m, vx_mps, vy_mps]`` and
    covariance ``p`` at ``time_s``, its radius estimate, its hits and whether it is a mover."""

    id: int
    x: np.ndarray
    p: np.ndarray
    time_s: float
    radius_m: float
    hits: int = 1
    last_seen_s: float = 0.0
    moving: bool = False

    @property
    def confirmed(self) -> bool:
        return self._confirmed

    _confirmed: bool = field(default=False, repr=False)

    @property
    def speed_mps(self) -> float:
        return float(math.hypot(self.x[2], self.x[3]))


@nb.njit(cache=True)
def _kf_predict(x, p, dt, q):
    """Constant velocity over ``dt``, white acceleration of variance ``q``: ``x`` ``(4,)`` and
    ``p`` ``(4, 4)`` in place (x, y, vx, vy)."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    x[:] = f @ x
    p[:, :] = f @ p @ f.T
    g11, g12, g22 = dt ** 4 / 4 * q, dt ** 3 / 2 * q, dt ** 2 * q
    for a, b in ((0, 2), (1, 3)):
        p[a, a] += g11
        p[a, b] += g12
        p[b, a] += g12
        p[b, b] += g22


@nb.njit(cache=True)
def _kf_correct(x, p, zx, zy, r):
    """A position measurement ``(zx, zy)`` of variance ``r``: ``x`` and ``p`` in place."""
    s11, s12, s22 = p[0, 0] + r, p[0, 1], p[1, 1] + r
    det = s11 * s22 - s12 * s12
    i11, i12, i22 = s22 / det, -s12 / det, s11 / det
    k = np.empty((4, 2))
    for i in range(4):
        k[i, 0] = p[i, 0] * i11 + p[i, 1] * i12
        k[i, 1] = p[i, 0] * i12 + p[i, 1] * i22
    ex, ey = zx - x[0], zy - x[1]
    for i in range(4):
        x[i] += k[i, 0] * ex + k[i, 1] * ey
    ph = p[:2, :].copy()
    for i in range(4):
        for j in range(4):
            p[i, j] -= k[i, 0] * ph[0, j] + k[i, 1] * ph[1, j]


def cluster_returns(points: np.ndarray, gap_m: float, ranges_m: np.ndarray | None = None,
                    notch_m: float = 0.05) -> list[np.ndarray]:
    """Split returns ``(m, 2)``, in beam order, into clusters of consecutive returns less than
    ``gap_m`` apart: a list of index arrays into ``points``. With their ``ranges_m`` a cluster
    is split again at each notch, a return farther than those on both sides of it by more than
    ``notch_m``: two round objects side by side (two people, two cylinders passing each
    other) meet there, where a wall's ranges have no such notch."""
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
        # the nearest return before and after each one: a notch stands above both by notch_m
        before = np.minimum.accumulate(r)
        after = np.minimum.accumulate(r[::-1])[::-1]
        peak = np.flatnonzero((r[1:-1] >= r[:-2]) & (r[1:-1] >= r[2:])
                              & (r[1:-1] - before[:-2] > notch_m) & (r[1:-1] - after[2:] > notch_m)) + 1
        if not len(peak):
            out.append(idx)
            continue
        # one cut per notch (a flat-topped notch is several equal peaks in a row)
        cuts = peak[np.concatenate([[True], np.diff(peak) > 1])]
        out.extend(part for part in np.split(idx, cuts) if len(part))
    return out


@nb.njit(cache=True)
def _fit_centre(px, py, ox, oy, radius_m, iterations):
    """The centre ``(x, y)`` of a circle of ``radius_m`` through the returns ``(px, py)`` seen
    from ``(ox, oy)``: least squares on ``|p - c| - r`` (Gauss-Newton on the 2 x 2 normal
    equations, from the nearest return pushed back one radius along its ray). For a round
    object seen from the side its returns are an arc, and the nearest return alone would
    shift the centre as the view turns."""
    k = 0
    best = math.inf
    for i in range(px.shape[0]):
        d = math.hypot(px[i] - ox, py[i] - oy)
        if d < best:
            best, k = d, i
    rx, ry = px[k] - ox, py[k] - oy
    norm = max(math.hypot(rx, ry), 1e-9)
    cx0, cy0 = px[k] + rx / norm * radius_m, py[k] + ry / norm * radius_m
    if px.shape[0] < 3:
        return cx0, cy0
    cx, cy = cx0, cy0
    for _ in range(iterations):
        a11 = a12 = a22 = b1 = b2 = 0.0
        for i in range(px.shape[0]):
            dx, dy = cx - px[i], cy - py[i]
            dist = max(math.hypot(dx, dy), 1e-9)
            jx, jy = dx / dist, dy / dist
            res = dist - radius_m
            a11 += jx * jx
            a12 += jx * jy
            a22 += jy * jy
            b1 -= jx * res
            b2 -= jy * res
        det = a11 * a22 - a12 * a12
        if abs(det) < 1e-12:
            break
        cx += (a22 * b1 - a12 * b2) / det
        cy += (a11 * b2 - a12 * b1) / det
    # the centre lies behind the returns, never in front of them (a flat cluster can pull it there)
    if (cx - px[k]) * rx + (cy - py[k]) * ry <= 0.0:
        return cx0, cy0
    return cx, cy


def _centre(points: np.ndarray, origin: np.ndarray, radius_m: float) -> np.ndarray:
    """:func:`_fit_centre` for returns ``(m, 2)``: ``(2,)``."""
    return np.array(_fit_centre(np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
                                float(origin[0]), float(origin[1]), float(radius_m), 3))


class MoverTracker:
    """Tracks from scans (see the module's description). ``update`` each scan, in time order."""

    #: errors against the truth kept (a simulator's check), the latest
    KEEP = 100_000

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.tracks: list[Track] = []
        self.born = 0
        self.time_s = -math.inf
        #: the time each update took (s), the latest
        self.update_times_s: deque[float] = deque(maxlen=self.KEEP)

    def reset(self) -> None:
        self.tracks = []
        self.born = 0
        self.time_s = -math.inf

    # --- the filter ------------------------------------------------------------------------
    def _predict(self, tr: Track, t_s: float) -> None:
        dt = t_s - tr.time_s
        if dt <= 0:
            return
        _kf_predict(tr.x, tr.p, dt, self.cfg.accel_std_mps2 ** 2)
        tr.time_s = t_s

    def _correct(self, tr: Track, z: np.ndarray) -> None:
        _kf_correct(tr.x, tr.p, float(z[0]), float(z[1]), self.cfg.measurement_std_m ** 2)

    # --- a scan ----------------------------------------------------------------------------
    def update(self, scan, static_map=None) -> np.ndarray:
        """Fold ``scan`` (a :class:`~ddmpc.perception.Scan` at the pose the robot believes) in;
        ``static_map``: the robot's :class:`~ddmpc.perception.LogOddsMap`, whose firmly occupied
        cells are structure. Returns a bool mask ``(beams,)``: the beams of movers and of tracks
        not yet judged, to keep out of the static map."""
        import time

        t0 = time.perf_counter()
        cfg = self.cfg
        t_s = float(scan.time_s)
        keep_out = np.zeros(len(scan.ranges_m), dtype=bool)
        beams = np.flatnonzero(np.isfinite(scan.ranges_m) & (scan.ranges_m <= cfg.max_range_m))
        for tr in self.tracks:
            self._predict(tr, t_s)
        self.time_s = t_s
        if len(beams):
            a = scan.angles_rad[beams] + scan.pose[2]
            o = scan.origin()
            r = scan.ranges_m[beams]
            pts = np.column_stack([o[0] + r * np.cos(a), o[1] + r * np.sin(a)])
            firm = static_map.firmly_occupied(pts) if static_map is not None else np.zeros(len(pts), dtype=bool)
            candidates = []           # (centre (2,), radius, beam indices)
            for idx in cluster_returns(pts, cfg.cluster_gap_m, r):
                if len(idx) < cfg.min_points:
                    continue
                c = pts[idx]
                width = float(np.hypot(*(c[-1] - c[0])))
                if width > cfg.max_object_m or np.count_nonzero(firm[idx]) * 2 > len(idx):
                    continue              # structure: a wall, or what the map has long held
                radius = float(np.clip(0.5 * width, 0.05, 0.5 * cfg.max_object_m))
                # to match with: the nearest return pushed back a radius (the fit comes once matched)
                near = c[np.argmin(r[idx])]
                ray = near - o
                candidates.append((near + ray / max(float(np.hypot(*ray)), 1e-9) * radius, radius, beams[idx], c))
            # the nearest clusters first, at most max_tracks of them
            candidates.sort(key=lambda c: float(np.hypot(*(c[0] - o))))
            candidates = candidates[: cfg.max_tracks]
            self._associate(candidates, t_s, keep_out, o)
        # a track unseen too long is dropped, and of two on one object the younger
        self.tracks = [tr for tr in self.tracks if t_s - tr.last_seen_s <= cfg.max_unseen_s]
        self._merge()
        self.update_times_s.append(time.perf_counter() - t0)
        return keep_out

    def _associate(self, candidates, t_s: float, keep_out: np.ndarray, origin: np.ndarray) -> None:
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
        for ti, ci in zip(ti_all[order].tolist(), ci_all[order].tolist()):   # greedy, nearest first: deterministic
            if ti in used_t or ci in used_c:
                continue
            used_t.add(ti)
            used_c.add(ci)
            tr = self.tracks[ti]
            _, radius, idx, pts = candidates[ci]
            # the widest view so far: a part-hidden object only looks narrower than it is; the
            # centre is then the one of a circle of that radius through the returns
            tr.radius_m = max(tr.radius_m, radius)
            self._correct(tr, _centre(pts, origin, tr.radius_m))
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
            # a piece of a tracked object (another one hides its middle): the object's, not a new track
            inside = np.flatnonzero(dist[:, ci] < radii) if len(radii) else ()
            owner = self.tracks[int(inside[0])] if len(inside) else None
            if owner is not None:
                if owner.moving or not owner.confirmed:
                    keep_out[idx] = True
                continue
            if len(self.tracks) >= cfg.max_tracks:
                continue
            # a new track: at rest as far as anyone knows, with a velocity as uncertain as a mover's
            p = np.diag([cfg.measurement_std_m ** 2] * 2 + [2.0 ** 2] * 2)
            centre = _centre(candidates[ci][3], origin, radius)
            self.tracks.append(Track(self.born, np.array([centre[0], centre[1], 0.0, 0.0]), p, t_s, radius,
                                     last_seen_s=t_s))
            self.born += 1
            keep_out[idx] = True

    def _merge(self) -> None:
        """Drop each track whose centre lies inside an older track's circle: one object seen in
        two pieces (another object hiding its middle) must not become two smaller ones."""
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

    # --- what the MPC avoids ---------------------------------------------------------------
    def obstacles(self, t_s: float | None = None) -> np.ndarray:
        """The movers and the tracks not yet judged, as moving circles ``(k, 6)``
        ``[x_m, y_m, radius_m, vx_mps, vy_mps, growth_mps]`` at ``t_s`` (default: the last scan's
        time): the radius grown by the position's uncertainty, ``growth_mps`` the margin's growth
        with time ahead (the velocity's uncertainty). A track not yet judged is at rest."""
        t_s = self.time_s if t_s is None else t_s
        sig = self.cfg.uncertainty_sigmas
        rows = []
        for tr in self.tracks:
            if tr.confirmed and not tr.moving:
                continue                  # static: the map holds it
            dt = max(0.0, t_s - tr.time_s)
            v = tr.x[2:] if tr.moving else np.zeros(2)
            pos = tr.x[:2] + v * dt
            pos_sd = math.sqrt(max(tr.p[0, 0], tr.p[1, 1]))
            vel_sd = math.sqrt(max(tr.p[2, 2], tr.p[3, 3])) if tr.moving else 0.0
            margin = self.cfg.mover_margin_m if tr.moving else 0.0
            rows.append([pos[0], pos[1], tr.radius_m + sig * pos_sd + margin, v[0], v[1], min(sig * vel_sd, 1.0)])
        return np.array(rows, dtype=float).reshape(-1, 6)

    def movers(self) -> list[Track]:
        """The confirmed tracks judged to move."""
        return [tr for tr in self.tracks if tr.confirmed and tr.moving]
