"""Fuzzing of ``ddmpc navigate`` and every map format it reads, and of the batch commands'
options: each case must exit 0 or 2 with one line naming the field, never a traceback or a
hang. Each fuzz test checks that it tried its cases (run with ``-s`` to see the counts, which
the docs quote; ``DDMPC_FUZZ_SCALE`` scales them, :mod:`tests.fuzz`)."""

import contextlib
import io
import json
import os
import string
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz import fuzz_cases, fuzz_scale
from tests.fuzz.cli import run_main

#: every case runs ddmpc navigate or a batch command: minutes in all; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

COUNTS = {"ascii": 0, "binary": 0, "png": 0, "npy": 0, "barn": 0, "yaml": 0, "options": 0, "drove": 0, "wrote": 0,
          "tracebacks": 0}


# The field a message may name: a map key, a command-line option, or the file itself.
FIELD_PREFIXES = ("map", "prior-map", "--", "start", "goal", "argument", "sweep", "tune", "scenario", "reference", "controller")


def run_cli(argv):
    rc, text = run_main(argv, COUNTS, "tracebacks")
    assert rc in (0, 2), (argv, text)
    if rc == 2:
        lines = [ln for ln in text.strip().splitlines() if ln]
        assert len(lines) == 1 and lines[0].startswith("ddmpc: error: "), text
        field = lines[0][len("ddmpc: error: "):]
        assert field.startswith(FIELD_PREFIXES), field       # names the field, not just "error"
    else:
        COUNTS["drove"] += argv[0] == "navigate"
    return rc, text


def navigate(path, *extra):
    # A short time limit bounds a valid map's run; the planner's grid is bounded by the loader.
    return run_cli(["navigate", "--map", str(path), "--time-limit", "1", "--quiet", *extra])


ascii_rows = st.lists(st.text(alphabet=".#SGx \t", min_size=0, max_size=12), min_size=0, max_size=10)


@fuzz_cases(COUNTS, "ascii", 150)
@given(rows=ascii_rows, cell=st.sampled_from(["1", "0.2", "0", "-1", "nan", "1e300"]))
def test_ascii_maps(tmp_path_factory, rows, cell):
    COUNTS["ascii"] += 1
    path = tmp_path_factory.mktemp("m") / "map.txt"
    path.write_text("\n".join(rows))
    navigate(path, "--cell-size", cell)


@fuzz_cases(COUNTS, "binary", 100)
@given(blob=st.binary(max_size=300), suffix=st.sampled_from([".txt", ".png", ".npy", ".json", ".map", ""]))
def test_binary_junk_in_every_format(tmp_path_factory, blob, suffix):
    COUNTS["binary"] += 1
    path = tmp_path_factory.mktemp("m") / f"map{suffix}"
    path.write_bytes(blob)
    navigate(path)


def png_bytes(width, height, color_type, bit_depth, pixels: bytes) -> bytes:
    """A PNG whose header claims ``width x height`` whatever the data holds."""
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(pixels)) + chunk(b"IEND", b"")


@fuzz_cases(COUNTS, "png", 100)
@given(size=st.tuples(st.integers(0, 40), st.integers(0, 40)) | st.sampled_from([(100_000, 100_000), (1, 10**7)]),
       mode=st.sampled_from(["1", "L", "LA", "RGB", "RGBA", "P", "I;16", "F"]), seed=st.integers(0, 2**16),
       raw=st.booleans())
def test_png_maps_of_odd_sizes_and_modes(tmp_path_factory, size, mode, seed, raw):
    COUNTS["png"] += 1
    path = tmp_path_factory.mktemp("m") / "map.png"
    w, h = size
    if raw or w * h == 0 or w * h > 10_000:
        path.write_bytes(png_bytes(w, h, 0, 8, bytes(seed % 251 for _ in range(64))))
    else:
        from PIL import Image

        rng = np.random.default_rng(seed)
        img = Image.fromarray((rng.random((h, w)) > 0.8).astype(np.uint8) * 255).convert(mode)
        img.save(path) if mode not in ("F", "I;16") else img.convert("L").save(path)
    navigate(path)


