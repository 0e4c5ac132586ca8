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

Each scan is one compiled pass (numba) over arrays that hold the tracks: clustering, the
candidates, prediction, association, births and pruning, so that its cost is not a few hundred
small numpy and numba calls per scan; :attr:`MoverTracker.tracks` reads them as :class:`Track`
objects.
"""

from __future__ import annotations

import math
import time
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
    #: 8 m/s^2: DynaBARN's cylinders follow straight keyframe segments and change velocity by
    #: 1-3 m/s at a keyframe, in an instant; at 4 the filter took several scans to follow a
    #: turn. DynaBARN hard (fixed 10 ms latency): 1/10 at 4, 2, 4, 3, 3 at 6, 8, 12, 16
    accel_std_mps2: float = 8.0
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


@nb.njit(cache=True)
def _split_at_notches(r, s, e, notch_m, starts, ends, k, after):
    """Append the cluster of returns ``[s, e)`` to ``starts``/``ends`` from slot ``k``, split at
    each notch of its ranges ``r`` (see :func:`cluster_returns`); returns the next free slot.
    ``after``: scratch of at least ``e - s`` floats."""
    n = e - s
    if n < 5:
        starts[k], ends[k] = s, e
        return k + 1
    # the nearest return at or after each one (np.minimum.accumulate reversed: a nan stays)
    acc = r[e - 1]
    for j in range(n - 1, -1, -1):
        v = r[s + j]
        if acc == acc and not acc <= v:
            acc = v
        after[j] = acc
    # and at or before: a notch stands above both sides by notch_m; one cut per notch (a
    # flat-topped notch is several equal peaks in a row: the first of them cuts)
    before = r[s]
    last_peak = -2
    first = s
    for j in range(1, n - 1):
        v = r[s + j - 1]
        if before == before and not before <= v:
            before = v
        x = r[s + j]
        if (x >= r[s + j - 1] and x >= r[s + j + 1] and x - before > notch_m and x - after[j + 1] > notch_m):
            if j - last_peak > 1:
                starts[k], ends[k] = first, s + j
                k += 1
                first = s + j
            last_peak = j
    starts[k], ends[k] = first, e
    return k + 1


@nb.njit(cache=True)
def _cluster_bounds(px, py, r, gap_m, notch_m, notches):
    """Clusters of the returns ``(px, py)`` (m, in beam order) as index bounds ``[start, end)``
    ``(k,)``, ``(k,)``: runs of returns less than ``gap_m`` apart, with ``notches`` each split
    again at the notches of its ranges ``r`` (m) deeper than ``notch_m``. Compiled: a scan's
    few hundred returns in one pass, with no array per cluster."""
    m = px.shape[0]
    starts = np.empty(m, np.int64)
    ends = np.empty(m, np.int64)
    after = np.empty(m)
    k = 0
    s = 0
    for i in range(1, m + 1):
        if i == m or math.hypot(px[i] - px[i - 1], py[i] - py[i - 1]) > gap_m:
            if notches:
                k = _split_at_notches(r, s, i, notch_m, starts, ends, k, after)
            else:
                starts[k], ends[k] = s, i
                k += 1
            s = i
    return starts[:k], ends[:k]


def cluster_returns(points: np.ndarray, gap_m: float, ranges_m: np.ndarray | None = None,
                    notch_m: float = 0.05) -> list[np.ndarray]:
    """Split returns ``(m, 2)``, in beam order, into clusters of consecutive returns less than
    ``gap_m`` apart: a list of index arrays into ``points``. With their ``ranges_m`` a cluster
    is split again at each notch, a return farther than those on both sides of it by more than
    ``notch_m``: two round objects side by side (two people, two cylinders passing each
    other) meet there, where a wall's ranges have no such notch."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(points):
        return []
    px, py = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
    r = px if ranges_m is None else np.ascontiguousarray(ranges_m, dtype=float)
    starts, ends = _cluster_bounds(px, py, r, float(gap_m), float(notch_m), ranges_m is not None)
    return [np.arange(s, e) for s, e in zip(starts.tolist(), ends.tolist())]


