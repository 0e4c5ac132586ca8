import math

import numpy as np
import pytest

from ddmpc.perception import LASER_PRESETS, LaserConfig, LaserWorld, cast_scan, laser_from_options
from ddmpc.planning import from_ascii

EXACT = LaserConfig("test", 2 * math.pi, 360, 0.05, 20.0, 5.0)


def _beam(scan, angle_rad):
    return scan.ranges_m[int(np.argmin(np.abs(np.angle(np.exp(1j * (scan.angles_rad - angle_rad))))))]


def test_a_cylinder_returns_its_analytic_range_on_every_beam_that_meets_it():
    world = LaserWorld(np.array([[3.0, 1.0, 0.5]]))
    scan = cast_scan(world, [0.0, 0.0, 0.3], EXACT)
    bearing = math.atan2(1.0, 3.0) - 0.3
    d = math.hypot(3.0, 1.0)
    hit = 0
    for a, r in zip(scan.angles_rad, scan.ranges_m):
        off = abs(math.remainder(a - bearing, 2 * math.pi))
        if d * math.sin(off) < 0.5 - 1e-6 and off < math.pi / 2:
            expected = d * math.cos(off) - math.sqrt(0.25 - (d * math.sin(off)) ** 2)
            assert r == pytest.approx(expected, abs=1e-9)
            hit += 1
        elif d * math.sin(off) > 0.5 + 1e-6 or off > math.pi / 2:
            assert r == math.inf
    assert hit >= 15     # 2 asin(0.5 / 3.16) = 18 degrees of the 360 beams


def _brute_force_ranges(circles, origin, angles_rad, range_max_m):
    """Every beam against every circle, by the quadratic: the reference for the compiled cast."""
    d = np.column_stack([np.cos(angles_rad), np.sin(angles_rad)])
    cx, cy = circles[:, 0] - origin[0], circles[:, 1] - origin[1]
    b = d[:, :1] * cx + d[:, 1:] * cy
    disc = b ** 2 - (cx ** 2 + cy ** 2 - circles[:, 2] ** 2)
    t = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    t = np.where(t >= 0, t, np.inf).min(axis=1)
    return np.where(t <= range_max_m, t, np.inf)


@pytest.mark.parametrize("preset", ["jackal", "burger"])
def test_every_circle_in_the_field_of_view_is_seen_at_any_heading(preset):
    # A partial field of view (the Jackal's 270 degrees) must find circles at every bearing,
    # including those whose bearing from the first beam wraps past a full turn.
    laser = LaserConfig(preset, LASER_PRESETS[preset].fov_rad, LASER_PRESETS[preset].beams, 0.0,
                        LASER_PRESETS[preset].range_max_m, 5.0, mount_m=LASER_PRESETS[preset].mount_m)
    rng = np.random.default_rng(3)
    circles = np.column_stack([rng.uniform(-3, 3, 40), rng.uniform(-3, 3, 40), rng.uniform(0.05, 0.3, 40)])
    world = LaserWorld(circles)
    checked = 0
    for heading in np.linspace(-math.pi, math.pi, 37):
        pose = np.array([0.0, 0.0, heading])
        scan = cast_scan(world, pose, laser)
        origin = scan.origin()
        if np.any(np.hypot(circles[:, 0] - origin[0], circles[:, 1] - origin[1]) <= circles[:, 2]):
            continue
        expected = _brute_force_ranges(circles, origin, scan.angles_rad + heading, laser.range_max_m)
        np.testing.assert_allclose(scan.ranges_m, expected, atol=1e-9)
        checked += 1
    assert checked >= 30


def test_a_wall_of_cells_and_the_border_give_their_analytic_ranges():
    grid = from_ascii("\n".join(["#........."] * 5), 1.0)     # wall cells at x in [0, 1]
    world = LaserWorld.from_grid(grid)
    scan = cast_scan(world, [4.0, 2.5, 0.0], EXACT)
    assert _beam(scan, math.pi) == pytest.approx(3.0, abs=1e-9)          # the wall's face at x = 1
    assert _beam(scan, 0.0) == pytest.approx(6.0, abs=1e-9)              # the border at x = 10
    assert _beam(scan, math.pi / 2) == pytest.approx(2.5, abs=1e-9)      # the border at y = 5
    a = math.radians(135.0)                                              # up-left: the border first
    assert _beam(scan, a) == pytest.approx(2.5 / math.sin(a), abs=1e-9)
    a = math.radians(200.0)                                              # down-left: the wall at x = 1
    assert _beam(scan, a) == pytest.approx(3.0 / -math.cos(a), abs=1e-9)


def test_nothing_within_range_is_no_return_and_the_field_of_view_is_respected():
    world = LaserWorld(np.array([[5.0, 0.0, 0.5], [-2.0, 0.0, 0.5]]))
    jackal = LASER_PRESETS["jackal"]
    scan = cast_scan(world, [0.0, 0.0, 0.0], jackal)
    assert scan.angles_rad[0] == pytest.approx(-math.radians(135)) and scan.angles_rad[-1] == pytest.approx(math.radians(135))
    assert _beam(scan, 0.0) == pytest.approx(5.0 - 0.5 - jackal.mount_m[0], abs=1e-3)   # the beam nearest ahead
    assert np.all(np.isinf(scan.ranges_m[np.abs(scan.angles_rad) > math.radians(60)]))   # the one behind is unseen
    short = laser_from_options("jackal", range_m=3.0)
    assert np.all(np.isinf(cast_scan(world, [0.0, 0.0, 0.0], short).ranges_m))          # beyond 3 m: nothing


def test_noise_and_dropouts_are_seeded():
    world = LaserWorld(np.array([[3.0, 0.0, 0.5]]))
    laser = LaserConfig("n", 2 * math.pi, 360, 0.05, 20.0, 5.0, noise_std_m=0.02, dropout=0.1)
    a = cast_scan(world, [0.0, 0.0, 0.0], laser, rng=np.random.default_rng(3))
    b = cast_scan(world, [0.0, 0.0, 0.0], laser, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a.ranges_m, b.ranges_m)
    assert 0.05 < np.mean(np.isnan(a.ranges_m)) < 0.15
    exact = cast_scan(world, [0.0, 0.0, 0.0], laser)
    ok = np.isfinite(exact.ranges_m) & np.isfinite(a.ranges_m)
    assert 0.01 < np.std(a.ranges_m[ok] - exact.ranges_m[ok]) < 0.04


@pytest.mark.parametrize("kwargs, field", [({"beams": 1}, "laser.beams"), ({"beams": 10**7}, "laser.beams"),
                                           ({"range_m": 0.05}, "laser.range_max_m"), ({"fov_deg": 400}, "laser.fov"),
                                           ({"rate_hz": 0.0}, "laser.rate_hz"), ({"range_m": float("nan")}, "laser.range_max_m")])
def test_laser_options_are_bounded_and_named(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        laser_from_options("jackal", **kwargs)
