"""The options every subcommand shares: argparse types with bounds, the live view, JSON output,
and the names of the core's fields as the command line's options."""

from __future__ import annotations

import argparse
import gc
import math
import os
import re
import sys
from pathlib import Path

from ddmpc.config import ConfigError

#: the names ``--controller`` and ``--robot`` accept, written out here because the parser is built
#: for every command: ``ddmpc.control.registry`` imports every controller (CasADi for the NMPC) and
#: ``ddmpc.model`` numpy. tests/test_startup.py checks they are the registry's and the presets'.
CONTROLLER_NAMES = ("lmpc", "lmpc-unconstrained", "nmpc-ms", "nmpc-ss", "nmpc-rti", "pure-pursuit")
ROBOT_NAMES = ("burger", "waffle", "jackal", "tiago")


# --- start-up: the collector ----------------------------------------------------------------
# Starting a command imports numpy and numba and loads the numba kernels: some 100,000 objects that
# live as long as the process. Python's collector, run every 700 new objects, walks them again and
# again while they are made, and the interpreter's teardown walks them once more: 0.5 s of the 1.6 s
# of a fresh `ddmpc run sine --duration 1` on the reference machine (docs/how-to/benchmarks.md).
# So main() turns the collector off until the command is set up (_end_startup); in its own process
# (no argv given: the console script, python -m) it then freezes what exists (gc.freeze: never
# examined again; it was going to live until exit anyway) before turning the collector back on,
# and freezes again at the end, before the teardown. Called in-process (the tests) the collector
# is only paused, and nothing is frozen, so nothing the caller makes later is kept from collection.
_startup = {"paused": False, "freeze": False}


def _begin_startup(own_process: bool) -> None:
    if gc.isenabled():            # a caller that turned it off keeps it off
        gc.disable()
        _startup.update(paused=True, freeze=own_process)


def _end_startup() -> None:
    """The command is set up (imports done, kernels loaded): the collector back on. Idempotent."""
    if _startup["paused"]:
        _startup["paused"] = False
        if _startup["freeze"]:
            gc.freeze()
        gc.enable()


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        # an argument may hold a line break; the message stays one line
        one_line = message.replace("\r", "\\r").replace("\n", "\\n")
        sys.stderr.write(f"ddmpc: error: {one_line}\n")
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"must be in [1, 1000], got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _float_in(lo: float, hi: float):
    """A number in ``[lo, hi]``: every size a user can set has a bound."""
    def parse(text: str) -> float:
        value = _positive_float(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text!r}")
        return value

    return parse


def _int_in(lo: int, hi: int):
    """An integer in ``[lo, hi]``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value

    return parse


def _floats(count: int):
    def parse(text: str) -> list[float]:
        parts = text.split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {count} comma-separated numbers, got {text!r}") from None
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"must be {count} comma-separated finite numbers, got {text!r}")
        return values

    return parse


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _live_options(parser) -> None:
    parser.add_argument("--foxglove", metavar="[HOST:]PORT", help="stream the run live to Foxglove (a WebSocket "
                        "server, 127.0.0.1 unless HOST is given; needs the 'live' extra)")
    parser.add_argument("--realtime", action="store_true", help="pace the run at wall-clock speed (to watch it)")


def _live_view(args, dt_s: float, **kwargs):
    """The live view the options ask for, or None."""
    if args.realtime and not args.foxglove:
        raise ConfigError("--realtime: needs --foxglove (there is nothing to watch otherwise)")
    if not args.foxglove:
        return None
    try:
        from ddmpc.adapters.live import LiveView, parse_address
    except ImportError:
        raise ConfigError("--foxglove: needs the 'live' extra (pip install 'ddmpc[live]')") from None
    try:
        parse_address(args.foxglove)
    except ValueError as exc:                 # names the option already
        raise ConfigError(str(exc)) from None
    try:
        return LiveView(args.foxglove, dt_s, realtime=args.realtime, **kwargs)
    except (RuntimeError, OSError) as exc:    # e.g. the port in use
        raise ConfigError(f"--foxglove: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def _seconds_in(lo: float, hi: float):
    """A number of seconds in ``[lo, hi]``, zero allowed where ``lo`` is."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text!r}")
        return value

    return parse


def _latency_options(parser, default: str) -> None:
    """``--latency`` and ``--latency-s``: how long computing a command delays it in the simulator."""
    parser.add_argument("--latency", default=default, choices=["measured", "fixed", "none"],
                        help="when a computed command takes effect in the simulator: measured (after the wall time "
                             "its computation took), fixed (after --latency-s), none (at once, as if computing "
                             f"took no time); default {default}")
    parser.add_argument("--latency-s", type=_seconds_in(0.0, 10.0), metavar="S",
                        help="with --latency fixed: the latency (s)")


