"""Computation costs time: a command takes effect only after the time it took to compute.

A robot's computer measures its pose at a tick, computes for a while, and only then sends the
command; meanwhile the wheels keep the previous one. :class:`LatencyConfig` says how long that
while is in the simulator (the wall time the computation took, a stated constant, or nothing),
and :class:`CommandSchedule` turns each tick's command and its latency into the commands that
drive the wheels within each tick, as ``(start_offset_s, command)`` segments.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["LatencyConfig", "CommandSchedule", "LATENCY_MODES", "MAX_LATENCY_S"]

LATENCY_MODES = ("measured", "fixed", "none")
#: the longest latency a configuration may state (s)
MAX_LATENCY_S = 10.0


@dataclass(frozen=True)
class LatencyConfig:
    """How long a tick's computation delays its command.

    mode : 'measured' (the wall time the tick's computation took: honest, but it depends on the
        machine and its load), 'fixed' (``fixed_s`` every tick: deterministic, for tests and
        reproducible benchmarks) or 'none' (the command acts at the tick it was computed for, as
        if computing took no time).
    fixed_s : the latency of the 'fixed' mode (s), in [0, :data:`MAX_LATENCY_S`].
    """

    mode: str = "none"
    fixed_s: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in LATENCY_MODES:
            raise ValueError(f"latency.mode: must be one of {', '.join(LATENCY_MODES)}, got {self.mode!r}")
        if not (isinstance(self.fixed_s, (int, float)) and math.isfinite(self.fixed_s)
                and 0.0 <= self.fixed_s <= MAX_LATENCY_S):
            raise ValueError(f"latency.fixed_s: must be in [0, {MAX_LATENCY_S:g}] s, got {self.fixed_s!r}")
        if self.mode != "fixed" and self.fixed_s != 0.0:
            raise ValueError(f"latency.fixed_s: is the 'fixed' mode's latency; the mode is {self.mode!r}")

    def latency_s(self, compute_s: float) -> float:
        """The latency (s) of a command whose computation took ``compute_s`` of wall time."""
        if self.mode == "measured":
            return max(0.0, float(compute_s))
        return float(self.fixed_s) if self.mode == "fixed" else 0.0


class CommandSchedule:
    """The commands computed so far, each waiting for its time to take effect.

    :meth:`push` the command of the tick at ``t_s`` with its latency; :meth:`segments` gives
    the commands driving the wheels over the tick ``[t_s, t_s + dt_s)``. Commands take effect
    in the order they were computed: a computer works through its ticks one after another, so
    a quick computation cannot overtake a slow one before it (its effect time is at least its
    predecessor's). Before the first command takes effect the wheels are commanded zero.
    """

    def __init__(self, dt_s: float) -> None:
        self.dt_s = float(dt_s)
        self.reset()

    def reset(self) -> None:
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._last_effect_s = -math.inf
        #: the command on the wheels now (the last one that took effect)
        self.current = np.zeros(2)

    def push(self, t_s: float, command, latency_s: float) -> float:
        """Queue ``command`` ``(2,)`` computed for the tick at ``t_s`` (s) with ``latency_s``;
        returns the latency it is applied with (s): ``latency_s``, or more where it waits for
        the command before it."""
        effect_s = max(t_s + latency_s, self._last_effect_s)
        self._last_effect_s = effect_s
        self._pending.append((effect_s, np.array(command, dtype=float)))
        return effect_s - t_s

    def segments(self, t_s: float) -> list[tuple[float, np.ndarray]]:
        """The commands over the tick from ``t_s`` (s): ``(offset_s, command)`` pairs, offsets
        increasing from 0 and below ``dt_s``, each command in effect until the next offset
        (the last one to the tick's end). Commands that take effect in this tick leave the
        queue."""
        # an effect time within a nanosecond of the tick's end belongs to the next tick (no sliver
        # segments from rounding: 3 ticks of 0.05 s are 0.15 s)
        end_s = t_s + self.dt_s - 1e-9
        out = [(0.0, self.current)]
        while self._pending and self._pending[0][0] < end_s:
            effect_s, command = self._pending.popleft()
            offset = max(0.0, effect_s - t_s)
            if offset - out[-1][0] <= 1e-9:     # at the same instant as the one before: it replaces it
                out[-1] = (out[-1][0], command)
            else:
                out.append((offset, command))
            self.current = command
        return out
