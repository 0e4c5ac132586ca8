"""Property-based tests and fuzzing of everything a user types or writes.

Every malformed scenario file and command line must end with exit code 2 and one line naming
the field: never a traceback, never a hang. Each fuzz test checks that it tried its cases (run with
``-s`` to see the counts; ``DDMPC_FUZZ_SCALE`` scales them, :mod:`tests.fuzz`)."""

import math
import string

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ddmpc.adapters.cli import main
from ddmpc.config import ConfigError, scenario_from_dict
from ddmpc.metrics import cross_track_errors_m, jerk
from ddmpc.model import preset, rk4_step, twist_to_wheels, wheels_to_twist
from ddmpc.reference import CircleReference, SineReference
from tests.fuzz import fuzz_cases
from tests.fuzz.cli import run_main

COUNTS = {"scenario_dicts": 0, "scenario_files": 0, "argv": 0, "crashes": 0}

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
weird = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                  st.text(max_size=8), st.lists(st.floats(allow_nan=True), max_size=5),
                  st.dictionaries(st.text(max_size=5), st.integers(), max_size=3))
KEYS = ["robot", "dt_s", "duration_s", "initial_state", "reference", "tracking", "controller", "plant", "seed",
        "name", "wheels", "horizon"]
REF_KEYS = ["type", "speed_mps", "amplitude_m", "frequency_rad_per_m", "center", "radius_m", "laps", "points", "file"]


FIELDS = {"scenario", "robot", "dt_s", "duration_s", "initial_state", "reference", "tracking", "controller",
          "plant", "seed", "name", "description"}


def names_a_field(message: str) -> bool:
    """The message starts with a real scenario field, e.g. ``reference.amplitude_m:`` or ``seed:``."""
    head = message.split(":", 1)[0]
    return ":" in message and head.split(".")[0].split("[")[0] in FIELDS


def scenario_like():
    """Mostly-valid scenarios with one or more fields broken."""
    ref = st.fixed_dictionaries({"type": st.sampled_from(["sine", "circle", "line", "waypoints", "figure8", "spiral", 3])},
                                optional={k: weird for k in REF_KEYS[1:]})
    ctrl = st.fixed_dictionaries({}, optional={"type": st.sampled_from(["lmpc", "nmpc-rti", "magic", None]),
                                               "horizon": weird, "weights": weird, "qp_solver": weird,
                                               "control_horizon": weird, "compiled_step": weird})
    return st.fixed_dictionaries({}, optional={"robot": st.one_of(st.sampled_from(["burger", "roomba"]), weird),
                                               "dt_s": weird, "duration_s": weird, "initial_state": weird,
                                               "reference": st.one_of(ref, weird), "tracking": weird,
                                               "controller": st.one_of(ctrl, weird), "plant": weird,
                                               "seed": weird, "unknown_key": weird})


@pytest.mark.slow
@fuzz_cases(COUNTS, "scenario_dicts", 1500, share=2 / 3)
@given(scenario_like())
def test_scenario_loader_never_crashes(data):
    COUNTS["scenario_dicts"] += 1
    try:
        scenario_from_dict(data)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg
        assert names_a_field(msg), msg                   # one line naming the field
    except Exception:                                   # anything else is a crash
        COUNTS["crashes"] += 1
        raise


@pytest.mark.slow
@fuzz_cases(COUNTS, "scenario_files", 300, share=2 / 3)
@given(st.one_of(st.binary(max_size=400), st.text(max_size=300),
                 scenario_like().map(lambda d: yaml.safe_dump(d, allow_unicode=True).encode())))
def test_scenario_files_exit_2_or_run(tmp_path_factory, blob):
    COUNTS["scenario_files"] += 1
    path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    path.write_bytes(blob if isinstance(blob, bytes) else blob.encode("utf-8", "surrogatepass"))
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(["run", str(path), "--duration", "0.3", "--quiet"])
        except SystemExit as exc:
            rc = exc.code
        except Exception:
            COUNTS["crashes"] += 1
            raise
    assert rc in (0, 2)
    if rc == 2:
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ddmpc: error: ") and "Traceback" not in lines[0]
        assert names_a_field(lines[0][len("ddmpc: error: "):]), lines[0]


