"""Job functions for the batch engine's tests (imported by the Dask workers)."""

import os
import signal
import time
from pathlib import Path


def square(x: int) -> dict:
    time.sleep(0.05)
    return {"y": x * x, "note": f"x={x}"}


def fails_on(x: int, bad: int) -> dict:
    if x == bad:
        raise ValueError(f"run {x} is broken")
    return square(x)


def hangs_on(x: int, bad: int) -> dict:
    if x == bad:
        time.sleep(3600)
    return square(x)


def kills_its_worker_once(x: int, bad: int, marks: str) -> dict:
    """Run ``bad`` kills its own worker process (SIGKILL, by its pid) the first time it runs."""
    mark = Path(marks) / f"{x}"
    if x == bad and not mark.exists():
        mark.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return square(x)
