"""The benchmarks' Markdown tables: one printer for every suite."""

from __future__ import annotations

import sys

__all__ = ["print_table"]


def print_table(title: str, rows: list[dict], columns) -> None:
    """Print ``### title`` and a Markdown table of ``rows``; ``columns`` ``[(header, format(row)), ...]``."""
    print(f"\n### {title}\n")
    print("| " + " | ".join(c[0] for c in columns) + " |")
    print("|" + "|".join("---" for _ in columns) + "|")
    for r in rows:
        print("| " + " | ".join(fmt(r) for _, fmt in columns) + " |")
    sys.stdout.flush()
