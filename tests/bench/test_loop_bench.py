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
        assert t["ratio_max_to_median_tick"] >= 1.0
        assert t["robot_tick_ms"]["median"] >= t["controller_ms"]["median"]
    table = capsys.readouterr().out
    assert "| preparation |" in table and table.count("\n| ") >= 5