def npy_with_header(shape, descr="<f8") -> bytes:
    header = repr({"descr": descr, "fortran_order": False, "shape": tuple(shape)}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + b"\x00" * 64


@fuzz_cases(COUNTS, "npy", 100)
@given(shape=st.lists(st.integers(0, 30), min_size=0, max_size=3) | st.sampled_from([[10**6, 10**6], [2**40, 2]]),
       dtype=st.sampled_from(["bool", "uint8", "int64", "float64", "complex128", "U3", "S2", "datetime64[s]"]),
       lie=st.booleans())
def test_npy_maps_of_wrong_dtype_or_shape(tmp_path_factory, shape, dtype, lie):
    COUNTS["npy"] += 1
    path = tmp_path_factory.mktemp("m") / "map.npy"
    if lie or np.prod(shape, dtype=float) > 10_000:
        path.write_bytes(npy_with_header(shape))
    else:
        np.save(path, np.zeros(shape, dtype=dtype))
    navigate(path)


weird = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True),
                  st.text(max_size=5), st.lists(st.floats(-1e9, 1e9), max_size=4),
                  st.lists(st.lists(st.floats(allow_nan=True), max_size=3), max_size=5),
                  st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
BARN_OK = {"cylinder_radius": 0.075, "start_pose": [0.0, 0.0, 1.57], "goal": [0.0, 3.0], "goal_tolerance": 0.5,
           "time_limit_s": 10.0, "worlds": {"0": {"obstacles": [[0.6, 1.5], [-0.6, 1.5]], "path": [[0.0, 1.5]]}}}


# not all refusals: some fuzzed BARN files are valid, and navigate drives them (3 of the full 150)
@pytest.mark.fuzz_cases(COUNTS, "drove", 1 if fuzz_scale() >= 1 else 0)
@fuzz_cases(COUNTS, "barn", 150)
@given(top=st.dictionaries(st.sampled_from(list(BARN_OK)), weird, max_size=3),
       world=st.dictionaries(st.sampled_from(["obstacles", "path"]), weird, max_size=2),
       drop=st.sets(st.sampled_from(["cylinder_radius", "start_pose", "goal", "worlds", "obstacles", "path"]), max_size=2),
       huge=st.sampled_from([None, 10**5, 10**9]), index=st.sampled_from(["0", "1", "x"]))
def test_barn_json_with_missing_wrong_typed_or_huge_fields(tmp_path_factory, top, world, drop, huge, index):
    COUNTS["barn"] += 1
    data = json.loads(json.dumps(BARN_OK))
    data.update(top)
    if isinstance(data.get("worlds"), dict) and isinstance(data["worlds"].get("0"), dict):
        data["worlds"]["0"].update(world)
        for key in ("obstacles", "path"):
            if key in drop:
                data["worlds"]["0"].pop(key, None)
        if huge:
            data["worlds"]["0"]["obstacles"] = [[float(huge), 0.0]] if huge > 10**6 else [[0.0, 1.5]] * huge
    for key in drop & set(BARN_OK):
        data.pop(key, None)
    path = tmp_path_factory.mktemp("m") / "world.json"
    path.write_text(json.dumps(data))
    navigate(path, "--world", index) if index.isdigit() else navigate(path)
    # the same file as `bench nav --map`: its check before the bench starts, one line naming the option
    from ddmpc.adapters.cli.bench import check_barn_file
    from ddmpc.config import ConfigError

    try:
        check_barn_file(str(path), [int(index)] if index.isdigit() else None)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(("--map: map", "--worlds: ")), str(exc)


YAML_OK = {"image": "m.pgm", "resolution": 0.5, "origin": [0.0, 0.0, 0.0], "negate": 0, "occupied_thresh": 0.65,
           "free_thresh": 0.196, "mode": "trinary"}


@fuzz_cases(COUNTS, "yaml", 120)
@given(doc=st.dictionaries(st.sampled_from(list(YAML_OK)), weird, max_size=3),
       drop=st.sets(st.sampled_from(list(YAML_OK)), max_size=2),
       size=st.sampled_from([(1, 1), (3, 40), (12, 8), (0, 0)]), junk=st.booleans(), sensing=st.booleans())
def test_map_server_yaml_maps(tmp_path_factory, doc, drop, size, junk, sensing):
    """map_server YAML with wrong-typed, missing or huge fields and broken images, as --map
    and as --prior-map."""
    import yaml
    from PIL import Image

    COUNTS["yaml"] += 1
    folder = tmp_path_factory.mktemp("y")
    if junk or 0 in size:
        (folder / "m.pgm").write_bytes(b"P5 junk" * 3)
    else:
        pixels = np.full(size[::-1], 254, dtype=np.uint8)
        pixels[0, 0] = 0
        Image.fromarray(pixels, mode="L").save(folder / "m.pgm")
    data = dict(YAML_OK)
    data.update(doc)
    for key in drop:
        data.pop(key, None)
    path = folder / "map.yaml"
    try:
        path.write_text(yaml.safe_dump(data))
    except yaml.YAMLError:
        return
    if sensing:
        run_cli(["navigate", "--map", "examples/maps/rooms.txt", "--sensing", "lidar", "--prior-map", str(path),
                 "--time-limit", "1", "--quiet"])
    else:
        navigate(path, "--start", "0.25,0.25,0", "--goal", "1.25,0.25")