@nb.njit(cache=True)
def _candidates(px, py, r, firm, ox, oy, starts, ends, min_points, max_object_m, max_radius_m, max_tracks):
    """The clusters ``[starts, ends)`` that may be an object, nearest first, at most
    ``max_tracks``: ``(cx, cy, radius, start, end)`` each ``(k,)``. Not an object: fewer than
    ``min_points`` returns, wider than ``max_object_m`` end to end (a wall), or mostly on
    ``firm`` cells (what the map has long held). The radius is half the width, clipped to
    [0.05, ``max_radius_m``] m; the centre (to match with: the fit comes once matched) is the
    nearest return pushed back one radius along its ray from the laser at ``(ox, oy)``."""
    k = starts.shape[0]
    cx, cy, rad = np.empty(k), np.empty(k), np.empty(k)
    cs, ce = np.empty(k, np.int64), np.empty(k, np.int64)
    key = np.empty(k)
    m = 0
    for c in range(k):
        s, e = starts[c], ends[c]
        if e - s < min_points:
            continue
        width = math.hypot(px[e - 1] - px[s], py[e - 1] - py[s])
        n_firm = 0
        for i in range(s, e):
            n_firm += firm[i]
        if width > max_object_m or n_firm * 2 > e - s:
            continue
        radius = min(max(0.5 * width, 0.05), max_radius_m)
        near = s
        for i in range(s + 1, e):
            if r[i] < r[near]:
                near = i
        rx, ry = px[near] - ox, py[near] - oy
        norm = max(math.hypot(rx, ry), 1e-9)
        cx[m], cy[m] = px[near] + rx / norm * radius, py[near] + ry / norm * radius
        rad[m], cs[m], ce[m] = radius, s, e
        key[m] = math.hypot(cx[m] - ox, cy[m] - oy)
        m += 1
    # the nearest first (stable: of two as near, the first in beam order)
    order = np.argsort(key[:m], kind="mergesort")[:max_tracks]
    return cx[order], cy[order], rad[order], cs[order], ce[order]


@nb.njit(cache=True)
def _associate(px, py, beams, keep_out, ox, oy, t_s, cx, cy, crad, cs, ce, tx, tp, ttime, trad, thits, tseen,
               tmov, tconf, tid, n, born, gate_m, r_meas, confirm_hits, moving_mps, still_mps, piece_margin_m,
               max_tracks):
    """Match the candidates (:func:`_candidates`) to the ``n`` tracks, greedily, nearest pair
    first, each within its gate; correct the matched, start a track on each unmatched
    candidate that is not a piece of a track, and mark in ``keep_out`` the beams of movers and
    of tracks not yet judged. The tracks are the arrays ``tx`` ... ``tid`` (see
    :class:`MoverTracker`), changed in place; returns the new ``(n, born)``."""
    m = cx.shape[0]
    if m == 0:
        return n, born
    dist = np.empty((n, m))
    pairs_t = np.empty(n * m, np.int64)
    pairs_c = np.empty(n * m, np.int64)
    pairs_d = np.empty(n * m)
    k = 0
    # the pairs within the gate in row-major order (track, then candidate), so that a stable sort
    # on the distance breaks ties by track, then candidate: deterministic
    for i in range(n):
        gate = gate_m + 2.0 * math.sqrt(max(tp[i, 0, 0], tp[i, 1, 1]))
        for j in range(m):
            dist[i, j] = math.hypot(tx[i, 0] - cx[j], tx[i, 1] - cy[j])
            if dist[i, j] < gate:
                pairs_t[k], pairs_c[k], pairs_d[k] = i, j, dist[i, j]
                k += 1
    order = np.argsort(pairs_d[:k], kind="mergesort")
    used_t = np.zeros(n, np.bool_)
    used_c = np.zeros(m, np.bool_)
    for q in order:
        ti, ci = pairs_t[q], pairs_c[q]
        if used_t[ti] or used_c[ci]:
            continue
        used_t[ti] = used_c[ci] = True
        s, e = cs[ci], ce[ci]
        # the widest view so far: a part-hidden object only looks narrower than it is; the
        # centre is then the one of a circle of that radius through the returns
        trad[ti] = max(trad[ti], crad[ci])
        zx, zy = _fit_centre(px[s:e], py[s:e], ox, oy, trad[ti], 3)
        _kf_correct(tx[ti], tp[ti], zx, zy, r_meas)
        thits[ti] += 1
        tseen[ti] = t_s
        if thits[ti] >= confirm_hits:
            tconf[ti] = True
            # (CPython's math.hypot and libm's may differ in the last bit: only a speed within
            # an ulp of a threshold could be judged otherwise than by Track.speed_mps)
            speed = math.hypot(tx[ti, 2], tx[ti, 3])
            tmov[ti] = speed > moving_mps or (tmov[ti] and speed > still_mps)
        if tmov[ti] or not tconf[ti]:
            keep_out[beams[s:e]] = True
    n_old = n                       # a piece is judged against the tracks that were predicted
    for ci in range(m):
        if used_c[ci]:
            continue
        s, e = cs[ci], ce[ci]
        # a piece of a tracked object (another one hides its middle): the object's, not a new track
        owner = -1
        for i in range(n_old):
            if dist[i, ci] < trad[i] + piece_margin_m:
                owner = i
                break
        if owner >= 0:
            if tmov[owner] or not tconf[owner]:
                keep_out[beams[s:e]] = True
            continue
        if n >= max_tracks:
            continue
        # a new track: at rest as far as anyone knows, with a velocity as uncertain as a mover's
        zx, zy = _fit_centre(px[s:e], py[s:e], ox, oy, crad[ci], 3)
        tx[n, 0], tx[n, 1], tx[n, 2], tx[n, 3] = zx, zy, 0.0, 0.0
        tp[n] = 0.0
        tp[n, 0, 0] = tp[n, 1, 1] = r_meas
        tp[n, 2, 2] = tp[n, 3, 3] = 2.0 ** 2
        ttime[n], trad[n], thits[n], tseen[n], tmov[n], tconf[n], tid[n] = t_s, crad[ci], 1, t_s, False, False, born
        born += 1
        n += 1
        keep_out[beams[s:e]] = True
    return n, born


