from pathlib import Path

from hypothesis import settings

# Deterministic fuzzing: the same cases on every run and every machine (no example database).
settings.register_profile("ddmpc", derandomize=True, database=None)
settings.load_profile("ddmpc")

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
    import pytest

    kind_of = {file: kind for kind, files in KINDS.items() for file in files}
    for item in items:
        kind = kind_of.get(Path(item.fspath).resolve().relative_to(_TESTS).as_posix())
        if kind is not None:
            item.add_marker(getattr(pytest.mark, kind))
            if kind in ONE_AT_A_TIME:
                item.add_marker(pytest.mark.xdist_group("one-at-a-time"))
