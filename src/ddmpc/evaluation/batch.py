"""One batch engine for every evaluation job (sweeps, navigation worlds, benchmarks): jobs on
Dask, each row written as its run finishes, resumable, failures recorded as rows.

A :class:`Job` is a key (the fields that identify the run: task, scenario or world,
controller, settings, seed) and an importable function with its keyword arguments; the
function returns one flat row. :func:`run_batch` submits the jobs to a LocalCluster (loopback
only, no dashboard) or to an existing scheduler and, as each finishes, appends its row to the
output (:class:`ResultStore`):

* ``.csv``: one line per row, flushed and synced as written; a row with columns the header
  lacks rewrites the file (atomically) with the union of the columns.
* ``.jsonl``: one JSON object per line, flushed and synced.
* ``.parquet``: a folder of one-row part files, each written to a temporary name and renamed,
  readable at any moment as one dataset (``pandas.read_parquet(folder)``).

Killed at any moment, the output holds every finished row, intact: a line cut short by the
kill is dropped when the file is next opened. ``resume=True`` skips the jobs whose key is
already in the output, so a stopped batch picks up where it stopped; the rows do not depend on
the order or the number of workers (every random thing is seeded by the job's key).

Failures are rows, never crashes: a run that raises gives ``status='error'`` with the
exception and its traceback; a run past ``time_limit_s`` has its worker process ended (the
nanny starts a fresh one) and gives ``status='timeout'``; a run whose worker dies is retried
on another by the scheduler, up to ``retries`` times, then gives ``status='worker_lost'``.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import logging
import math
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Job", "BatchConfig", "BatchSummary", "ResultStore", "SchedulerError", "run_batch", "open_client",
           "job_id"]

#: how often the client looks for runs past their time limit (s)
_WATCH_PERIOD_S = 0.5


class SchedulerError(ConnectionError):
    """``BatchConfig.scheduler`` is not an address, or no scheduler answers there in time;
    ``detail`` says which, without the field's name (a front end adds its own). An OSError, as
    Dask's own failure to connect is: callers that catch that (``ddmpc tune``) still catch it."""

    def __init__(self, detail: str) -> None:
        super().__init__(f"batch.scheduler: {detail}")
        self.detail = detail


@dataclass(frozen=True)
class Job:
    """One run: ``key`` (JSON-able scalars: what identifies it), ``fn`` (``'module:function'``,
    imported in the worker) called with ``kwargs``; the function returns a flat dict."""

    key: dict
    fn: str
    kwargs: dict = field(default_factory=dict)

    @property
    def id(self) -> str:
        return job_id(self.key)


def job_id(key: dict) -> str:
    """The canonical text of a key: the same fields and values give the same id (stored in
    each row as ``_id``, which is what ``resume`` compares)."""
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class BatchConfig:
    """How to run a batch.

    workers : LocalCluster worker processes (one thread each); ignored with ``scheduler``.
    scheduler : address of an existing Dask scheduler (``tcp://HOST:PORT``).
    time_limit_s : the longest one run may take; past it the run is a ``timeout`` row.
    retries : how many times a run whose worker died is started again elsewhere.
    progress : a progress bar on stderr.
    connect_timeout_s : how long to try to reach ``scheduler`` before giving up (s): Dask retries a
        refused connection until then (a scheduler may still be starting), so this bounds the wait.
    """

    workers: int = 2
    scheduler: str | None = None
    time_limit_s: float = 600.0
    retries: int = 2
    progress: bool = True
    connect_timeout_s: float = 20.0

    def __post_init__(self) -> None:
        if not 1 <= self.workers <= 256:
            raise ValueError(f"batch.workers: must be in [1, 256], got {self.workers}")
        if not 0.1 <= self.time_limit_s <= 86_400:
            raise ValueError(f"batch.time_limit_s: must be in [0.1, 86400] s, got {self.time_limit_s:g}")
        if not 0 <= self.retries <= 20:
            raise ValueError(f"batch.retries: must be in [0, 20], got {self.retries}")
        if not 1.0 <= self.connect_timeout_s <= 3600:
            raise ValueError(f"batch.connect_timeout_s: must be in [1, 3600] s, got {self.connect_timeout_s:g}")


@dataclass
class BatchSummary:
    """What a batch did: jobs asked for, skipped (already in the output), and the finished
    rows by status; ``interrupted`` when it was stopped before the end."""

    jobs: int = 0
    skipped: int = 0
    ok: int = 0
    error: int = 0
    timeout: int = 0
    worker_lost: int = 0
    wall_s: float = 0.0
    interrupted: bool = False

    def count(self, status: str) -> None:
        setattr(self, status, getattr(self, status) + 1)

    @property
    def failed(self) -> int:
        return self.error + self.timeout + self.worker_lost


