"""Start-up of the ``ddmpc`` command (issue 28): what importing the CLI and parsing a command
line pulls in, checked in fresh interpreters (``sys.modules``), not timed. The timings are
``ddmpc bench startup``'s (docs/how-to/benchmarks.md)."""

import gc
import json
import subprocess
import sys
import textwrap

import pytest

#: never imported to parse any command line, nor to run ``ddmpc run sine``: CasADi is missing
#: from the second list only because ``ddmpc.control.registry`` imports every controller's module
PARSE_FORBIDDEN = ("numpy", "numba", "yaml", "casadi", "scipy", "matplotlib", "mujoco", "dask", "distributed",
                   "rclpy", "PIL", "tqdm", "ddmpc.control", "ddmpc.sim", "ddmpc.model")
RUN_FORBIDDEN = ("matplotlib", "scipy.optimize", "mujoco", "dask", "distributed", "rclpy", "PIL", "pandas",
                 "ddmpc.navigation", "ddmpc.perception", "ddmpc.planning", "ddmpc.evaluation")

COMMAND_LINES = (
    ["run", "sine", "--duration", "1"],
    ["list"],
    ["navigate", "--map", "m.txt", "--sensing", "lidar"],
    ["sweep", "sine", "--controllers", "lmpc"],
    ["tune", "sine"],
    ["study", "sine", "--vary", "horizon", "--values", "10,20"],
    ["bench", "loop"],
)


def _imported_after(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the top-level and ddmpc modules it left imported."""
    probe = textwrap.dedent(code) + textwrap.dedent("""
        import json, sys
        print(json.dumps(sorted(sys.modules)))
    """)
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True, timeout=120)
    return set(json.loads(out.stdout.splitlines()[-1]))


def _offenders(modules: set, forbidden) -> list[str]:
    return sorted(m for m in modules for f in forbidden if m == f or m.startswith(f + "."))


@pytest.mark.parametrize("argv", COMMAND_LINES, ids=lambda a: a[0])
def test_parsing_a_command_line_imports_nothing_heavy(argv):
    modules = _imported_after(f"""
        from ddmpc.adapters.cli import _build_parser
        _build_parser().parse_args({argv!r})
    """)
    assert "ddmpc.adapters.cli.run" in modules          # the probe did import the CLI
    assert _offenders(modules, PARSE_FORBIDDEN) == []


def test_run_sine_imports_only_what_it_uses():
    modules = _imported_after("""
        from ddmpc.adapters.cli import main
        assert main(["run", "sine", "--duration", "1", "--quiet"]) == 0
    """)
    assert "numba" in modules and "ddmpc.control.lmpc" in modules     # it did run the LMPC
    assert _offenders(modules, RUN_FORBIDDEN) == []


def test_the_checks_see_a_heavy_import():
    """The probe is not blind: an import of CasADi while parsing is reported."""
    modules = _imported_after("""
        import casadi
        from ddmpc.adapters.cli import _build_parser
        _build_parser().parse_args(["run", "sine"])
    """)
    assert "casadi" in _offenders(modules, PARSE_FORBIDDEN)


def test_the_parsers_names_are_the_registrys_and_the_presets():
    """The CLI writes the controller and robot names out (so that parsing imports neither the
    controllers nor numpy); they must stay those of the registry and the presets."""
    from ddmpc.adapters.cli.options import CONTROLLER_NAMES, ROBOT_NAMES
    from ddmpc.control.registry import CONTROLLERS
    from ddmpc.model import PRESETS

    assert CONTROLLER_NAMES == tuple(CONTROLLERS)
    assert ROBOT_NAMES == tuple(PRESETS)


def test_an_in_process_call_leaves_the_collector_on_and_freezes_nothing(tmp_path):
    """main() pauses the collector while it starts; called in-process (as here) it must turn it
    back on, even when the command fails, and must not freeze the caller's objects."""
    from ddmpc.adapters.cli import main

    frozen = gc.get_freeze_count()
    assert main(["run", "sine", "--duration", "1", "--quiet"]) == 0
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    assert main(["run", str(tmp_path / "missing.yaml"), "--quiet"]) == 2
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    with pytest.raises(SystemExit):
        main(["run", "sine", "--horizon", "0"])
    assert gc.isenabled()
    gc.disable()                         # a caller that turned it off keeps it off
    try:
        assert main(["list"]) == 0
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_the_console_command_runs_with_its_own_start_up():
    """As a process of its own (no argv: the collector paused, then frozen) it runs as before."""
    out = subprocess.run([sys.executable, "-m", "ddmpc", "run", "sine", "--duration", "1", "--json", "-",
                          "--quiet"], check=True, capture_output=True, text=True, timeout=120)
    metrics = json.loads(out.stdout)
    assert metrics["steps"] == 10 and metrics["solver_failures"] == 0


def test_the_start_up_benchmark_discards_its_first_run(monkeypatch):
    """``ddmpc bench startup``: each command started runs + 1 times, the first left out of the
    numbers (its processes are stubbed here: this checks the bookkeeping, not the times)."""
    from ddmpc.bench import loop

    started = []

    def fake_wall_s(argv, runs):
        started.append((argv, runs))
        return [10.0] + [1.0 + i for i in range(runs - 1)]    # the warm-up run is the slow one

    monkeypatch.setattr(loop, "_wall_s", fake_wall_s)
    results = loop.bench_startup(runs=3)
    from ddmpc.navigation.tasks import default_barn_file

    barn = default_barn_file()
    assert [runs for _, runs in started] == [4] * (4 if barn is not None else 3)
    assert started[0][0][1:] == ["-m", "ddmpc", "run", "sine", "--duration", "1"]
    if barn is not None:       # one BARN world through the CLI, issue 28's second start-up target
        assert started[1][0][1:] == ["-m", "ddmpc", "navigate", "--map", str(barn), "--world", "0", "--robot", "jackal"]
    assert results["discarded_warm_up_runs"] == 1
    first = results["cases"][0]
    assert first["times_s"] == [1.0, 2.0, 3.0] and first["median_s"] == 2.0 and first["max_s"] == 3.0


def test_the_start_up_benchmark_runs_the_real_command():
    from ddmpc.bench.loop import START_UP_COMMAND, _wall_s

    times = _wall_s([sys.executable, "-m", "ddmpc", *START_UP_COMMAND, "--quiet"], 1)
    assert len(times) == 1 and times[0] > 0
