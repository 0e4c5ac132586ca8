"""Running a node as a program: init, spin, a clean shutdown, bad parameters as exit code 2.

rclpy's own signal handler shuts the context down on SIGINT before the program can act, so
a node could no longer publish its zero command ("publisher's context is invalid"). Here
rclpy installs no handler: SIGINT and SIGTERM (what ``ros2 launch`` and systemd send) set a
flag, the spin loop ends, the node's ``stop()`` publishes while the context still works,
and only then is the context shut down. Both signals end with exit code 0.
"""

from __future__ import annotations

import signal
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

__all__ = ["end_processes", "run_node"]

#: how often the spin loop looks at the stop flag (s): the longest a signal waits
_SPIN_PERIOD_S = 0.05
#: after a stop() that owes a goal's result: how long the executor runs on to send it, in
#: spins of _FLUSH_SPIN_S (a spin with nothing to do waits that long). A stop() that owes nothing
#: is not waited on: the second it cost every node's exit was most of a graph test's teardown
_FLUSH_S = 1.0
_FLUSH_SPIN_S = 0.02


def run_node(factory, program: str, argv=None) -> int:
    """Build the node with ``factory()``, spin it until SIGINT/SIGTERM or shutdown, then call
    its ``stop()`` (if any; it returns True when a goal's result is still to go out)
    before destroying it. A ``ValueError`` while building (a bad
    parameter) is one line on stderr and exit code 2; once it runs, an exception out of a
    callback goes to the node's ``_callback_failed`` (reported, the robot stopped) and the
    node goes on."""
    rclpy.init(args=argv if argv is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop_requested = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop_requested.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = executor = None
    code = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop_requested.is_set() and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=_SPIN_PERIOD_S)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:  # noqa: BLE001 - a running node is not ended by one bad callback
                report = getattr(node, "_callback_failed", None)
                if report is None:
                    raise
                try:
                    report("executor", exc)
                except Exception:  # noqa: BLE001 - the report must not be what ends the node
                    sys.stderr.write(f"{program}: {type(exc).__name__}: {exc}\n")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:      # a bad parameter, an unreadable map or bag path
        sys.stderr.write(f"{program}: error: {exc}\n")
        code = 2
    finally:
        if node is not None:
            stop = getattr(node, "stop", None)
            if stop is not None and rclpy.ok() and stop() and executor is not None:
                # a goal that stop() ended still owes its client a result: let it go out
                for _ in range(int(_FLUSH_S / _FLUSH_SPIN_S)):
                    executor.spin_once(timeout_sec=_FLUSH_SPIN_S)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def end_processes(procs, timeout_s: float = 10.0) -> list[int]:
    """End nodes started as subprocesses, each by its own handle: SIGINT (a node publishes its
    zero command and exits 0), then a kill for one not gone within ``timeout_s``. Every one is
    signalled before any is waited for (one after the other, a graph of three took three exits'
    time). Returns their exit statuses."""
    import subprocess
    import time

    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    codes = []
    for proc in procs:
        try:
            codes.append(proc.wait(timeout=max(0.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes.append(proc.wait(timeout=timeout_s))
    return codes
