"""``ddmpc study``: the tutorial's observations from real runs, one row per value."""

import pytest

pytest.importorskip("distributed")

from ddmpc.adapters.cli import main  # noqa: E402
from ddmpc.config import load_scenario  # noqa: E402
from ddmpc.evaluation.study import apply_setting, study, summarise_study  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def test_a_higher_tracking_weight_tracks_closer_at_more_effort():
    """W4 x 10 on the tutorial's reference: the steady tracking error falls and the control
    effort and input change rise (the tutorial's first observation), from real runs."""
    rows = study("tutorial", [("w4", [0.1, 10.0])], workers=2, progress=False)
    low, high = summarise_study(rows, ["w4"])
    assert (low["w4"], high["w4"]) == (0.1, 10.0) and low["runs"] == high["runs"] == 1
    assert high["late_rms_tracking_error_m"] < 0.1 * low["late_rms_tracking_error_m"]
    assert high["control_effort"] > low["control_effort"]
    assert high["rms_input_change_mps"] > low["rms_input_change_mps"]


def test_settings_reach_the_controller_and_are_bounded():
    base = load_scenario("sine")
    assert apply_setting(base, "w4", 10.0).controller["weights"]["q"] == [100.0, 100.0, 10.0]
    assert apply_setting(base, "w3", 2.0).controller["weights"]["r_delta"] == [0.2, 0.2]    # 2 x R: sine has none
    assert apply_setting(base, "horizon", 35).controller["horizon"] == 35
    assert apply_setting(base, "dt", 0.05).dt_s == 0.05
    with pytest.raises(ValueError, match="^study.values: horizon takes whole numbers"):
        apply_setting(base, "horizon", 2.5)
    with pytest.raises(ValueError, match="^study.values: w4 takes scale factors"):
        apply_setting(base, "w4", 1e9)


@pytest.mark.parametrize("argv, expected", [
    (["study", "sine", "--vary", "w5", "--values", "1"], "--vary: must be one of"),
    (["study", "sine", "--vary", "w4", "--values", "1,x"], "--values: a comma list of numbers"),
    (["study", "sine", "--vary", "w4", "--vary", "w3", "--values", "1"], "--values: one --values for each --vary"),
    (["study", "sine", "--vary", "horizon", "--values", "0"], "--values: horizon takes whole numbers"),
    (["study", "sine", "--vary", "control-horizon", "--values", "5", "--controller", "nmpc-rti"],
     "--vary: control-horizon is the lifted MPC's"),
    (["study", "sine", "--vary", "w4", "--values", ",".join(["1"] * 51)], "--values: 1 to 50 values"),
    (["study", "sine", "--vary", "w4", "--values", "1", "--perturb", "chaos"], "--perturb: must be one of"),
])
def test_study_cli_bad_input(argv, expected, capsys):
    assert main(argv + ["--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err


def test_two_settings_give_one_row_per_pair_and_a_heat_map(tmp_path):
    out = tmp_path / "heat.png"
    assert main(["study", "line", "--vary", "w4", "--values", "0.1,10", "--vary", "horizon", "--values", "5,20",
                 "--plot", str(out), "--json", str(tmp_path / "s.json"), "--quiet"]) == 0
    import json

    summary = json.loads((tmp_path / "s.json").read_text())["summary"]
    assert sorted((r["w4"], r["horizon"]) for r in summary) == [(0.1, 5), (0.1, 20), (10.0, 5), (10.0, 20)]
    # both settings reach the runs: each changes the (deterministic) tracking error
    err = {(r["w4"], r["horizon"]): r["late_rms_tracking_error_m"] for r in summary}
    assert err[(0.1, 5)] != err[(0.1, 20)] and err[(0.1, 20)] != err[(10.0, 20)]
    assert out.stat().st_size > 20_000