@nb.njit(cache=True)
def _prune(t_s, max_unseen_s, tx, tp, ttime, trad, thits, tseen, tmov, tconf, tid, n):
    """Drop the tracks unseen for more than ``max_unseen_s`` (s), then each track whose centre
    lies within the larger of the two radii of a kept track with more hits (of as many, a lower
    id: older): one object seen in two pieces (another object hiding its middle) must not become
    two smaller ones. The arrays are compacted in place, the survivors in id order when any
    were compared; returns their number."""
    keep = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        if t_s - tseen[i] <= max_unseen_s:
            keep[k] = i
            k += 1
    keep = keep[:k]
    if k >= 2:
        # most hits first, of as many the lowest id (two stable sorts: id, then hits)
        by_id = keep[np.argsort(tid[keep], kind="mergesort")]
        order = by_id[np.argsort(-thits[by_id], kind="mergesort")]
        kept = np.zeros(k, np.bool_)
        for a in range(k):
            i = order[a]
            inside = False
            for b in range(a):
                j = order[b]
                if kept[b] and math.hypot(tx[i, 0] - tx[j, 0], tx[i, 1] - tx[j, 1]) < max(trad[i], trad[j]):
                    inside = True
                    break
            kept[a] = not inside
        keep = order[kept]
        keep = keep[np.argsort(tid[keep], kind="mergesort")]
        k = keep.shape[0]
    elif k == n:
        return n
    tx[:k] = tx[keep]
    tp[:k] = tp[keep]
    ttime[:k] = ttime[keep]
    trad[:k] = trad[keep]
    thits[:k] = thits[keep]
    tseen[:k] = tseen[keep]
    tmov[:k] = tmov[keep]
    tconf[:k] = tconf[keep]
    tid[:k] = tid[keep]
    return k


@nb.njit(cache=True)
def _returns(ranges_m, angles_rad, yaw_rad, max_range_m):
    """The beams with a return within ``max_range_m``: their indexes, ranges (m) and bearings
    in the world (rad, the laser's angles plus the robot's heading), and an empty keep-out mask
    ``(beams,)``: one call for what would be a dozen numpy ones."""
    n = ranges_m.shape[0]
    beams = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if np.isfinite(ranges_m[i]) and ranges_m[i] <= max_range_m:
            beams[m] = i
            m += 1
    beams = beams[:m]
    bearing = np.empty(m)
    for k in range(m):
        bearing[k] = angles_rad[beams[k]] + yaw_rad
    return beams, ranges_m[beams], bearing, np.zeros(n, np.bool_)


@nb.njit(cache=True)
def _points(r, cos_a, sin_a, ox, oy):
    """The returns in the world ``(m, 2)`` (m) from their ranges ``r`` and bearings' cosines
    and sines, seen from the laser at ``(ox, oy)``."""
    pts = np.empty((r.shape[0], 2))
    for i in range(r.shape[0]):
        pts[i, 0] = ox + r[i] * cos_a[i]
        pts[i, 1] = oy + r[i] * sin_a[i]
    return pts


