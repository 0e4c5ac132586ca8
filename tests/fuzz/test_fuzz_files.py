"""Hostile files and sizes, each case found by a stranger's fuzzing of the command line: every
one ends with exit code 2 and one line naming the field or option, in well under the time and
memory the unguarded path took (a hang, a 4-22 GB allocation, or a traceback)."""

import json
import os
import subprocess
import sys
import time

import pytest

from tests.fuzz.cli import run_main

COUNTS = {"crashes": 0}


def _fails_naming(argv, expected: str, limit_s: float = 20.0) -> str:
    t0 = time.perf_counter()
    rc, err = run_main(argv, COUNTS, "crashes")
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and expected in lines[0], (rc, err[-500:])
    assert time.perf_counter() - t0 < limit_s
    return lines[0]


def _scenario(tmp_path, text: str, name: str = "s.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


BIG = "1" + "0" * 400          # parses exactly in YAML and JSON; float() of it overflows


@pytest.mark.parametrize("text, expected", [
    (f"reference: {{type: sine, amplitude_m: {BIG}}}\n", "reference.amplitude_m: 1000"),
    (f"controller: {{horizon: {BIG}}}\n", "controller.horizon: 1000"),
    (f"seed: {BIG}\n", "seed: 1000"),
    # a description of nine nested aliases is 9^9 strings once str()-ed: 4 GB, 50 s
    ("reference: {type: sine}\ndescription: [&a [x, x, x, x, x, x, x, x, x], "
     + ", ".join(f"&{b} [{', '.join(['*' + a] * 9)}]" for a, b in zip("abcdefg", "bcdefgh"))
     + ", [" + ", ".join(["*h"] * 9) + "]]\n", "description: must be text"),
    ("reference: {type: sine}\ndescription: [1, 2]\n", "description: must be text"),
    ("x: " + "[" * 5000 + "]" * 5000 + "\n", "scenario: nested too deeply"),        # the parser's recursion
    ("reference: {type: sine, center: " + "[" * 40 + "]" * 40 + "}\n", "reference.center[0]"),   # 32 levels at most
    ("reference: {type: waypoints, points: [[-1000000, -1000000], [1000000, 1000000]]}\n",
     "reference.points: the path is at least"),
    ("reference: {type: sine}\ncontroller: {type: nmpc-ss, horizon: 1000}\n", "controller.horizon: must be <= 200"),
])
def test_a_hostile_scenario_is_refused_naming_the_field(tmp_path, text, expected):
    _fails_naming(["run", _scenario(tmp_path, text), "--quiet"], expected)


def test_special_files_are_not_read(tmp_path):
    """/dev/zero reports a size of 0 and never ends; a FIFO blocks for ever."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    _fails_naming(["run", str(fifo), "--quiet"], "is not a regular file")
    _fails_naming(["run", "/dev/zero", "--quiet"], "scenario: '/dev/zero' is not a regular file")
    _fails_naming(["navigate", "--map", "/dev/zero", "--quiet"], "'/dev/zero' is not a regular file")
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    _fails_naming(["navigate", "--map", str(link), "--quiet"], "is not a regular file")
    csv_zero = _scenario(tmp_path, "reference: {type: csv, file: /dev/zero}\n")
    _fails_naming(["run", csv_zero, "--quiet"], "reference.file: '/dev/zero' is not a regular file")


def _barn(tmp_path, **fields) -> str:
    world = {"obstacles": [[2.0, 2.0]], "path": [[1.0, 1.0]]}
    data = {"cylinder_radius": 0.075, "start_pose": [0.0, 0.0, 0.0], "goal": [4.0, 4.0], "worlds": {"0": world}}
    data.update(fields)
    path = tmp_path / "barn.json"
    path.write_text(json.dumps(data).replace('"BIG"', BIG))
    return str(path)


def test_hostile_barn_files_are_refused_naming_the_field(tmp_path):
    _fails_naming(["navigate", "--map", _barn(tmp_path, cylinder_radius="BIG"), "--quiet"],
                  "holds an integer of 401 digits, too large a number")
    # 2000 cylinders of 100 m: 3e10 cells to raster, minutes (the bound is on the work, not the file)
    many = {"0": {"obstacles": [[float(i % 50), float(i // 50)] for i in range(2000)], "path": [[1.0, 1.0]]}}
    _fails_naming(["navigate", "--map", _barn(tmp_path, cylinder_radius=100, worlds=many), "--quiet"],
                  "map.obstacles: 2000 cylinders of radius 100 m would raster")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    _fails_naming(["navigate", "--map", str(deep), "--quiet"], "is not a BARN-format JSON file")
    _fails_naming(["sweep", "--nav", f"{_barn(tmp_path)}:0-99999999999", "--workers", "1", "--quiet"],
                  "--nav: WORLDS must be an increasing range of at most 100000")


def _dynabarn(tmp_path, world_changes=None, mover_changes=None) -> str:
    world = {"index": 300, "start": [11, 0, 3.14], "goal": [-9, 0], "walls": [{"center": [-10, 0], "size": [0.5, 20]}],
             "movers": [{"radius_m": 0.5, "period_s": 10.0, "keyframes": [[0, 0, 5], [5, 1, 5]]}]}
    world.update(world_changes or {})
    world["movers"][0].update(mover_changes or {})
    path = tmp_path / "dyna.json"
    path.write_text(json.dumps({"worlds": [world]}).replace('"BIG"', BIG))
    return str(path)


@pytest.mark.parametrize("world, mover, expected", [
    ({"index": [300]}, None, "map.worlds[0].index: each world must be a mapping with an integer index"),
    ({"index": None}, None, "map.worlds[0].index"),
    ({"index": "BIG"}, None, "holds an integer of 401 digits"),
    (None, {"radius_m": "BIG"}, "holds an integer of 401 digits"),
    (None, {"keyframes": "abc"}, "map.worlds[300].movers[0].keyframes: must be 1 to"),
    (None, {"keyframes": [[0, 0, 0], [1, 1]]}, "map.worlds[300].movers[0].keyframes: must be triples of numbers"),
    # one long list among many movers: the dense tables would be 22 GB
    (None, {"keyframes": [[float(t), 0.0, 0.0] for t in range(20_000)], "period_s": 1e5},
     "map.worlds[300].movers[0].keyframes: must be 1 to 10000"),
])
def test_hostile_dynabarn_files_are_refused_naming_the_field(tmp_path, world, mover, expected):
    _fails_naming(["navigate", "--map", _dynabarn(tmp_path, world, mover), "--quiet"], expected)


@pytest.mark.parametrize("option, value, expected", [
    ("--plot", "out.xyz", "--plot: must end in .png"),
    ("--plot", "{tmp}", "--plot: must end in"),            # a directory: it wrote {tmp}.png
    ("--animate", "out.png", "--animate: must end in .gif"),
    ("--bag", "out.bag", "--bag: must end in .mcap"),
    ("--json", "{tmp}", "--json: '{tmp}' is a directory"),
    ("--json", "{file}/x.json", "--json: '{file}' is not a directory"),
])
def test_an_output_that_cannot_be_written_is_refused_before_the_run(tmp_path, option, value, expected):
    """Checked before the run starts (the run here would take minutes: 1e5 steps), not after it."""
    (tmp_path / "f").write_text("")
    fill = {"tmp": str(tmp_path), "file": str(tmp_path / "f")}
    _fails_naming(["run", "sine", "--duration", "10000", "--dt", "0.1", "--quiet", option, value.format(**fill)],
                  expected.format(**fill), limit_s=5.0)


def test_a_reader_that_stops_reading_is_no_error():
    """``ddmpc list | head -1``: the reader's choice; exit 0, no broken-pipe message."""
    proc = subprocess.Popen([sys.executable, "-m", "ddmpc", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0 and b"Broken pipe" not in err, err


@pytest.mark.parametrize("name, content", [("bad.csv", b"\xff\xea,\n1,2\n"), ("bad.jsonl", b"{x}\n"),
                                           ("deep.jsonl", b"[" * 100_000 + b"]" * 100_000 + b"\n")])
def test_resuming_from_an_output_this_engine_did_not_write_is_refused_naming_it(tmp_path, name, content):
    out = tmp_path / name
    out.write_bytes(content)
    _fails_naming(["sweep", "line", "--controllers", "lmpc", "--runs", "1", "--quiet", "--out", str(out), "--resume"],
                  f"--out: '{out}' is not an output of this engine to resume from")


def test_a_parquet_output_is_a_folder_and_resumes(tmp_path):
    """The output check refuses a directory for every option but a parquet --out, which is one."""
    out = str(tmp_path / "rows.parquet")
    argv = ["sweep", "line", "--controllers", "lmpc", "--runs", "2", "--quiet", "--out", out]
    assert run_main(argv, COUNTS, "crashes")[0] == 0
    assert run_main([*argv, "--resume"], COUNTS, "crashes")[0] == 0


def test_a_path_that_doubles_back_is_a_reference_and_a_huge_csv_value_is_refused(tmp_path):
    back = _scenario(tmp_path, "reference: {type: waypoints, points: [[0, 0], [1, 0], [0, 0]], speed_mps: 0.1}\n")
    assert run_main(["run", back, "--duration", "2", "--quiet"], COUNTS, "crashes")[0] == 0
    (tmp_path / "ref.csv").write_text("0,0,0\n1,1e300,0\n2,2,0\n")
    csv_big = _scenario(tmp_path, "reference: {type: csv, file: ref.csv}\n", "c.yaml")
    _fails_naming(["run", csv_big, "--quiet"], "reference.file: line 2: t within")


def test_a_byte_order_mark_is_not_part_of_a_file_and_the_longest_line_is_a_line(tmp_path):
    """A UTF-8 BOM (some editors write one) before a JSON map, as before a YAML scenario; and a
    line of the schema's longest length_m (10 km) is within the path bound, not 1e-9 over it."""
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + open(_barn(tmp_path), "rb").read())
    from ddmpc.planning import load_map

    assert load_map(path, world=0).start_pose.shape == (3,)
    # (slow and turned: the fuzzer's case, whose sampled length came out 10 km plus round-off)
    line = _scenario(tmp_path, "reference: {type: line, speed_mps: 0.0001, length_m: 10000, heading_rad: 1000}\n",
                     "line.yaml")
    assert run_main(["run", line, "--duration", "1", "--quiet"], COUNTS, "crashes")[0] == 0
