"""Ending a graph's processes (``ddmpc.adapters.ros2.runtime.end_processes``): every one is
signalled before any is waited for, and those that ignore the signal are killed at one deadline."""

import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")

from ddmpc.adapters.ros2.runtime import end_processes  # noqa: E402

# a node's shape: on SIGINT it notes the time, takes half a second to finish, notes the time again
_SLOW_EXIT = """
import signal, sys, time
out = sys.argv[1]
def stop(*_):
    with open(out, "a") as f:
        f.write(f"signal {time.monotonic()}\\n")
    time.sleep(0.5)
    with open(out, "a") as f:
        f.write(f"exit {time.monotonic()}\\n")
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print("ready", flush=True)
while True:
    time.sleep(0.05)
"""


def _start(code: str, *args: str):
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"       # its handler is installed
    return proc


def test_every_process_is_signalled_before_any_is_waited_for(tmp_path):
    logs = [tmp_path / f"{i}.log" for i in range(3)]
    procs = [_start(_SLOW_EXIT, str(log)) for log in logs]
    try:
        assert end_processes(procs, timeout_s=20.0) == [0, 0, 0]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.stdout.close()
    events = [dict(line.split() for line in log.read_text().splitlines()) for log in logs]
    # one after the other, the second would be signalled only after the first had exited
    assert max(float(e["signal"]) for e in events) < min(float(e["exit"]) for e in events), events


_STUBBORN = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"


def test_processes_that_ignore_the_signal_are_killed_at_one_deadline():
    """Two that ignore SIGINT are both killed once ``timeout_s`` has passed from the signals:
    the whole call takes one timeout, not one per process (a graph of hung nodes would hold a
    test for each)."""
    stubborn = [_start(_STUBBORN) for _ in range(2)]
    try:
        t0 = time.monotonic()
        assert end_processes(stubborn, timeout_s=2.0) == [-9, -9]
        assert time.monotonic() - t0 < 3.5              # one timeout (2 s) and the kills; two would be 4 s
    finally:
        for proc in stubborn:
            if proc.poll() is None:
                proc.kill()
            proc.stdout.close()
