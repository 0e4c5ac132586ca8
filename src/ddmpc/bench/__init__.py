"""Benchmarks: ddmpc's controllers against each other and against external baselines,
timed in the same process on the same tasks."""

from ddmpc.bench.harness import run_bench

__all__ = ["run_bench"]
