"""The ``ddmpc`` command line. Parses, loads, runs, writes: no control logic lives here.
One module per subcommand; this one assembles the parser and dispatches."""

from __future__ import annotations

import argparse
import sys

# first, as cli.py did: the heavy imports (numba) then run at the old stack depth; two levels deeper,
# Python 3.11 mapped and unmapped a 16 KB frame chunk ~6500 times in them (+0.1 s to start)
from ddmpc.config import ConfigError  # isort: skip
from ddmpc.adapters.cli import bench, navigate, study, sweep, tune
from ddmpc.adapters.cli import run as run_cmd
from ddmpc.adapters.cli.options import _flag_error, _Parser
from ddmpc.adapters.cli.study import check_study_options
from ddmpc.adapters.cli.sweep import check_batch_options

__all__ = ["main", "check_batch_options", "check_study_options"]

#: the subcommands' modules, in the order of ``ddmpc --help``; ``run`` has ``list`` too
_MODULES = (run_cmd, navigate, sweep, tune, study, bench)
_COMMANDS = {"run": run_cmd, "list": run_cmd, "navigate": navigate, "sweep": sweep, "tune": tune, "study": study,
             "bench": bench}


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ddmpc", description="Model predictive control for differential-drive robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _MODULES:
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return _COMMANDS[args.command].run(args)
    except ConfigError as exc:     # the core's field paths named as the options that set them
        sys.stderr.write(f"ddmpc: error: {_flag_error(exc)}\n")
        return 2
    except OSError as exc:
        sys.stderr.write(f"ddmpc: error: {getattr(exc, 'filename', '') or ''}: {exc.strerror or exc}\n")
        return 2
