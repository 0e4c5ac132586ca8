"""MkDocs hook: results tables rendered from committed ``ddmpc bench ... --json`` output, so a
page cannot disagree with the run it reports.

A page line ``<!-- ddmpc-results: results/data/NAME.json -->`` (relative to ``docs/``) is
replaced by that run's tables, its command, date and machine. Suites known here: the DynaBARN
suite (``ddmpc bench nav --suite dynabarn``)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from ddmpc.bench.tables import success_interval

PATTERN = re.compile(r"<!-- ddmpc-results: (\S+) -->")


def _meta(meta: dict) -> str:
    m = meta.get("machine", {})
    machine = f"{m.get('cpu', '?')}, Python {m.get('python', '?')}" if isinstance(m, dict) else str(m)
    wall = meta.get("wall_time_s")
    return (f"`{meta.get('command', 'ddmpc bench')}`, {meta.get('date', '?')}, {machine}"
            + (f", {wall:.0f} s" if isinstance(wall, (int, float)) else ""))


def _num(v, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def dynabarn_tables(data: dict) -> str:
    """The per-level table of both runs (tracked, ablation), the tracker's errors, the cost."""
    d = data["dynabarn"]
    lines = [f"Run: {_meta(data.get('meta', {}))}.", "",
             "| movers | level | runs | success (95 % interval) | collisions | timeouts | mean score (max 0.5) "
             "| mean time (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for key, label in (("tracked", "tracked, predicted"), ("static", "static returns (ablation)")):
        for level, r in d[key]["levels"].items():
            runs = r.get("runs", r["worlds"])          # output before seeds: a run per world
            lo, hi = r.get("success_interval") or success_interval(round(r["success_rate"] * runs), runs)
            lines.append(f"| {label} | {level} | {runs} | {r['success_rate']:.0%} ({lo:.0%}-{hi:.0%}) | {r['collisions']} | "
                         f"{r['timeouts']} | {r['mean_score']:.3f} | {_num(r['mean_time_s'], '.1f')} |")
    t = d["tracker"]
    lines += ["", "Tracker against the true movers (medians over the worlds of each run's median and p95): "
              f"position {_num(t['position_error_m_median'], '.3f')} m (p95 {_num(t['position_error_m_p95'], '.3f')} m), "
              f"velocity {_num(t['velocity_error_mps_median'], '.3f')} m/s "
              f"(p95 {_num(t['velocity_error_mps_p95'], '.3f')} m/s). Sensing tick (the map update, the tracker in "
              f"it; medians of the runs' medians): tracked {t['map_update_ms_tracked']:.2f} ms, the ablation's runs "
              f"{t['map_update_ms_static']:.2f} ms ({_num(t['sensing_tick_ratio'], '.2f')}x; other drives)"
              + (f"; on the same scans, with the tracker against the map's fold alone, "
                 f"{_num(t['sensing_tick_ratio_same_scans'], '.2f')}x" if t.get("sensing_tick_ratio_same_scans") else "")
              + "."]
    failed = [r["world"] for r in d["tracked"]["runs"] if not r["success"]]
    if failed:
        lines += ["", f"Worlds failed with tracking: {', '.join(map(str, failed))}."]
    return "\n".join(lines)


RENDERERS = {"dynabarn": dynabarn_tables}


def render(path: Path) -> str:
    data = json.loads(path.read_text(encoding="utf-8"))
    for key, fn in RENDERERS.items():
        if key in data:
            return fn(data)
    raise ValueError(f"{path}: no results renderer for its keys {sorted(data)[:5]}")


def on_page_markdown(markdown: str, page, config, files) -> str:
    docs = Path(config["docs_dir"])
    return PATTERN.sub(lambda m: render(docs / m.group(1)), markdown)
