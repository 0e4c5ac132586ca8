"""ROS map_server map files: a YAML file beside an image (PGM, PNG), as ``map_saver_cli``
(Nav2) and ``map_server`` write them after SLAM.

The YAML keys are map_server's: ``image`` (relative to the YAML file), ``resolution``
(m/pixel), ``origin`` ``[x, y, yaw]`` (the pose of the lower-left pixel; ddmpc's grids are
axis-aligned, so ``yaw`` must be 0), ``negate``, ``occupied_thresh``, ``free_thresh`` and
``mode`` (``trinary``, ``scale`` or ``raw``). A pixel's occupancy is ``p = (255 - v) / 255``
(``v / 255`` with ``negate``); above ``occupied_thresh`` it is an obstacle, below
``free_thresh`` free, between unknown. In ``raw`` mode the pixel value is the occupancy in
percent. Unknown cells are obstacles by default (a true world: the robot may not drive where
nobody has looked) or free (``unknown_occupied=False``: a prior map, the optimistic planner's
view).
"""

from __future__ import annotations

import math
from pathlib import Path
from tokenize import TokenError

import numpy as np

from ddmpc.inputs import check_document, read_input
from ddmpc.planning.grid import MAX_MAP_CELLS, MapError, OccupancyGrid, from_array, from_ascii, from_png, load_barn
from ddmpc.planning.movers import is_dynabarn_file, load_dynabarn

__all__ = ["load_map", "load_map_yaml", "save_map_yaml", "MAP_MODES"]

MAP_MODES = ("trinary", "scale", "raw")
#: a map YAML is a few lines; anything larger is not one
MAX_YAML_BYTES = 1_000_000


