"""The batch engine on a LocalCluster: rows streamed and resumable, failures as rows, a dead
worker and a hanging run never cost the rest. Every cluster is closed by the engine; every
test has a time limit."""

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("distributed")

from ddmpc.evaluation.batch import BatchConfig, Job, ResultStore, run_batch  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

FAST = BatchConfig(workers=2, progress=False)


def _jobs(fn: str, n: int = 8, **kwargs) -> list[Job]:
    return [Job({"task": "t", "x": x}, f"tests.evaluation.batch_jobs:{fn}", {"x": x, **kwargs}) for x in range(n)]


@pytest.mark.parametrize("suffix", [".csv", ".jsonl", ".parquet"])
def test_every_row_is_written_once_and_read_back(tmp_path, suffix):
    out = tmp_path / f"rows{suffix}"
    rows, summary = run_batch(_jobs("square"), out, FAST)
    assert summary.ok == 8 and summary.failed == 0
    assert [r["y"] for r in rows] == [x * x for x in range(8)]
    back = ResultStore(out).rows()
    assert sorted(r["x"] for r in back) == list(range(8))
    assert {r["x"]: r["y"] for r in back} == {x: x * x for x in range(8)}


def test_a_run_that_raises_is_an_error_row_and_the_rest_complete(tmp_path):
    out = tmp_path / "rows.csv"
    rows, summary = run_batch(_jobs("fails_on", bad=3), out, FAST)
    assert summary.ok == 7 and summary.error == 1
    bad = rows[3]
    assert bad["status"] == "error" and "ValueError: run 3 is broken" in bad["error"]
    assert "fails_on" in bad["traceback"]
    assert all(r["status"] == "ok" and r["y"] == r["x"] ** 2 for r in rows if r["x"] != 3)
    assert len(ResultStore(out).rows()) == 8


def test_a_hanging_run_is_cut_by_its_time_limit(tmp_path):
    t0 = time.monotonic()
    rows, summary = run_batch(_jobs("hangs_on", bad=2), tmp_path / "rows.jsonl",
                              BatchConfig(workers=2, time_limit_s=2.0, progress=False))
    assert time.monotonic() - t0 < 60
    assert summary.timeout == 1 and summary.ok == 7
    assert rows[2]["status"] == "timeout" and "time limit" in rows[2]["error"]


def test_a_worker_killed_mid_batch_has_its_run_retried_and_every_row_comes_once(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "rows.csv"
    rows, summary = run_batch(_jobs("kills_its_worker_once", bad=4, marks=str(marks)), out, FAST)
    assert (marks / "4").exists()                     # the worker did die
    assert summary.ok == 8 and summary.failed == 0
    back = ResultStore(out).rows()
    assert sorted(r["x"] for r in back) == list(range(8))     # once each: none lost, none twice


def test_a_line_cut_short_by_a_kill_is_dropped_and_resume_runs_only_what_is_missing(tmp_path):
    out = tmp_path / "rows.csv"
    run_batch(_jobs("square", n=4), out, FAST)
    with open(out, "a", encoding="utf-8") as f:       # what a kill in the middle of a write leaves
        f.write('t,9,"{""task"":""t"",""x"":9}",81,x=')
    rows, summary = run_batch(_jobs("square", n=6), out, FAST, resume=True)
    assert summary.skipped == 4 and summary.ok == 2
    back = ResultStore(out).rows()
    assert sorted(r["x"] for r in back) == list(range(6))
    assert [r["y"] for r in rows] == [x * x for x in range(6)]


def _deterministic(rows):
    """The rows without their timings (which differ from run to run)."""
    drop = ("time_ms", "frequency_hz", "run_wall_s", "step_time", "solve_time")
    return sorted(({k: v for k, v in r.items() if not any(d in k for d in drop)} for r in rows),
                  key=lambda r: (r["controller"], r["seed"]))


def test_the_cli_stopped_by_sigint_then_resumed_gives_the_uninterrupted_rows(tmp_path):
    # circle: about 0.6 s a run, so that 9 runs (5 s on two workers) are still to go when the
    # signal comes, even on a loaded machine (line's 0.1 s runs could all finish first)
    argv = [sys.executable, "-m", "ddmpc", "sweep", "circle", "--controllers", "lmpc", "--runs", "12",
            "--workers", "2", "--quiet"]
    stopped = tmp_path / "stopped.csv"
    # SIGINT at its default in the child: an ignored SIGINT is inherited across exec, and
    # earlier tests in this process (rclpy's) may have left it ignored
    proc = subprocess.Popen(argv + ["--out", str(stopped)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not stopped.exists() or len(ResultStore(stopped).rows()) < 3):
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    kept = ResultStore(stopped).rows()
    assert proc.returncode == 130, err
    assert 3 <= len(kept) < 12, len(kept)             # stopped mid-sweep, the finished rows kept
    resumed = subprocess.run(argv + ["--out", str(stopped), "--resume"], capture_output=True, text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    whole = tmp_path / "whole.csv"
    subprocess.run(argv + ["--out", str(whole)], capture_output=True, text=True, timeout=180, check=True)
    a, b = ResultStore(stopped).rows(), ResultStore(whole).rows()
    assert len(a) == len(b) == 12
    assert _deterministic(a) == _deterministic(b)