@nb.njit(cache=True)
def _scan_step(pts, r, beams, firm, keep_out, ox, oy, t_s, tx, tp, ttime, trad, thits, tseen, tmov, tconf, tid,
               n, born, q, gap_m, min_points, max_object_m, max_radius_m, max_tracks, gate_m, r_meas, confirm_hits,
               moving_mps, still_mps, piece_margin_m, max_unseen_s):
    """One scan, compiled end to end (a scan's tens of clusters and tracks would otherwise be
    hundreds of small numpy and numba calls): the ``n`` tracks predicted to ``t_s``, the
    returns ``pts`` ``(m, 2)`` (m, ranges ``r``, beam indexes ``beams``, on ``firm`` map cells
    or not) clustered, associated (:func:`_associate`) and the tracks pruned (:func:`_prune`).
    Returns the new ``(n, born)``."""
    px, py = pts[:, 0], pts[:, 1]
    for i in range(n):
        dt = t_s - ttime[i]
        if dt > 0:
            _kf_predict(tx[i], tp[i], dt, q)
            ttime[i] = t_s
    if px.shape[0]:
        starts, ends = _cluster_bounds(px, py, r, gap_m, 0.05, True)
        cx, cy, crad, cs, ce = _candidates(px, py, r, firm, ox, oy, starts, ends, min_points, max_object_m,
                                           max_radius_m, max_tracks)
        n, born = _associate(px, py, beams, keep_out, ox, oy, t_s, cx, cy, crad, cs, ce, tx, tp, ttime, trad, thits,
                             tseen, tmov, tconf, tid, n, born, gate_m, r_meas, confirm_hits, moving_mps, still_mps,
                             piece_margin_m, max_tracks)
    n = _prune(t_s, max_unseen_s, tx, tp, ttime, trad, thits, tseen, tmov, tconf, tid, n)
    return n, born


@nb.njit(cache=True)
def _moving_circles(t_s, tx, tp, ttime, trad, tmov, tconf, n, sigmas, mover_margin_m):
    """:meth:`MoverTracker.obstacles` of the ``n`` tracks (the arrays of :class:`MoverTracker`)
    at ``t_s`` (s): ``(k, 6)``, one row per mover or track not yet judged, in track order.
    Compiled: it is asked for at every scan, and a dozen small numpy calls cost more than this."""
    k = 0
    for i in range(n):
        if tmov[i] or not tconf[i]:
            k += 1
    out = np.empty((k, 6))
    j = 0
    for i in range(n):
        if tconf[i] and not tmov[i]:
            continue                  # static: the map holds it
        ahead = t_s - ttime[i]
        dt = ahead if ahead > 0.0 else 0.0
        vx, vy = (tx[i, 2], tx[i, 3]) if tmov[i] else (0.0, 0.0)   # a track not yet judged stands
        out[j, 0], out[j, 1] = tx[i, 0] + vx * dt, tx[i, 1] + vy * dt
        pos_sd = math.sqrt(max(tp[i, 0, 0], tp[i, 1, 1]))
        vel_sd = math.sqrt(max(tp[i, 2, 2], tp[i, 3, 3])) if tmov[i] else 0.0
        margin = mover_margin_m if tmov[i] else 0.0
        out[j, 2] = trad[i] + sigmas * pos_sd + margin
        out[j, 3], out[j, 4] = vx, vy
        out[j, 5] = min(sigmas * vel_sd, 1.0)
        j += 1
    return out