class ResultStore:
    """The rows of a batch in ``path`` (``.csv``, ``.jsonl`` or a ``.parquet`` folder), appended
    one at a time and durable as each is written."""

    FORMATS = (".csv", ".jsonl", ".parquet")

    def __init__(self, path) -> None:
        self.path = Path(path)
        self.kind = self.path.suffix.lower()
        if self.kind not in self.FORMATS:
            raise ValueError(f"batch.out: must end in {', '.join(self.FORMATS)}, got {str(path)!r}")
        self._header: list[str] | None = None

    # --- reading --------------------------------------------------------------------------
    def rows(self) -> list[dict]:
        """Every complete row in the output (a line cut short by a kill is not one). ValueError
        naming ``batch.out`` when the output is not one this engine wrote (resumed from)."""
        try:
            return self._rows()
        except (ValueError, RecursionError, OSError, csv.Error, KeyError, TypeError) as exc:
            # (a UnicodeDecodeError and json's errors are ValueErrors; pyarrow's are too)
            raise ValueError(f"batch.out: {str(self.path)!r} is not an output of this engine to resume from "
                             f"({type(exc).__name__})") from None

    def _rows(self) -> list[dict]:
        if self.kind == ".parquet":
            if not self.path.is_dir():
                return []
            import pandas as pd

            parts = sorted(self.path.glob("part-*.parquet"))
            return [r for p in parts for r in pd.read_parquet(p).to_dict("records")]
        if not self.path.exists():
            return []
        text = self.path.read_text(encoding="utf-8")
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]            # a last line cut short
        if self.kind == ".jsonl":
            return [json.loads(line) for line in text.splitlines() if line.strip()]
        return [_typed(r) for r in csv.DictReader(io.StringIO(text))]

    # --- writing --------------------------------------------------------------------------
    def open(self, resume: bool) -> None:
        """Start writing: a fresh output, or (``resume``) the existing one with any line cut
        short removed."""
        if self.kind == ".parquet":
            if not resume and self.path.exists():
                for p in self.path.glob("part-*.parquet"):
                    p.unlink()
            self.path.mkdir(parents=True, exist_ok=True)
            for p in self.path.glob(".tmp-*"):
                p.unlink()                                  # a part a kill left half-written
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not resume or not self.path.exists():
            self.path.write_text("", encoding="utf-8")
            self._header = None
            return
        raw = self.path.read_bytes()
        if raw and not raw.endswith(b"\n"):
            with open(self.path, "r+b") as f:
                f.truncate(raw.rfind(b"\n") + 1)
        if self.kind == ".csv":
            with open(self.path, encoding="utf-8", newline="") as f:
                first = f.readline()
            self._header = next(csv.reader([first])) if first.strip() else None

    def append(self, row: dict) -> None:
        if self.kind == ".parquet":
            import pandas as pd

            name = f"part-{time.time_ns():020d}-{os.getpid()}.parquet"
            tmp = self.path / f".tmp-{name}"
            pd.DataFrame([row]).to_parquet(tmp, index=False)
            os.replace(tmp, self.path / name)
            return
        if self.kind == ".jsonl":
            self._write_line(json.dumps(_json_ready(row), allow_nan=True) + "\n")
            return
        if self._header is None or not set(row) <= set(self._header):
            self._rewrite_csv(row)
            return
        buf = io.StringIO()
        csv.DictWriter(buf, self._header).writerow(_csv_ready(row))
        self._write_line(buf.getvalue())

    def _write_line(self, line: str) -> None:
        with open(self.path, "a", encoding="utf-8", newline="") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def _rewrite_csv(self, row: dict) -> None:
        """A row with new columns: the whole file again with the union of the columns, written
        beside it and renamed over it (a kill leaves the old file or the new, never half)."""
        rows = self.rows() + [row]
        header = list(self._header or [])
        for r in rows:
            header += [k for k in r if k not in header]
        tmp = self.path.with_name(f".tmp-{self.path.name}")
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            w = csv.DictWriter(f, header)
            w.writeheader()
            for r in rows:
                w.writerow(_csv_ready(r))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self._header = header


def _json_ready(row: dict) -> dict:
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}


def _csv_ready(row: dict) -> dict:
    return {k: ("" if v is None else v) for k, v in _json_ready(row).items()}


def _typed(row: dict) -> dict:
    """A CSV row's numbers and booleans back from their text."""
    out = {}
    for k, v in row.items():
        if v in ("", None):
            out[k] = None
        elif v in ("True", "False"):
            out[k] = v == "True"
        else:
            try:
                f = float(v)
                out[k] = int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f
            except ValueError:
                out[k] = v
    return out


