"""``ddmpc sweep`` on a real cluster: a ``dask scheduler`` and ``dask worker`` processes started
from the venv's own commands, on loopback only, as someone spreading a sweep over machines
would. A worker killed mid-sweep costs no row and duplicates none; SIGTERM stops a sweep as
Ctrl-C does and a resume completes it; a scheduler that is not there is a one-line error.

Every process a test starts is ended through its own handle in a ``finally`` (the workers' own
children, which a SIGKILL of the worker would orphan, through the session the worker leads),
and every wait has a time limit."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from ddmpc.adapters.cli import main  # noqa: E402
from ddmpc.evaluation.batch import ResultStore  # noqa: E402
from ddmpc.navigation.tasks import default_barn_file  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

BIN = Path(sys.executable).parent
DDMPC = [str(BIN / "ddmpc")]
BARN_FILE = default_barn_file()
# the engine sets these for the LocalCluster it starts; a scheduler of one's own needs them in its
# environment: one task per worker thread (so that 'processing' means running and the run time
# limit counts from the start), and the retries of a run whose worker died
SCHEDULER_ENV = {"DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0",
                 "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "2"}


def _free_port() -> int:
    # bound and let go: the scheduler takes it a moment later (nothing else on loopback races for it)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _end(proc: subprocess.Popen, group: bool = False) -> None:
    """End ``proc`` (and, with ``group``, the session it leads: the worker process its nanny
    spawned, should the nanny have died first) and reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    if group:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass                                  # the whole session is gone already


