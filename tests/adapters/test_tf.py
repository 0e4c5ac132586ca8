"""The transform graph the controller takes its pose from (no ROS graph needed)."""

import math

import numpy as np
import pytest

pytest.importorskip("tf2_msgs.msg", reason="run ddmpc-ros2-interfaces (make test does)")

from ddmpc.adapters.ros2.tf import TransformGraph, transforms_msg  # noqa: E402

S = 1_000_000_000      # ns per second


def test_a_chain_is_composed():
    g = TransformGraph(timeout_s=0.5)
    g.update(transforms_msg([("map", "odom", (1.0, 2.0, math.pi / 2))], None), 0)
    g.update(transforms_msg([("odom", "base_link", (1.0, 0.0, 0.1))], None), 0)
    g.update(transforms_msg([("base_link", "laser", (0.2, 0.0, 0.0))], None), 0, static=True)
    pose, why = g.lookup("map", "base_link", 0)
    assert why == "" and np.allclose(pose, [1.0, 3.0, math.pi / 2 + 0.1])
    th = math.pi / 2 + 0.1
    pose, _ = g.lookup("map", "laser", 0)        # through the static edge too
    assert np.allclose(pose, [1.0 + 0.2 * math.cos(th), 3.0 + 0.2 * math.sin(th), th])
    pose, _ = g.lookup("base_link", "map", 0)    # and backwards: the inverse pose
    c, s = math.cos(th), math.sin(th)
    assert np.allclose(pose, [-(c * 1.0 + s * 3.0), -(-s * 1.0 + c * 3.0), -th])


def test_a_stale_edge_fails_the_lookup_a_static_one_never_does():
    g = TransformGraph(timeout_s=0.5)
    g.update(transforms_msg([("map", "odom", (0.0, 0.0, 0.0))], None), 0)
    g.update(transforms_msg([("odom", "base_link", (1.0, 0.0, 0.0))], None), int(0.9 * S))
    g.update(transforms_msg([("base_link", "laser", (0.2, 0.0, 0.0))], None), 0, static=True)
    assert g.lookup("odom", "laser", 1 * S)[0] is not None          # base_link fresh, laser static
    pose, why = g.lookup("map", "base_link", 1 * S)
    assert pose is None and "'map' -> 'odom' is stale" in why       # map -> odom is 1 s old
    g.update(transforms_msg([("map", "odom", (0.0, 0.0, 0.0))], None), 1 * S)
    assert g.lookup("map", "base_link", 1 * S)[0] is not None


def test_unconnected_frames_second_parents_and_bad_transforms_are_refused():
    g = TransformGraph()
    g.update(transforms_msg([("odom", "base_link", (1.0, 0.0, 0.0))], None), 0)
    pose, why = g.lookup("map", "base_link", 0)
    assert pose is None and "not connected" in why
    assert g.update(transforms_msg([("world", "base_link", (5.0, 0.0, 0.0))], None), 0) == 0   # a second parent
    bad = transforms_msg([("odom", "x", (math.nan, 0.0, 0.0)), ("", "y", (0.0, 0.0, 0.0)), ("z", "z", (0, 0, 0))], None)
    assert g.update(bad, 0) == 0
    zero = transforms_msg([("odom", "q", (0.0, 0.0, 0.0))], None)
    zero.transforms[0].transform.rotation.w = 0.0
    assert g.update(zero, 0) == 0
    assert np.allclose(g.lookup("odom", "base_link", 0)[0], [1.0, 0.0, 0.0])
