"""The live view: ``ddmpc run --foxglove`` serves a Foxglove WebSocket on loopback; a client
connects, is told the channels, subscribes and receives transforms and predicted paths while
the run goes on. The run is a process of its own, ended by its handle, with a time limit."""

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _watch(port: int, seconds: float) -> dict:
    """Connect (retrying while the server starts), subscribe to every channel advertised, and
    count the messages per topic."""
    deadline = time.monotonic() + 60
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    topics, counts, subs = {}, {}, {}
    async with ws:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:         # the run ended
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        topics[ch["id"]] = (ch["topic"], ch.get("schemaName", ""))
                        sub = len(subs) + 1
                        subs[sub] = ch["id"]
                        new.append({"id": sub, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 0x01:                      # message data: op, subscription id, time, payload
                sub = struct.unpack_from("<I", frame, 1)[0]
                topic = topics[subs[sub]][0]
                counts[topic] = counts.get(topic, 0) + 1
    return {"topics": {t for t, _ in topics.values()}, "schemas": dict(topics.values()), "counts": counts}


def _run_and_watch(args: list[str], watch_s: float) -> dict:
    """``ddmpc ARGS --foxglove PORT --realtime --quiet`` watched by a client for ``watch_s``; the
    process ended by its own handle, its exit status checked."""
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "ddmpc", *args, "--foxglove", str(port), "--realtime", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        seen = asyncio.run(_watch(port, watch_s))
    finally:
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, proc.stderr.read()
    return seen


def test_a_client_on_loopback_sees_the_run_live():
    seen = _run_and_watch(["run", "sine", "--duration", "6"], 4.0)
    assert {"/tf", "/ddmpc/predicted_path", "/ddmpc/reference_path", "/ddmpc/footprint", "/ddmpc/metrics"} <= seen["topics"]
    assert seen["schemas"]["/tf"] == "foxglove.FrameTransforms"
    assert seen["counts"].get("/tf", 0) >= 1 and seen["counts"].get("/ddmpc/predicted_path", 0) >= 1, seen["counts"]


@pytest.mark.parametrize("argv, expected", [
    (["--foxglove", "localhost:http"], "--foxglove: must be [HOST:]PORT"),
    (["--foxglove", "99999"], "--foxglove: the port must be in [0, 65535]"),
    (["--realtime"], "--realtime: needs --foxglove"),
])
def test_live_options_are_checked(argv, expected, capsys):
    from ddmpc.adapters.cli import main

    assert main(["run", "sine", "--duration", "1", "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err


def test_the_live_view_draws_the_movers_where_they_are_and_the_tracks(monkeypatch):
    """In navigation the view draws the true movers (from the observer's context) where they are
    at each step on ``/ddmpc/movers`` and the robot's latest tracks at each scan on
    ``/ddmpc/tracks`` (a cylinder each, an arrow for one that moves). The messages are caught
    as they are logged: Foxglove's message classes are replaced by plain records."""
    from types import SimpleNamespace

    import numpy as np

    import ddmpc.adapters.live as live
    from ddmpc.model import preset
    from ddmpc.navigation import SensingConfig, navigate
    from ddmpc.navigation.tasks import barn_config
    from ddmpc.planning import Movers, OccupancyGrid
    from ddmpc.sim import LatencyConfig

    for name in ("ArrowPrimitive", "Color", "CylinderPrimitive", "FrameTransform", "FrameTransforms", "Grid", "LaserScan",
                 "PackedElementField", "Pose", "PosesInFrame", "Quaternion", "SceneEntity", "SceneUpdate", "Vector2",
                 "Vector3"):
        monkeypatch.setattr(live, name, lambda **kw: SimpleNamespace(**kw))
    logged = []
    monkeypatch.setattr(live.foxglove, "log", lambda topic, msg, log_time=None: logged.append((topic, log_time, msg)))
    grid = OccupancyGrid(np.zeros((120, 40), dtype=bool), 0.1, np.array([-1.0, -2.0]))
    movers = Movers.constant_velocity([[4.0, 1.5, 0.0, -0.3, 0.3]])
    cfg = barn_config(sensing=SensingConfig(mode="lidar", tracking=True), latency=LatencyConfig("none"), time_limit_s=3.0)
    with live.LiveView("127.0.0.1:0", cfg.dt_s) as view:
        navigate(grid, [0, 0, 0], [9, 0], preset("jackal"), cfg, observer=view, movers=movers)
    drawn = [(ns * 1e-9, msg) for topic, ns, msg in logged if topic == "/ddmpc/movers"]
    tracks = [(ns * 1e-9, msg) for topic, ns, msg in logged if topic == "/ddmpc/tracks"]
    assert len(drawn) == sum(topic == "/tf" for topic, _, _ in logged) > 20      # one per step
    for t, msg in drawn:
        (entity,) = msg.entities
        (cyl,) = entity.cylinders
        assert entity.frame_id == "odom"
        np.testing.assert_allclose([cyl.pose.position.x, cyl.pose.position.y, cyl.size.x / 2], movers.circles_at(t)[0],
                                   atol=1e-3)
    assert tracks and all(len(m.entities) == 1 for _, m in tracks)
    assert any(m.entities[0].arrows for _, m in tracks)
    # the mover is tracked: a cylinder within 0.3 m of where it truly was then (the scan's step)
    near = [t for t, m in tracks for c in m.entities[0].cylinders
            if np.hypot(c.pose.position.x - movers.circles_at(t)[0, 0], c.pose.position.y - movers.circles_at(t)[0, 1]) < 0.3]
    assert len(near) > 3, len(near)


def test_a_client_sees_the_movers_and_the_tracks_of_a_navigation_live():
    """``ddmpc navigate --add-mover ... --sensing lidar --foxglove PORT``: the movers and the
    tracks are channels (foxglove.SceneUpdate) with messages during the run."""
    seen = _run_and_watch(["navigate", "--map", "examples/maps/rooms.txt", "--sensing", "lidar", "--add-mover",
                           "3.5,6.5,0,0.3,0.3", "--time-limit", "6", "--latency", "none"], 5.0)
    for topic in ("/ddmpc/movers", "/ddmpc/tracks"):
        assert seen["schemas"].get(topic) == "foxglove.SceneUpdate", seen["schemas"]
        assert seen["counts"].get(topic, 0) >= 1, seen["counts"]
