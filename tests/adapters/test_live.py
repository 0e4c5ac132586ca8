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


def test_a_client_on_loopback_sees_the_run_live():
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "ddmpc", "run", "sine", "--duration", "6", "--foxglove",
                             str(port), "--realtime", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        seen = asyncio.run(_watch(port, 4.0))
    finally:
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, proc.stderr.read()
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
