"""The core's errors name fields (``batch.workers``); the command line shows its own options
(``--workers``) through one table."""

import pytest

from ddmpc.adapters.cli import _build_parser
from ddmpc.adapters.cli.options import _FLAGS, _flag_error
from ddmpc.config import load_scenario
from ddmpc.evaluation.batch import BatchConfig, ResultStore
from ddmpc.evaluation.perturb import perturb
from ddmpc.evaluation.study import check_vary
from ddmpc.perception import laser_from_options


def test_every_option_of_the_table_exists():
    parser = _build_parser()
    subs = next(a for a in parser._actions if a.dest == "command").choices
    options = {o for p in subs.values() for a in p._actions for o in a.option_strings}
    assert set(_FLAGS.values()) <= options


@pytest.mark.parametrize("call, option", [
    (lambda: laser_from_options("jackal", beams=1), "--lidar-beams"),
    (lambda: laser_from_options("jackal", range_m=0.05), "--lidar-range"),
    (lambda: laser_from_options("jackal", fov_deg=400), "--lidar-fov"),
    (lambda: laser_from_options("jackal", rate_hz=0.0), "--lidar-rate"),
    (lambda: laser_from_options("velodyne"), "--lidar"),
    (lambda: BatchConfig(workers=0), "--workers"),
    (lambda: BatchConfig(time_limit_s=0.0), "--run-time-limit"),
    (lambda: BatchConfig(retries=99), "--retries"),
    (lambda: BatchConfig(connect_timeout_s=0.5), "--scheduler-timeout"),
    (lambda: ResultStore("rows.txt"), "--out"),
    (lambda: perturb(load_scenario("sine"), "chaos", 0), "--perturb"),
    (lambda: check_vary("sine", [("w5", [1.0])]), "--vary"),
    (lambda: check_vary("sine", [("dt", [5.0])]), "--values"),
])
def test_core_errors_name_fields_and_the_cli_its_options(call, option):
    with pytest.raises(ValueError) as info:     # ConfigError is a ValueError
        call()
    assert not str(info.value).startswith("-"), info.value       # the core names its field
    assert _flag_error(info.value).startswith(f"{option}: "), _flag_error(info.value)


def test_a_field_inside_the_message_and_a_quoted_value():
    with pytest.raises(ValueError) as info:
        check_vary("sine", [("control-horizon", [5.0])], "nmpc-rti")
    assert _flag_error(info.value) == "--vary: control-horizon is the lifted MPC's; use --controller lmpc"
    # a value echoed back is not renamed, even where it spells a field; a file's fields stay
    assert _flag_error(ValueError("--perturb: got 'batch.out'")) == "--perturb: got 'batch.out'"
    assert _flag_error(ValueError("map.worlds.3.path: required")) == "map.worlds.3.path: required"