class MoverTracker:
    """Tracks from scans (see the module's description). ``update`` each scan, in time order.

    The tracks live in arrays, one row each, in id order (what one compiled pass per scan
    reads and writes): ``[:n]`` of the states ``(cap, 4)`` and covariances ``(cap, 4, 4)``,
    their times (s), radii (m), hits, last seen (s), judged moving, confirmed and ids, the
    capacity ``cap`` being ``max_tracks``. :attr:`tracks` reads them as :class:`Track` objects.
    """

    #: errors against the truth kept (a simulator's check), the latest
    KEEP = 100_000

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.born = 0
        self.time_s = -math.inf
        #: the time each update took (s), the latest
        self.update_times_s: deque[float] = deque(maxlen=self.KEEP)
        self._alloc(self.cfg.max_tracks)

    def _alloc(self, cap: int) -> None:
        self._n = 0
        self._x = np.zeros((cap, 4))
        self._p = np.zeros((cap, 4, 4))
        self._time = np.zeros(cap)
        self._radius = np.zeros(cap)
        self._hits = np.zeros(cap, dtype=np.int64)
        self._seen = np.zeros(cap)
        self._moving = np.zeros(cap, dtype=np.bool_)
        self._confirmed = np.zeros(cap, dtype=np.bool_)
        self._id = np.zeros(cap, dtype=np.int64)
        self._snapshot: list[Track] | None = None

    def reset(self) -> None:
        self._n = 0
        self._snapshot = None
        self.born = 0
        self.time_s = -math.inf

    @property
    def tracks(self) -> list[Track]:
        """The tracks, in id order, as :class:`Track` objects: copies as of the last update (the
        same list until the next one); assigning a list of them replaces the tracker's."""
        if self._snapshot is None:
            self._snapshot = self._tracks(np.arange(self._n))
        return self._snapshot

    @tracks.setter
    def tracks(self, tracks: list[Track]) -> None:
        self._alloc(max(self.cfg.max_tracks, len(tracks)))
        for i, tr in enumerate(tracks):
            self._x[i], self._p[i], self._time[i], self._radius[i] = tr.x, tr.p, tr.time_s, tr.radius_m
            self._hits[i], self._seen[i], self._moving[i], self._confirmed[i] = tr.hits, tr.last_seen_s, tr.moving, tr.confirmed
            self._id[i] = tr.id
        self._n = len(tracks)

    def _tracks(self, idx: np.ndarray) -> list[Track]:
        """The tracks at rows ``idx`` as :class:`Track` objects, copies (their ``x`` and ``p``
        rows of one copy each: a few list conversions rather than numpy calls per track)."""
        return [Track(i, x, p, t, r, h, s, mv, _confirmed=c) for i, x, p, t, r, h, s, mv, c in zip(
            self._id[idx].tolist(), self._x[idx], self._p[idx], self._time[idx].tolist(), self._radius[idx].tolist(),
            self._hits[idx].tolist(), self._seen[idx].tolist(), self._moving[idx].tolist(), self._confirmed[idx].tolist())]

    # --- a scan ----------------------------------------------------------------------------
    def update(self, scan, static_map=None) -> np.ndarray:
        """Fold ``scan`` (a :class:`~ddmpc.perception.Scan` at the pose the robot believes) in;
        ``static_map``: the robot's :class:`~ddmpc.perception.LogOddsMap`, whose firmly occupied
        cells are structure. Returns a bool mask ``(beams,)``: the beams of movers and of tracks
        not yet judged, to keep out of the static map."""
        t0 = time.perf_counter()
        cfg = self.cfg
        t_s = float(scan.time_s)
        o = scan.origin()
        beams, r, bearing, keep_out = _returns(np.asarray(scan.ranges_m, dtype=float),
                                               np.asarray(scan.angles_rad, dtype=float), float(scan.pose[2]),
                                               cfg.max_range_m)
        # (numpy's cos and sin, as the map's: a compiled libm's may differ in the last bit)
        pts = _points(r, np.cos(bearing), np.sin(bearing), float(o[0]), float(o[1]))
        if static_map is not None and len(beams):
            firm = static_map.firmly_occupied(pts)
        else:
            firm = np.zeros(len(beams), dtype=bool)
        self._n, self.born = _scan_step(
            pts, r, beams, firm, keep_out, float(o[0]), float(o[1]), t_s, self._x, self._p, self._time,
            self._radius, self._hits, self._seen, self._moving, self._confirmed, self._id, self._n, self.born,
            cfg.accel_std_mps2 ** 2, cfg.cluster_gap_m, cfg.min_points, cfg.max_object_m, 0.5 * cfg.max_object_m,
            cfg.max_tracks, cfg.gate_m, cfg.measurement_std_m ** 2, cfg.confirm_hits, cfg.moving_speed_mps,
            0.5 * cfg.moving_speed_mps, cfg.measurement_std_m * 3, cfg.max_unseen_s)
        self._snapshot = None
        self.time_s = t_s
        self.update_times_s.append(time.perf_counter() - t0)
        return keep_out

    # --- what the MPC avoids ---------------------------------------------------------------
    def obstacles(self, t_s: float | None = None) -> np.ndarray:
        """The movers and the tracks not yet judged, as moving circles ``(k, 6)``
        ``[x_m, y_m, radius_m, vx_mps, vy_mps, growth_mps]`` at ``t_s`` (default: the last scan's
        time): the radius grown by the position's uncertainty, ``growth_mps`` the margin's growth
        with time ahead (the velocity's uncertainty). A track not yet judged is at rest."""
        t_s = self.time_s if t_s is None else t_s
        return _moving_circles(float(t_s), self._x, self._p, self._time, self._radius, self._moving, self._confirmed,
                               self._n, self.cfg.uncertainty_sigmas, self.cfg.mover_margin_m)

    def movers(self) -> list[Track]:
        """The confirmed tracks judged to move."""
        if self._snapshot is not None:
            return [tr for tr in self._snapshot if tr.confirmed and tr.moving]
        n = self._n
        return self._tracks(np.flatnonzero(self._confirmed[:n] & self._moving[:n]))