def _number(doc: dict, key: str, default=None, lo: float = -math.inf, hi: float = math.inf) -> float:
    value = doc.get(key, default)
    if value is None:
        raise MapError(f"map.{key}: required")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
        raise MapError(f"map.{key}: must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def load_map_yaml(path, unknown_occupied: bool = True) -> OccupancyGrid:
    """The grid of a map_server YAML file (see the module's description)."""
    import yaml
    from PIL import Image

    p = Path(path)
    text = read_input(p, "map", MAX_YAML_BYTES, MapError)
    try:
        doc = check_document(yaml.safe_load(text), "map", MapError)
    except (yaml.YAMLError, RecursionError) as exc:
        raise MapError(f"map: {str(p)!r} is not a readable map YAML file ({type(exc).__name__})") from None
    if not isinstance(doc, dict):
        raise MapError("map: a map YAML file holds a mapping with image, resolution and origin")
    image = doc.get("image")
    if not isinstance(image, str) or not image:
        raise MapError("map.image: required, the image file's name")
    resolution = _number(doc, "resolution", lo=1e-3, hi=100.0)
    origin = doc.get("origin")
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in origin)
            or max(abs(v) for v in origin[:2]) > 1e6):
        raise MapError(f"map.origin: must be [x, y, yaw], finite, |x|, |y| <= 1e6, got {origin!r}")
    if abs(origin[2]) > 1e-9:
        raise MapError(f"map.origin: yaw must be 0 (ddmpc's grids are axis-aligned), got {origin[2]!r}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1):
        raise MapError(f"map.negate: must be 0 or 1, got {negate!r}")
    occ_t = _number(doc, "occupied_thresh", 0.65, 0.0, 1.0)
    free_t = _number(doc, "free_thresh", 0.25, 0.0, 1.0)
    if free_t > occ_t:
        raise MapError(f"map.free_thresh: must be <= occupied_thresh ({occ_t:g}), got {free_t:g}")
    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise MapError(f"map.mode: must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    image_path = Path(image) if Path(image).is_absolute() else p.parent / image
    try:
        with Image.open(image_path) as img:
            if img.width * img.height > MAX_MAP_CELLS:
                raise MapError(f"map.image: a {img.width} x {img.height} image has more than {MAX_MAP_CELLS} cells")
            pixels = np.asarray(img.convert("L"), dtype=float)
    except MapError:
        raise
    except Exception as exc:   # PIL raises many types for a broken file
        raise MapError(f"map.image: {str(image_path)!r} is not a readable image ({type(exc).__name__})") from None
    if mode == "raw":
        occupied = pixels > 100.0 * occ_t       # values are percentages; above 100 is unknown
        unknown = pixels > 100.0
        occupied &= ~unknown
    else:
        prob = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
        occupied = prob > occ_t
        unknown = ~occupied & (prob >= free_t)
    if unknown_occupied:
        occupied = occupied | unknown
    return OccupancyGrid(occupied[::-1].T.copy(), resolution, np.array(origin[:2], dtype=float))


def save_map_yaml(grid: OccupancyGrid, path, unknown: np.ndarray | None = None) -> Path:
    """Write ``grid`` as ``path`` (YAML) and a PGM beside it, as ``map_saver_cli`` does
    (trinary: obstacles 0, free 254, ``unknown`` cells 205; thresholds 0.65 / 0.196, so that
    205 reads back as unknown)."""
    import yaml
    from PIL import Image

    p = Path(path)
    pixels = np.where(grid.occupied, 0, 254).astype(np.uint8)
    if unknown is not None:
        pixels[np.asarray(unknown, dtype=bool) & ~grid.occupied] = 205
    image = p.with_suffix(".pgm")
    Image.fromarray(pixels.T[::-1].copy(), mode="L").save(image)
    doc = {"image": image.name, "mode": "trinary", "resolution": float(grid.cell_size_m),
           "origin": [float(grid.origin_m[0]), float(grid.origin_m[1]), 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    p.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return p


def load_map(path, cell_size_m: float = 1.0, world: int | None = None, unknown_occupied: bool = True,
             option: str = "map"):
    """Load ``path`` by its extension: ``.txt``/``.map`` ASCII, ``.png`` image, ``.npy`` array,
    ``.yaml``/``.yml`` ROS map_server map (its own resolution; ``unknown_occupied`` says what
    its unknown cells are), ``.json`` BARN or DynaBARN file (needs ``world``; returns a :class:`BarnWorld`).
    Errors name ``option`` (what gave the file: ``map``, or a front end's own option or
    parameter) and the file's fields and ``world`` under its name: ``map.image``, ``map.world``
    for ``map``, ``prior-map.image`` for ``--prior-map``."""
    p = Path(path)
    if not p.exists():
        raise MapError(f"{option}: no such file {str(p)!r}")
    if not p.is_file():        # a FIFO blocks for ever; /dev/zero says it is empty and never ends
        raise MapError(f"{option}: {str(p)!r} is not a regular file")
    suffix = p.suffix.lower()
    try:
        if suffix == ".json":
            if is_dynabarn_file(p):
                return load_dynabarn(p, world)
            return load_barn(p, 0 if world is None else world)
        if suffix in (".yaml", ".yml"):
            return load_map_yaml(p, unknown_occupied)
        if suffix == ".png":
            return from_png(p, cell_size_m)
        if suffix == ".npy":
            # memory-mapped: a header claiming a huge shape is refused before anything is read
            return from_array(np.load(p, allow_pickle=False, mmap_mode="r"), cell_size_m)
        # a cell a character, and its line's end (CRLF): at most 3 bytes a cell
        return from_ascii(read_input(p, option, 3 * MAX_MAP_CELLS, MapError), cell_size_m)
    except MapError as exc:
        msg = str(exc)
        if msg.startswith("map"):      # a field of the file: named under the option's name
            raise MapError(option.lstrip("-") + msg[len("map"):]) from None
        raise
    except (UnicodeDecodeError, ValueError, OSError, EOFError, SyntaxError, OverflowError, TokenError) as exc:
        # (a .npy header numpy cannot tokenise, or whose shape overflows the memory map)
        raise MapError(f"{option}: cannot read {str(p)!r} as a {suffix or 'text'} map ({type(exc).__name__})") from None
