"""``ddmpc bench loop`` on the real tasks (its start-up part, timed processes, left out here:
tests/test_startup.py runs it)."""

import pytest

from ddmpc.bench import loop as bench_loop_module

pytestmark = pytest.mark.slow


def test_the_loop_bench_reports_each_tasks_first_tick_and_its_preparation(monkeypatch, capsys):
    monkeypatch.setattr(bench_loop_module, "bench_startup", lambda runs=6: {})
    results = bench_loop_module.bench_loop("nmpc-rti")
    tasks = {t["task"]: t for t in results["tasks"]}
    assert len(tasks) == 4
    tracking = [t for name, t in tasks.items() if not name.startswith("navigation")]
    for t in tracking:
        # prepared: the first tick's QP starts warm, and what the preparation cost is reported
        assert t["prepare_ms"] > 0.0 and t["first_tick_iterations"] <= 2, t
        assert t["first_tick_again_ms"] > 0.0
    navigation = next(t for name, t in tasks.items() if name.startswith("navigation"))
    assert navigation["prepare_ms"] is None and navigation["first_tick_again_ms"] is None
    for t in tasks.values():
        assert t["window_ms"]["median"] > 0.0 and t["controller_ms"]["median"] > 0.0
    # the navigator's supervisors (the obstacle selection, the adaptive weights) are counted as its
    # own part of the robot's tick, not lumped into the window; the tracking tasks have none
    assert navigation["supervisors_ms"]["median"] > 0.0
    assert all(t["supervisors_ms"]["median"] < 0.01 for t in tracking), [t["supervisors_ms"] for t in tracking]
    table = capsys.readouterr().out
    assert "| preparation |" in table and table.count("\n| ") >= 5
