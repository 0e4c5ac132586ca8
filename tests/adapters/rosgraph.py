"""A private ROS 2 graph for a live test: processes started on a domain of their own, loopback
only, each ended by its own handle, and the test's own probe node."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time

#: the domains the graph tests draw from; the in-process tests take theirs from
#: :func:`in_process_domain` (70-99)
DOMAINS = range(10, 70)
#: the in-process tests' domains: one per test file, per pytest-xdist worker
IN_PROCESS = {"test_one_stack": 0, "test_one_stack_task": 1, "test_hostile": 2, "test_nav2_bringup": 3, "test_nav2": 4}


def _worker() -> tuple[int, int]:
    """This pytest-xdist worker's index and the number of workers (0 and 1 outside xdist)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:]
    workers = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    return (int(worker) % workers if worker.isdigit() else 0), workers


def in_process_domain(name: str) -> int:
    """The domain of an in-process test's node (``name``: a key of :data:`IN_PROCESS`): its own
    on each worker, so that the same test file's nodes on two workers at once (same names,
    same topics) never meet."""
    index, _ = _worker()
    return 70 + (index % 6) * len(IN_PROCESS) + IN_PROCESS[name]


def private_domain(salt: int = 7) -> int:
    """A ROS domain for this test (in :data:`DOMAINS`): each pytest-xdist worker draws from its own
    share of them, so that two graphs running at once on two workers never share one; within
    the share the draw varies with the process and the time (another test session on the
    machine is unlikely to meet it)."""
    index, workers = _worker()
    share = len(DOMAINS) // workers
    return DOMAINS.start + index * share + (os.getpid() * salt + int(time.time() * 1000)) % share


def destroy_node(node) -> None:
    """``node.destroy_node()`` and, first, its waitables (action clients and servers), which
    rclpy's leaves to the garbage collector: freed after the node and its context, they can crash
    the process in a later test's collection."""
    for waitable in list(node.waitables):
        destroy = getattr(waitable, "destroy", None)
        if destroy is not None:
            destroy()
    node.destroy_node()


@contextlib.contextmanager
def ros_graph(tmp_path, monkeypatch, probe_factory, salt: int = 7):
    """Yields ``(start, probe)``: ``start(module, *"name:=value")`` runs ``python -m module`` with
    those parameters (its output logged under ``tmp_path``), ``probe`` is ``probe_factory(context)``;
    afterwards every process is ended by its own handle and the context shut down."""
    import rclpy

    from ddmpc.adapters.ros2.runtime import end_processes

    domain = private_domain(salt)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    procs = []

    def start(module: str, *ros_args: str):
        log = open(tmp_path / f"{module.rsplit('.', 1)[-1]}-{len(procs)}.log", "w")
        cmd = [sys.executable, "-m", module]
        if ros_args:
            cmd += ["--ros-args", *[a for kv in ros_args for a in ("-p", kv)]]
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy())
        procs.append((proc, log))
        return proc

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = probe_factory(context)
    try:
        yield start, probe
    finally:
        destroy_node(probe)
        rclpy.shutdown(context=context)
        end_processes([proc for proc, _ in procs])
        for _, log in procs:
            log.close()


def spin_until(probe, predicate, timeout_s: float, what: str) -> None:
    """Spin ``probe``'s executor (``probe.executor_``) until ``predicate()`` holds, at most
    ``timeout_s``; else fail naming ``what`` (a probe's method: ``spin_until = spin_until``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        probe.executor_.spin_once(timeout_sec=0.05)
        if predicate():
            return
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
