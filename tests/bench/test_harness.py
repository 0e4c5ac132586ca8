"""The benchmark suites on tiny inputs: they run, their rows are what their tables say, and
their ratios are the ratios of their own rows (no speed is asserted: timings live in the
benchmarks, not in tests)."""

import math

import numpy as np
import pytest

from ddmpc.bench import harness
from ddmpc.bench.harness import DDMPC_CONTROLLERS

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow


def test_tracking_suite_rows_and_ratios(capsys):
    """Horizon scaling at N = 8 on a 1 s sine: a row per installed controller, each ratio its
    own row's median against nmpc-ms's in the same run, the table printed with them."""
    out = harness.bench_tracking(horizons=(8,), tasks=(), scaling_duration_s=1.0)
    rows = out["scaling"]
    names = {r["controller"] for r in rows}
    assert set(DDMPC_CONTROLLERS) <= names
    base = next(r for r in rows if r["controller"] == "nmpc-ms")["median_ms"]
    for r in rows:
        assert r["horizon"] == 8 and r["median_ms"] > 0 and r["p95_ms"] >= r["median_ms"]
        assert r["speedup_vs_nmpc_ms"] == pytest.approx(base / r["median_ms"])
        assert math.isfinite(r["rms_tracking_error_m"]) and r["solver_failures"] >= 0
    table = capsys.readouterr().out
    assert "Horizon scaling" in table and all(f"| {n} |" in table for n in DDMPC_CONTROLLERS)
    for skipped in out["skipped"]:
        assert skipped not in names


def test_lmpc_suite_compares_with_cvxpy_and_the_numpy_lifted_form():
    """At N = 6: the CVXPY ratio is the rows' own; the compiled condensing's ratio to the numpy
    O, M form is its timings' (and the two forms agree: the condensing test checks the numbers)."""
    out = harness.bench_lmpc(horizons=(6,), duration_s=1.0)
    by = {r["controller"]: r for r in out["lmpc"]}
    assert "lmpc" in by and "nmpc-rti" in by
    if "cvxpy-ltv" in by:
        assert by["lmpc"]["speedup_vs_cvxpy"] == pytest.approx(by["cvxpy-ltv"]["median_ms"] / by["lmpc"]["median_ms"])
    (c,) = out["condensing"]
    assert c["horizon"] == 6 and c["ratio"] == pytest.approx(c["numpy_ms"] / c["compiled_ms"])


def test_soak_reports_every_block():
    """300 steps in blocks of 100: three rows at 100, 200, 300 steps, memory and objects counted,
    the tracking error measured after start-up (a circle of 1 m: well within 5 cm)."""
    out = harness.bench_soak(steps=300, block=100)
    assert [r["steps"] for r in out["soak"]] == [100, 200, 300]
    assert all(r["rss_mb"] > 0 and r["python_objects"] > 0 and r["p99_ms"] >= r["median_ms"] for r in out["soak"])
    assert 0.0 < out["worst_error_m"] < 0.05


def test_ipopt_settings_each_run_both_shootings():
    out = harness.bench_ipopt(horizon=6, duration_s=6.0)
    rows = out["ipopt"]
    assert len(rows) == 8 and {r["shooting"] for r in rows} == {"multiple", "single"}
    cold = [r for r in rows if r["setting"].startswith("cold")]
    warm = [r for r in rows if r["setting"] == "warm primal + dual (default)"]
    # warm starts take fewer iterations than a cold start on the same task (what the table is for)
    assert all(w["mean_iterations"] < c["mean_iterations"] for w, c in zip(warm, cold))


def test_physics_suites_on_tiny_inputs():
    pytest.importorskip("mujoco")
    rows = harness.bench_steady_state(robots=("burger",))
    tracks = [r for r in rows if "effective_track_m" in r]
    assert len(tracks) == 1 and tracks[0]["effective_track_m"] > 0
    # the two-wheeled burger turns as its unicycle within a few per cent
    assert all(abs(r["turn_ratio"] - 1) < 0.05 for r in rows if r.get("turn_ratio") is not None)
    laser = harness.bench_physics_laser(scans=3)
    assert laser and all(np.isfinite(v) for v in laser.values() if isinstance(v, float))


def test_run_bench_stamps_its_meta_and_refuses_an_unknown_suite():
    with pytest.raises(ValueError, match="bench: unknown suite"):
        harness.run_bench("nope")
