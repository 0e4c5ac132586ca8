"""Running the ``ddmpc`` command line in-process for the fuzz tests."""

import contextlib
import io

from ddmpc.adapters.cli import main


def run_main(argv, counts: dict, crash_key: str) -> tuple[int, str]:
    """``main(argv)`` with stdout and stderr captured: returns ``(exit code, stderr)``; an
    exception out of ``main`` is counted under ``counts[crash_key]`` and re-raised."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
        except Exception:
            counts[crash_key] += 1
            raise
    return rc, err.getvalue()