class Cluster:
    """A scheduler and its workers, each a process of the dask CLI with its own handle."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.workers: list[subprocess.Popen] = []
        port = self.address.rsplit(":", 1)[1]
        self.scheduler = subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=open(logs / "scheduler.log", "w"),
            env={**os.environ, **SCHEDULER_ENV})

    def start_worker(self) -> subprocess.Popen:
        n = len(self.workers)
        # its own session, so that the test can end whatever it leaves; --death-timeout: a worker
        # whose scheduler is gone closes itself even if this test process were killed
        w = subprocess.Popen([str(BIN / "dask"), "worker", self.address, "--host", "127.0.0.1", "--no-dashboard",
                              "--nworkers", "1", "--nthreads", "1", "--name", f"w{n}", "--death-timeout", "60"],
                             stdout=subprocess.DEVNULL, stderr=open(self.logs / f"worker{n}.log", "w"),
                             start_new_session=True, cwd=self.logs)     # not the sweep's folder, as on another machine
        self.workers.append(w)
        return w

    def live_workers(self) -> list[subprocess.Popen]:
        return [w for w in self.workers if w.poll() is None]

    def wait_for_workers(self, n: int, timeout_s: float = 90.0) -> None:
        """Until the scheduler has exactly ``n`` workers (asked of the scheduler itself)."""
        from dask.distributed import Client

        with Client(self.address, timeout="30s") as client:
            deadline = time.monotonic() + timeout_s
            while len(client.scheduler_info(n_workers=-1)["workers"]) != n:
                assert time.monotonic() < deadline, f"the scheduler never had {n} workers"
                time.sleep(0.2)

    def close(self) -> None:
        for w in self.workers:
            _end(w, group=True)
        _end(self.scheduler)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("cluster-logs"))
    try:
        c.start_worker()
        c.start_worker()
        c.wait_for_workers(2)
        yield c
    finally:
        c.close()


def _deterministic(rows):
    """The rows without their timings (which differ from run to run), in key order."""
    drop = ("time_ms", "frequency_hz", "run_wall_s", "step_time", "solve_time", "_s_median", "_s_p95", "_s_max",
            "wall_s")
    return sorted(({k: v for k, v in r.items() if not any(d in k for d in drop)} for r in rows),
                  key=lambda r: r["_id"])


def _sweep_argv(kind: str) -> list[str]:
    if kind == "scenarios":
        # circle: about 0.6 s a run, so that the kill comes with runs still to go
        return DDMPC + ["sweep", "circle", "--controllers", "lmpc", "--runs", "12", "--quiet"]
    # the BARN file relative to the sweep's folder, which the workers do not share: the runs must
    # still find it
    return DDMPC + ["sweep", "--nav", f"{os.path.relpath(BARN_FILE)}:0-9", "--controllers", "nmpc-rti", "--quiet"]


@pytest.mark.parametrize("kind", ["scenarios", "nav"])
def test_a_worker_killed_mid_sweep_loses_no_row_and_repeats_none(cluster, tmp_path, kind):
    if kind == "nav" and BARN_FILE is None:
        pytest.skip("../shared/datasets/barn not present")
    while len(cluster.live_workers()) < 2:           # the other case's kill left one
        cluster.start_worker()
    cluster.wait_for_workers(2)
    argv = _sweep_argv(kind) + ["--scheduler", cluster.address]
    whole = tmp_path / "whole.jsonl"
    done = subprocess.run(argv + ["--out", str(whole)], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    expected = ResultStore(whole).rows()
    total = len(expected)
    assert total == (12 if kind == "scenarios" else 10) and all(r["status"] == "ok" for r in expected)

    cut = tmp_path / "cut.jsonl"
    proc = subprocess.Popen(argv + ["--out", str(cut)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(ResultStore(cut).rows()) < 2 and proc.poll() is None:
            time.sleep(0.05)
        victim = cluster.live_workers()[0]
        at_kill = len(ResultStore(cut).rows())
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        _, err = proc.communicate(timeout=180)
    finally:
        _end(proc)
    assert 2 <= at_kill < total - 1, at_kill       # mid-sweep: both workers still had runs
    assert proc.returncode == 0, err
    cluster.wait_for_workers(1)                     # the scheduler saw the worker go
    got = ResultStore(cut).rows()
    ids = [r["_id"] for r in got]
    assert len(ids) == len(set(ids)) == total       # every run once: none lost with the worker, none twice
    assert all(r["status"] == "ok" for r in got), [r["error"] for r in got if r["status"] != "ok"]
    assert sorted(ids) == sorted(r["_id"] for r in expected)
    if kind == "scenarios":
        a, b = _deterministic(got), _deterministic(expected)
        assert a == b, sorted({k for x, y in zip(a, b) for k in x if x[k] != y.get(k)})
    # a navigation run is not repeatable to the bit: its simulated latency is the measured compute
    # time (barn_world_row's latency='measured'), so only the rows' keys and columns are compared
    else:
        assert [sorted(r) for r in _deterministic(got)] == [sorted(r) for r in _deterministic(expected)]


def _children(pid: int) -> set[int]:
    """The processes ``pid`` started, and theirs (the LocalCluster's nannies and workers)."""
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = {int(k) for k in (task / "children").read_text().split()}
            except OSError:
                continue
            todo += sorted(kids - out)
            out |= kids
    return out


def test_sigterm_stops_a_sweep_like_ctrl_c_and_a_resume_completes_it(tmp_path):
    # on the engine's own LocalCluster: its workers are the sweep's children, whose end can be seen
    argv = DDMPC + ["sweep", "circle", "--controllers", "lmpc", "--runs", "12", "--workers", "2", "--quiet"]
    stopped = tmp_path / "stopped.csv"
    # SIGTERM at its default in the child, whatever this process has done with it
    proc = subprocess.Popen(argv + ["--out", str(stopped)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(ResultStore(stopped).rows()) < 3 and proc.poll() is None:
            time.sleep(0.05)
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert proc.returncode == 130, err              # as for Ctrl-C
    assert "stopped;" in err and "--resume" in err, err
    kept = ResultStore(stopped).rows()
    assert 3 <= len(kept) < 12, len(kept)           # stopped mid-sweep, the finished rows kept
    assert workers, "the LocalCluster's processes were not seen"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in workers):
        time.sleep(0.1)
    # reaped by the sweep, not left behind (a pid reused this soon by another process is unlikely)
    assert not [p for p in workers if Path(f"/proc/{p}").exists()], "a worker outlived the sweep"

    resumed = subprocess.run(argv + ["--out", str(stopped), "--resume"], capture_output=True, text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    whole = tmp_path / "whole.csv"
    subprocess.run(argv + ["--out", str(whole)], capture_output=True, text=True, timeout=180, check=True)
    a, b = ResultStore(stopped).rows(), ResultStore(whole).rows()
    assert len(a) == len(b) == 12
    assert len({r["_id"] for r in a}) == 12
    assert _deterministic(a) == _deterministic(b)


def test_the_previous_sigterm_handler_is_back_after_a_sweep(cluster, tmp_path):
    """The handler is the front end's, for the sweep only: a program that calls ``main`` keeps its own."""
    def mine(signum, frame):
        pass

    previous = signal.signal(signal.SIGTERM, mine)
    try:
        while not cluster.live_workers():
            cluster.start_worker()
        assert main(["sweep", "line", "--controllers", "lmpc", "--runs", "1", "--scheduler", cluster.address,
                     "--quiet"]) == 0
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_scheduler_that_is_not_there_is_a_one_line_error_in_bounded_time(tmp_path):
    """Nothing on the port (refused), and a port that accepts but never speaks Dask: each exit 2
    with one line naming --scheduler, within the connect limit asked (3 s; 20 by default) plus
    start-up. The two run side by side, to halve the wait."""
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    out = tmp_path / "rows.jsonl"
    out.write_text(json.dumps({"_id": "kept"}) + "\n")      # an existing output stays as it was
    addresses = [f"tcp://127.0.0.1:{_free_port()}", f"tcp://127.0.0.1:{silent.getsockname()[1]}"]
    procs = [subprocess.Popen(DDMPC + ["sweep", "line", "--controllers", "lmpc", "--runs", "1", "--quiet",
                                       "--scheduler", a, "--scheduler-timeout", "3", "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for a in addresses]
    t0 = time.monotonic()
    try:
        results = [p.communicate(timeout=90) for p in procs]
    finally:
        for p in procs:
            _end(p)
        silent.close()
    assert time.monotonic() - t0 < 40          # start-up under load included; 20 s more without the option
    for p, (_, err), a in zip(procs, results, addresses):
        lines = err.strip().splitlines()
        assert p.returncode == 2, err
        assert len(lines) == 1 and lines[0].startswith(f"ddmpc: error: --scheduler: cannot reach '{a}'"), lines
        assert "within 3 s" in lines[0], lines
    assert out.read_text() == json.dumps({"_id": "kept"}) + "\n"


def test_a_worker_address_given_as_the_scheduler_is_a_one_line_error(cluster, capsys):
    from dask.distributed import Client

    while not cluster.live_workers():
        cluster.start_worker()
    cluster.wait_for_workers(len(cluster.live_workers()))
    with Client(cluster.address, timeout="30s") as client:
        worker = next(iter(client.scheduler_info(n_workers=-1)["workers"]))
    assert main(["sweep", "line", "--controllers", "lmpc", "--runs", "1", "--quiet", "--scheduler", worker]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler:" in err[0] and "is not a Dask scheduler" in err[0], err


@pytest.mark.parametrize("address, expected", [
    ("tcp://127.0.0.1", "--scheduler: 'tcp://127.0.0.1' is not a scheduler address"),
    ("tcp://127.0.0.1:port", "--scheduler: 'tcp://127.0.0.1:port' is not a scheduler address"),
    ("inproc://nowhere", "--scheduler: 'inproc://nowhere' is not a scheduler address"),
])
def test_a_malformed_scheduler_address_is_a_one_line_error(address, expected, capsys):
    assert main(["sweep", "line", "--controllers", "lmpc", "--runs", "1", "--quiet", "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