ARGS = ["run", "sine", "--horizon", "--dt", "--duration", "--seed", "--controller", "--robot", "--plant", "navigate",
        "--map", "--hacks", "--start", "--goal", "sweep", "--runs", "list", "bench", "-1", "0", "1e9", "nan", "inf",
        "abc", "1,2", "1,2,3", "lmpc", "burger", "all", "--json", "-"]


@pytest.mark.slow
@fuzz_cases(COUNTS, "argv", 400, share=1 / 2)
@given(st.lists(st.one_of(st.sampled_from(ARGS), st.text(string.printable, max_size=6)), max_size=6))
def test_command_line_exits_2_or_runs(argv):
    COUNTS["argv"] += 1
    # keep the fuzz from launching long jobs: cap durations, skip the long-running commands
    # (navigate has its own fuzz, tests/fuzz/test_fuzz_navigate.py; here it never finds a valid map)
    if any(a in ("bench", "sweep") for a in argv[:1]) or "--duration" not in argv and argv[:2] == ["run", "sine"]:
        argv = ["run", "sine", "--duration", "0.2", *argv[2:]]
    if "--duration" in argv:
        i = argv.index("--duration")
        if i + 1 < len(argv):
            try:
                if float(argv[i + 1]) > 1:
                    argv[i + 1] = "0.2"
            except ValueError:
                pass
    rc, err = run_main(argv, COUNTS, "crashes")
    assert rc in (0, 2), (argv, err)
    assert "Traceback" not in err


@given(finite, finite)
def test_wheel_twist_conversion_is_an_inverse(v, w):
    for robot in ("burger", "waffle", "jackal"):
        L = preset(robot).wheel_base_m
        np.testing.assert_allclose(wheels_to_twist(twist_to_wheels([v, w], L), L), [v, w], atol=1e-6)


@given(st.floats(-1, 1), st.floats(-3, 3), st.floats(0.001, 0.5))
def test_rk4_step_moves_at_most_v_dt(v, w, dt):
    x = rk4_step(np.zeros(3), twist_to_wheels([v, w], 0.16), dt, 0.16)
    assert np.hypot(x[0], x[1]) <= abs(v) * dt + 1e-12
    assert math.isclose(x[2], w * dt, abs_tol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 1.0), st.floats(0.01, 2.0), st.floats(0.1, 5.0))
def test_references_are_finite_and_consistent(speed, amp, freq):
    ref = SineReference(speed, amp, freq, 20.0)
    states, twist = ref.sample(np.linspace(0, 20, 50))
    assert np.all(np.isfinite(states)) and np.all(np.isfinite(twist))
    assert np.all(twist[:, 0] >= speed - 1e-9)          # the path speed is at least the advance rate
    circle = CircleReference([0, 0], amp, speed, laps=1)
    _, tw = circle.sample(np.linspace(0, circle.duration_s, 20))
    np.testing.assert_allclose(tw[:, 1] * amp, speed, rtol=1e-9)


@given(st.lists(st.tuples(finite, finite), min_size=2, max_size=20), st.lists(st.tuples(finite, finite), min_size=1, max_size=20))
def test_cross_track_error_is_nonnegative_and_zero_on_the_path(path, points):
    path, points = np.array(path), np.array(points)
    d = cross_track_errors_m(points, path)
    assert np.all(d >= 0) and np.all(np.isfinite(d))
    np.testing.assert_allclose(cross_track_errors_m(path, path), 0.0, atol=1e-9)


@given(st.lists(finite, min_size=3, max_size=50), st.floats(0.01, 1.0))
def test_jerk_of_a_line_is_zero(values, dt):
    ramp = np.arange(len(values)) * 0.5
    np.testing.assert_allclose(jerk(ramp, dt), 0.0, atol=1e-6 / dt**2)
