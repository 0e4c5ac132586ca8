"""The benchmarks' Markdown tables: one printer for every suite."""

from __future__ import annotations

import sys

__all__ = ["print_table", "success_interval"]


def success_interval(successes: int, runs: int) -> tuple[float, float]:
    """The 95 % interval (Wilson's score interval, scipy's) of a success rate of ``successes`` in
    ``runs``: a bench's 20 runs that succeed 11 times say 34-74 %, and another variant's 13,
    43-82 %: the two cannot be told apart. (0, 1) without runs."""
    if runs <= 0:
        return 0.0, 1.0
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(runs)).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def print_table(title: str, rows: list[dict], columns) -> None:
    """Print ``### title`` and a Markdown table of ``rows``; ``columns`` ``[(header, format(row)), ...]``."""
    print(f"\n### {title}\n")
    print("| " + " | ".join(c[0] for c in columns) + " |")
    print("|" + "|".join("---" for _ in columns) + "|")
    for r in rows:
        print("| " + " | ".join(fmt(r) for _, fmt in columns) + " |")
    sys.stdout.flush()
