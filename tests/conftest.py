import os
from pathlib import Path

import pytest
from hypothesis import settings

# Deterministic fuzzing: the same cases on every run and every machine (no example database).
settings.register_profile("ddmpc", derandomize=True, database=None)
settings.load_profile("ddmpc")

# Every ROS 2 participant a test makes, in this process or in one it starts, discovers on loopback
# only (the graph tests set it again for their own processes; the in-process nodes had not).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

_CANDIDATE = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "barn" / "barn_0-149.json"
#: the BARN worlds beside the project, or None where ../shared is absent (tests then skip)
BARN_FILE = _CANDIDATE if _CANDIDATE.exists() else None
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


#: the kind of every test in a file, set here in one place (``-m "not ros2"`` etc.; ``slow`` is
#: judged test by test in the files): what each file starts or runs
KINDS = {
    "ros2": ("adapters/test_nav2.py", "adapters/test_nav2_bringup.py", "adapters/test_ros2.py",
             "adapters/test_ros2_hostile.py", "adapters/test_ros2_movers.py"),
    "dask": ("evaluation/test_cluster.py",),
    "physics": ("sim/test_physics_world.py", "sim/test_mujoco_plant.py", "sim/test_physics_movers.py"),
    "fuzz": ("fuzz/test_fuzz_inputs.py", "fuzz/test_fuzz_navigate.py"),
}
#: kinds whose tests share one pytest-xdist worker, one test at a time (``make test`` runs
#: ``--dist loadgroup``): two Dask clusters at once on 2 cores starve each other's workers. The ROS 2
#: graphs run on both workers, each worker's graphs on domains of their own
#: (``tests/adapters/rosgraph.py``): one at a time, they were most of ``make test``'s time
ONE_AT_A_TIME = ("dask",)
_TESTS = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    kind_of = {file: kind for kind, files in KINDS.items() for file in files}
    for item in items:
        kind = kind_of.get(Path(item.fspath).resolve().relative_to(_TESTS).as_posix())
        if kind is not None:
            item.add_marker(getattr(pytest.mark, kind))
            if kind in ONE_AT_A_TIME:
                item.add_marker(pytest.mark.xdist_group("one-at-a-time"))


# --- a last limit that no hang escapes -------------------------------------------------------
# pytest-timeout's limit (pyproject.toml, or a test's own mark) raises in the test's main thread
# from a signal handler, which runs only when that thread runs Python again: a test frozen inside
# C code that holds the GIL (a DDS participant's teardown, a compiled loop) never sees it, and CI
# once ran out of its 90 minutes that way with no word of which test. faulthandler's watchdog is a
# C thread that needs no GIL: past the limit and a grace it writes every thread's stack to the
# terminal and ends the worker process, which pytest-xdist reports as a crashed test, and the run
# goes on.
_GRACE_S = 60.0
_TERMINAL_FD = pytest.StashKey[int]()


def pytest_configure(config):
    capture = config.pluginmanager.getplugin("capturemanager")
    if capture is None:
        config.stash[_TERMINAL_FD] = os.dup(2)
        return
    with capture.global_and_fixture_disabled():
        config.stash[_TERMINAL_FD] = os.dup(2)      # the real stderr, not the capture of the test's output


def _limit_s(item) -> float:
    """The test's pytest-timeout limit as pytest-timeout reads it: its mark (``timeout(120)`` or
    ``timeout(timeout=120)``), else ``--timeout`` / ``PYTEST_TIMEOUT``, else the ini's; 0 is none."""
    marker = item.get_closest_marker("timeout")
    if marker is not None and (marker.args or "timeout" in marker.kwargs):
        value = marker.args[0] if marker.args else marker.kwargs["timeout"]
    else:
        value = item.config.getoption("timeout", None)
        if value is None:
            value = os.environ.get("PYTEST_TIMEOUT") or item.config.getini("timeout")
    return float(value or 0.0)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    import faulthandler

    fd = item.config.stash.get(_TERMINAL_FD, None)
    limit = _limit_s(item)
    if fd is None or limit <= 0.0:           # no limit asked for: none here either
        return (yield)
    limit += _GRACE_S
    faulthandler.dump_traceback_later(limit, exit=True, file=fd)
    try:
        return (yield)
    finally:
        faulthandler.cancel_dump_traceback_later()
