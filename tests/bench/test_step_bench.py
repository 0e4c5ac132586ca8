"""``ddmpc bench step`` on tiny inputs: its rows are what its table says, its ratios its rows'
(no speed is asserted: timings live in the benchmark, not in tests)."""

import shutil

import pytest


def test_step_suite_compares_the_two_paths_on_both_cases():
    """At N = 6 over 15 steps: a row with and without obstacle rows, each ratio its own row's
    medians, the two paths' plans and statuses the same (the compiled step's test checks each step)."""
    from ddmpc.bench.step import bench_step
    from ddmpc.control.compiled_step import compiled_step_unavailable

    if compiled_step_unavailable():
        pytest.skip(compiled_step_unavailable())
    rows = bench_step(horizons=(6,), steps=15)["step"]
    assert [(r["horizon"], r["obstacles"]) for r in rows] == [(6, False), (6, True)]
    for r in rows:
        assert r["speedup"] == pytest.approx(r["python_step_ms"] / r["compiled_step_ms"])
        assert r["step_over_kernel"] == pytest.approx(r["compiled_step_ms"] / r["kernel_ms"])
        assert r["kernel_ms"] > 0 and r["statuses_agree"] and r["max_plan_difference_mps"] < 1e-9
        if shutil.which("cc"):        # the C replay ran, and replayed the same plans
            assert r["step_over_replay"] == pytest.approx(r["compiled_step_ms"] / r["replay_ms"])
            assert r["replay_statuses_agree"] and r["replay_max_plan_difference_mps"] < 1e-9