# --- the worker side --------------------------------------------------------------------------
def execute(job: Job) -> dict:
    """Run ``job`` (in a worker): its key, its id, its results, ``status`` and the time it took.
    An exception becomes an ``error`` row with its traceback; nothing escapes."""
    t0 = time.perf_counter()
    row = {**job.key, "_id": job.id}
    try:
        module, name = job.fn.split(":")
        result = getattr(importlib.import_module(module), name)(**job.kwargs)
        row.update({k: v for k, v in result.items() if k not in row})
        row.update(status="ok", error="", traceback="")
    except Exception as exc:  # noqa: BLE001 - any failure of one run is that run's row
        row.update(status="error", error=f"{type(exc).__name__}: {exc}"[:2000],
                   traceback=traceback.format_exc()[-8000:])
    row["run_wall_s"] = time.perf_counter() - t0
    return row


def _processing_since(dask_scheduler, keys: list[str]) -> list[tuple[str, str, float]]:
    """(task key, worker address, seconds) of each of ``keys`` the scheduler has had processing
    on a worker, and for how long. Asked of the scheduler, not the workers: it answers while a
    worker is dead or restarting. With one task per worker thread (the worker saturation is 1)
    processing means running."""
    now = time.time()
    out = []
    for key in keys:
        ts = dask_scheduler.tasks.get(key)
        if ts is None or ts.state != "processing" or ts.processing_on is None:
            continue
        since = max((ev.timestamp for ev in dask_scheduler.story(key) if ev.finish == "processing"), default=None)
        if since is not None:
            out.append((key, ts.processing_on.address, now - since))
    return out


def _failure_row(job: Job, status: str, error: str, wall_s: float = math.nan) -> dict:
    """The row of a run that gave no result: its key, why, and how long it had run."""
    return {**job.key, "_id": job.id, "status": status, "error": error, "traceback": "", "run_wall_s": wall_s}


def _end_worker_process() -> None:
    """Run in a worker whose task is past its time limit: its nanny starts a fresh process."""
    os._exit(1)


# --- the client side --------------------------------------------------------------------------
def open_client(cfg: BatchConfig):
    """``(client, cluster)``: a client of ``cfg.scheduler``, or of a fresh LocalCluster of
    ``cfg.workers`` single-threaded processes on 127.0.0.1 without a dashboard (``cluster`` is
    then the caller's to close). A worker that dies has its tasks retried ``cfg.retries`` times."""
    import dask
    from dask.distributed import Client, LocalCluster

    # one task per worker thread at a time, so that a task the scheduler has sent is running
    with dask.config.set({"distributed.scheduler.allowed-failures": cfg.retries,
                          "distributed.scheduler.worker-saturation": 1.0}):
        if cfg.scheduler:
            return _connect(Client, cfg.scheduler, cfg.connect_timeout_s), None
        # the workers' own logs stay quiet: a failure reaches the caller as a row, and a worker's
        # heartbeat racing the cluster's close would print a traceback that means nothing
        cluster = LocalCluster(n_workers=cfg.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        return Client(cluster), cluster


def _connect(client_cls, address: str, timeout_s: float):
    """A client of the scheduler at ``address``, or a :class:`SchedulerError` within about
    ``timeout_s``. Dask's own errors for a malformed address (a ValueError from deep in
    its address parsing, e.g. 'not enough values to unpack') do not say which setting was wrong,
    and a port that accepts connections but never answers (not a Dask scheduler) makes
    ``Client(address, timeout=...)`` wait for ever: hence the probe first, under a deadline of
    its own."""
    _probe_scheduler(address, timeout_s)
    try:
        return client_cls(address, timeout=f"{timeout_s:g}s")
    except (OSError, TimeoutError) as exc:      # it went away between the probe and now
        raise SchedulerError(f"cannot reach {address!r} ({type(exc).__name__}: {exc})") from None


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """Ask the scheduler at ``address`` who it is, giving up after ``timeout_s``; a
    :class:`SchedulerError` saying why when it does not answer as a Dask scheduler. Runs its
    own event loop in a daemon thread, so that it works whether or not the caller already runs
    one, and so that nothing it leaves can hold up the interpreter's exit."""
    import asyncio
    import threading

    from distributed.core import rpc

    async def ask() -> dict:
        # its connect gives up a little before the overall deadline, so that a refused port says so
        async with rpc(address, timeout=max(timeout_s - 1.0, 0.5)) as scheduler:
            return await scheduler.identity()

    outcome: dict = {}

    def run() -> None:
        try:
            outcome["identity"] = asyncio.run(asyncio.wait_for(ask(), timeout_s))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread below
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="ddmpc-scheduler-probe", daemon=True)
    thread.start()
    thread.join(timeout_s + 5.0)       # past the wait_for above: a thread still alive here is stuck
    exc = outcome.get("error")
    if isinstance(exc, (ValueError, TypeError)):        # e.g. no port, a port that is not a number
        raise SchedulerError(f"{address!r} is not a scheduler address like tcp://HOST:PORT ({exc})")
    if thread.is_alive() or isinstance(exc, (OSError, TimeoutError)):
        why = f"{type(exc).__name__}: {exc}" if exc is not None and str(exc) else "no answer"
        raise SchedulerError(f"cannot reach {address!r} within {timeout_s:g} s ({why})")
    if exc is not None:
        raise SchedulerError(f"cannot reach {address!r} ({type(exc).__name__}: {exc})")
    if outcome.get("identity", {}).get("type") != "Scheduler":
        raise SchedulerError(f"{address!r} answers, but is not a Dask scheduler "
                             f"(it says it is a {outcome.get('identity', {}).get('type')!r})")