def _latency_config(args):
    """The :class:`~ddmpc.sim.LatencyConfig` of ``--latency`` / ``--latency-s``."""
    from ddmpc.sim import LatencyConfig

    if args.latency == "fixed" and args.latency_s is None:
        raise ConfigError("--latency-s: needed with --latency fixed (the latency, s)")
    if args.latency != "fixed" and args.latency_s is not None:
        raise ConfigError("--latency-s: needs --latency fixed")
    try:
        return LatencyConfig(mode=args.latency, fixed_s=args.latency_s or 0.0)
    except ValueError as exc:
        raise ConfigError(_flag_error(exc)) from None


def _json_ready(obj):
    """JSON has no NaN or inf: write them as null."""
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


#: the figure formats ``--plot`` writes (matplotlib's, by the file's suffix) and what the others take
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".webp", ".tif", ".tiff")
OUTPUT_SUFFIXES = {"plot": PLOT_SUFFIXES, "animate": (".gif",), "render": (".gif",), "bag": (".mcap",)}


def _check_outputs(args) -> None:
    """Every output option of ``args`` (``--plot``, ``--animate``, ``--render``, ``--bag``,
    ``--json``, ``--out``) checked before the command runs, not after a long run: a suffix of its
    kind, not a directory, and a folder that is (or can be made) writable. ConfigError naming the option."""
    for name in ("plot", "animate", "render", "bag", "json", "out"):
        value = getattr(args, name, None)
        if not isinstance(value, str) or value == "-":
            continue
        flag, p = f"--{name}", Path(value)
        suffixes = OUTPUT_SUFFIXES.get(name)
        if suffixes is not None and p.suffix.lower() not in suffixes:
            raise ConfigError(f"{flag}: must end in {', '.join(suffixes)}, got {value!r}")
        if p.is_dir() and not (name == "out" and p.suffix.lower() == ".parquet"):     # parquet: a folder of parts
            raise ConfigError(f"{flag}: {value!r} is a directory")
        parent = p.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent          # made when the file is written
        if not parent.is_dir():
            raise ConfigError(f"{flag}: {str(parent)!r} is not a directory")
        if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
            raise ConfigError(f"{flag}: cannot write {value!r} (permission denied)")


def _ensure_parent(path: str) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)


def _write(path: str, text: str) -> None:
    _ensure_parent(path)
    Path(path).write_text(text + "\n", encoding="utf-8")


def _check_scheduler(address: str | None) -> None:
    if address and not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ConfigError(f"--scheduler: must be an address like tcp://HOST:PORT, got {address!r}")


#: the core's field paths (config fields, function arguments) and the options that set them:
#: the core's errors name the field, the command line shows its own option instead
_FLAGS = {
    # navigate
    "navigation.controller": "--controller", "navigation.hacks": "--hacks", "navigation.horizon": "--horizon",
    "navigation.dt_s": "--dt", "navigation.time_limit_s": "--time-limit", "sensing.mode": "--sensing",
    "map.world": "--world", "prior-map.world": "--world", "laser.preset": "--lidar",
    "laser.range_max_m": "--lidar-range", "laser.beams": "--lidar-beams", "laser.fov": "--lidar-fov",
    "laser.rate_hz": "--lidar-rate", "latency.mode": "--latency", "latency.fixed_s": "--latency-s",
    "navigation.command_delay_s": "--command-delay",
    "navigation.mover_lookahead_s": "--mover-lookahead",
    "navigation.model_max_turn_rate_radps": "--max-turn-rate",
    "navigation.max_reverse_speed_mps": "--max-reverse-speed",
    # worlds
    "worlds.count": "--count", "worlds.seed": "--seed",
    # sweep, tune, study
    "batch.workers": "--workers", "batch.time_limit_s": "--run-time-limit", "batch.retries": "--retries",
    "batch.out": "--out", "batch.connect_timeout_s": "--scheduler-timeout", "perturb.set_name": "--perturb",
    "study.vary": "--vary", "study.values": "--values", "study.controller": "--controller",
}
# a field path as a whole word, or a quoted text (a value echoed back), which is left as it is;
# compiled by re at the first error, not at start-up
_FIELD_PATTERN = (r"'[^']*'|\"[^\"]*\"|(?<![\w.-])(" + "|".join(map(re.escape, sorted(_FLAGS, key=len, reverse=True)))
                  + r")(?![\w.-])")


def _flag_error(exc: Exception) -> str:
    """A core error with the field paths it names (``navigation.horizon: ...``, ``... use
    study.controller lmpc``) named as the options that set them."""
    return re.sub(_FIELD_PATTERN, lambda m: _FLAGS[m.group(1)] if m.group(1) else m.group(0), str(exc))
