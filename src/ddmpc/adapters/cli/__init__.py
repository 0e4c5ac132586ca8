"""The ``ddmpc`` command line. Parses, loads, runs, writes: no control logic lives here.
One module per subcommand; this one assembles the parser and dispatches.

Start-up is kept short (docs/how-to/benchmarks.md, "Start-up"): importing this package and
building the parser imports no numpy, numba, CasADi, SciPy, Matplotlib, MuJoCo, Dask or ROS; each
subcommand's module imports what its command uses inside its ``run``, when it runs
(tests/test_startup.py checks it)."""

from __future__ import annotations

import argparse
import gc
import os
import sys

from ddmpc.adapters.cli import bench, navigate, study, sweep, tune, warmup, worlds
from ddmpc.adapters.cli import run as run_cmd
from ddmpc.adapters.cli.options import _begin_startup, _check_outputs, _end_startup, _flag_error, _Parser
from ddmpc.adapters.cli.study import check_study_options
from ddmpc.adapters.cli.sweep import check_batch_options
from ddmpc.config import ConfigError

__all__ = ["main", "check_batch_options", "check_study_options"]

#: the subcommands' modules, in the order of ``ddmpc --help``; ``run`` has ``list`` too
_MODULES = (run_cmd, navigate, sweep, tune, study, bench, worlds, warmup)
_COMMANDS = {"run": run_cmd, "list": run_cmd, "navigate": navigate, "sweep": sweep, "tune": tune, "study": study,
             "bench": bench, "worlds": worlds, "warmup": warmup}
#: the commands that end the start-up window themselves, once set up (``run``: after the loop's build
#: and warm-up); for the others it ends when they are dispatched
_END_OWN_STARTUP = {"run"}


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ddmpc", description="Model predictive control for differential-drive robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _MODULES:
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    own_process = argv is None          # the console script / python -m: the process ends after this
    _begin_startup(own_process)         # the collector paused while start-up allocates (options.py)
    try:
        parser = _build_parser()
        args = parser.parse_args(argv)
        if args.command not in _END_OWN_STARTUP:
            _end_startup()
        try:
            _check_outputs(args)
            return _COMMANDS[args.command].run(args)
        except ConfigError as exc:     # the core's field paths named as the options that set them
            sys.stderr.write(f"ddmpc: error: {_flag_error(exc)}\n")
            return 2
        except BrokenPipeError:
            # the reader went away (``ddmpc list | head -1``): nothing more to say, and nothing to flush
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        except OSError as exc:
            where = getattr(exc, "filename", None) or "writing the output"
            sys.stderr.write(f"ddmpc: error: {where}: {exc.strerror or exc}\n")
            return 2
    finally:
        _end_startup()                  # whatever happened, the collector is back on
        if own_process:
            # the interpreter's teardown collects several times; what lives now lives until exit
            gc.freeze()