OPTION_VALUES = ["-1", "0", "1e9", "nan", "inf", "abc", "1,2", "3", "tcp://", "none", "all", "lmpc,nope", "sine",
                 "lidar", "jackal", "burger", "1.5,9.5,0.1", "9.35,5,0.2", "0,0,1e9", "examples/maps/rooms.txt",
                 "rows.txt", "x.jsonl", "nowhere.json:0-3", "examples/maps/rooms.txt:1-2",
                 "127.0.0.1:0", "host:port", "out.mcap", "w4", "horizon", "control-horizon", "1,10", "0.5,nan",
                 "mujoco", "kinematic", "run.gif", "odometry", "truth", "fixed", "measured",
                 "dynabarn", "1,1,0.5,0,0.3"]


# some fuzzed `worlds` command lines are valid, and write their worlds
@pytest.mark.fuzz_cases(COUNTS, "wrote", 1 if fuzz_scale() >= 1 else 0)
@fuzz_cases(COUNTS, "options", 120)
@given(argv=st.lists(st.one_of(st.sampled_from(["--runs", "--workers", "--controllers", "--perturb", "--seed",
                                                "--scheduler", "--compensate-delay", "--evaluations", "--controller",
                                                "--json", "--dt", "--horizon", "--hacks", "--start", "--goal", "--world",
                                                "--sensing", "--lidar", "--lidar-range", "--lidar-beams", "--lidar-fov",
                                                "--lidar-rate", "--prior-map", "--add-obstacle", "--no-replan",
                                                "--nav", "--resume", "--out", "--run-time-limit", "--retries",
                                                "--holdout", "--foxglove", "--realtime", "--bag", "--vary",
                                                "--localisation", "--latency", "--latency-s", "--tracking",
                                                "--add-mover", "--suite", "--command-delay", "--mover-lookahead",
                                                "--scheduler-timeout", "--values", "--seeds", "--plant", "--render",
                                                "--max-turn-rate", "--max-reverse-speed", "--map", "--count"]),
                               st.sampled_from(OPTION_VALUES), st.text(string.printable, max_size=5)), max_size=5),
       command=st.sampled_from(["sweep", "tune", "bench", "navigate", "study", "worlds"]))
def test_batch_and_navigate_options(tmp_path_factory, argv, command):
    """The options of sweep, tune, bench, navigate, study and worlds: parsing, then the checks
    sweep and tune run before a job starts (a valid combination stops there, so the fuzz never
    runs a sweep), navigate on a small map, and worlds writing a few worlds."""
    COUNTS["options"] += 1
    from ddmpc.adapters.cli import _build_parser

    head = {"sweep": ["sweep", "sine"], "tune": ["tune", "sine"], "bench": ["bench"],
            "navigate": ["navigate", "--map", "examples/maps/rooms.txt"],
            "study": ["study", "sine", "--vary", "w4", "--values", "1"],
            "worlds": ["worlds", "--out", "w.json", "--count", "2"]}[command]
    full = head + argv
    parser = _build_parser()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            parser.parse_args(full)
            parsed = True
        except SystemExit as exc:
            assert exc.code == 2
            parsed = False
    if not parsed:
        line = err.getvalue().strip()
        assert "\n" not in line and line.startswith(("ddmpc: error: argument ", "ddmpc: error: unrecognized arguments",
                                                      "ddmpc: error: the following arguments are required")), line
    elif command in ("navigate", "worlds"):
        # in a scratch folder: a valid --bag or --out writes its file there
        rooms = os.path.abspath("examples/maps/rooms.txt")
        here = os.getcwd()
        os.chdir(tmp_path_factory.mktemp("nav"))
        try:
            if command == "navigate":
                navigate(rooms, *argv)
            elif int(parser.parse_args(full).count) <= 5:      # a few worlds: 6 ms each
                COUNTS["wrote"] += run_cli(full)[0] == 0
        finally:
            os.chdir(here)
    elif command == "study":
        from ddmpc.adapters.cli import check_study_options
        from ddmpc.config import ConfigError

        try:
            check_study_options(parser.parse_args(full))
        except ConfigError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(FIELD_PREFIXES), str(exc)
    elif command in ("sweep", "tune"):
        # the checks each job runs before it starts: a ConfigError naming the option, or none
        from ddmpc.adapters.cli import check_batch_options
        from ddmpc.config import ConfigError

        try:
            check_batch_options(parser.parse_args(full))
        except ConfigError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(FIELD_PREFIXES), str(exc)