def run_batch(jobs: list[Job], out, cfg: BatchConfig = BatchConfig(), resume: bool = False,
              stop=None) -> tuple[list[dict], BatchSummary]:
    """Run ``jobs`` on Dask, streaming each row to ``out`` as it finishes (``out=None``: keep
    the rows in memory only); returns every row of the batch (those already in the output
    included, with ``resume``), in the order of ``jobs``, and the summary. A KeyboardInterrupt
    stops it cleanly: the rows written so far stay, and the summary says ``interrupted``.

    ``stop``: a :class:`threading.Event` (or anything with ``is_set()``); once it is set, the
    batch stops as a KeyboardInterrupt would, within ``_WATCH_PERIOD_S``. Unlike an exception
    raised by a signal handler it cannot land in the middle of writing a row or of closing the
    cluster, which is why a front end's SIGTERM handler sets this instead of raising."""
    from dask.distributed import wait
    from distributed.scheduler import KilledWorker
    from tqdm import tqdm

    ids = [j.id for j in jobs]
    if len(set(ids)) != len(ids):
        raise ValueError("batch: two jobs have the same key")
    store = ResultStore(out) if out is not None else None
    summary = BatchSummary(jobs=len(jobs))
    rows: dict[str, dict] = {}
    if store is not None and resume:
        wanted = set(ids)
        rows = {r["_id"]: r for r in store.rows() if r.get("_id") in wanted}
    summary.skipped = len(rows)
    pending = [j for j in jobs if j.id not in rows]
    t_start = time.perf_counter()

    def record(row: dict) -> None:
        rows[row["_id"]] = row
        summary.count(row["status"])
        if store is not None:
            store.append(row)

    client = cluster = bar = None
    try:
        # the scheduler first, then the output: a scheduler that cannot be reached leaves an
        # existing output as it was (a fresh start would have emptied it)
        client, cluster = open_client(cfg)
        if store is not None:
            store.open(resume)
        bar = tqdm(total=len(jobs), initial=summary.skipped, desc="batch", unit="run", disable=not cfg.progress)
        live = {}                            # task key -> (future, job), until its row is recorded
        for i, j in enumerate(pending):
            fut = client.submit(execute, j, key=f"ddmpc-run-{i}-{abs(hash(j.id)) % 10**12}", pure=False)
            live[fut.key] = (fut, j)
        last_watch = 0.0
        while live and not (stop is not None and stop.is_set()):
            try:
                done, _ = wait([f for f, _ in live.values()], timeout=_WATCH_PERIOD_S, return_when="FIRST_COMPLETED")
            except TimeoutError:             # nothing finished within the period: look for runs past their limit
                done = []
            for fut in done:
                _, job = live.pop(fut.key)
                try:
                    row = fut.result()
                except KilledWorker:
                    row = _failure_row(job, "worker_lost", f"its worker died {cfg.retries + 1} times")
                except Exception as exc:  # noqa: BLE001 - e.g. a job that cannot be sent to a worker
                    row = _failure_row(job, "error", f"{type(exc).__name__}: {exc}")
                record(row)
                bar.update()
            if time.monotonic() - last_watch >= _WATCH_PERIOD_S and live:
                last_watch = time.monotonic()
                for key, address, seconds in client.run_on_scheduler(_processing_since, keys=list(live)):
                    if key in live and seconds > cfg.time_limit_s:
                        fut, job = live.pop(key)
                        fut.cancel()
                        try:
                            client.run(_end_worker_process, workers=[address], wait=False)
                        except Exception:  # noqa: BLE001 - it may be gone already
                            pass
                        record(_failure_row(job, "timeout", f"ran past its time limit of {cfg.time_limit_s:g} s",
                                            seconds))
                        bar.update()
        if live:                         # left by ``stop``: the runs still out are dropped, to be resumed
            summary.interrupted = True
    except KeyboardInterrupt:          # Ctrl-C, even while the cluster starts: the rows so far stay,
        summary.interrupted = True     # and the workers are shut down below
    finally:
        if bar is not None:
            bar.close()
        summary.wall_s = time.perf_counter() - t_start
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return [rows[i] for i in ids if i in rows], summary
