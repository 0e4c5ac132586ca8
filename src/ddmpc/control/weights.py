"""Quadratic MPC weights, shared by the linear and nonlinear controllers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

__all__ = ["MpcWeights", "StageWeights", "MAX_WEIGHT"]

#: the largest weight: the condensed Hessian grows with q * N^2 dt^2, and at 1e300 it overflows
#: (DAQP's set-up fails); a million times the input weights is far past any useful tuning
MAX_WEIGHT = 1e6


def _check(name: str, values, size: int) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"controller.weights.{name}: must be {size} numbers, got {list(np.atleast_1d(values))}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_WEIGHT):
        raise ValueError(f"controller.weights.{name}: must be in [0, {MAX_WEIGHT:g}], got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class MpcWeights:
    """Diagonal weights of the tracking cost.

    q : ``(3,)`` on the state error ``[x_m, y_m, theta_rad]`` at stages 1..N-1 (the tutorial's W4).
    r : ``(2,)`` on ``u - u_ref`` (wheel speeds, m/s).
    r_delta : ``(2,)`` on the input change ``u_k - u_{k-1}`` (the tutorial's W3).
    q_e : ``(3,)`` on the terminal state error (stage N); defaults to ``q``.
    """

    q: tuple[float, float, float] = (10.0, 10.0, 1.0)
    r: tuple[float, float] = (0.1, 0.1)
    r_delta: tuple[float, float] = (0.0, 0.0)
    q_e: tuple[float, float, float] | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _check("q", self.q, 3))
        object.__setattr__(self, "r", _check("r", self.r, 2))
        object.__setattr__(self, "r_delta", _check("r_delta", self.r_delta, 2))
        object.__setattr__(self, "q_e", _check("q_e", self.q if self.q_e is None else self.q_e, 3))
        if sum(self.r) + sum(self.r_delta) <= 0 and not math.isinf(sum(self.q)):
            # With no input cost at all the condensed Hessian can be singular.
            object.__setattr__(self, "r", (1e-6, 1e-6))

    def as_vector(self) -> np.ndarray:
        """``(11,)`` = q, r, r_delta, q_e: the runtime weight parameter of the NMPC."""
        return np.array([*self.q, *self.r, *self.r_delta, *self.q_e])


@dataclass(frozen=True)
class StageWeights:
    """Stage-wise weights over a horizon of N steps.

    q : ``(N, 3)`` on the state error at stages 1..N (row N-1 is the terminal weight).
    r : ``(N, 2)`` on ``u_k - u_ref_k`` for inputs 0..N-1.
    r_delta : ``(N, 2)`` on ``u_k - u_{k-1}``.
    """

    q: np.ndarray
    r: np.ndarray
    r_delta: np.ndarray

    @classmethod
    def from_weights(cls, weights: MpcWeights, horizon: int) -> StageWeights:
        q = np.tile(weights.q, (horizon, 1))
        q[-1] = weights.q_e
        return cls(q, np.tile(weights.r, (horizon, 1)), np.tile(weights.r_delta, (horizon, 1)))

    def check(self, horizon: int) -> None:
        """Raise a ValueError naming the field if a shape or value is wrong."""
        if self.is_contiguous(horizon) and _all_nonnegative_and_finite(self.q, self.r, self.r_delta):
            return          # adaptive weights, every tick: one compiled call for the three
        for name, arr, cols in (("q", self.q, 3), ("r", self.r, 2), ("r_delta", self.r_delta, 2)):
            arr = np.asarray(arr, dtype=float)
            # one compiled pass (adaptive weights are checked every tick: numpy's min and max
            # cost 12 us a tick for the three)
            if arr.shape != (horizon, cols) or not _nonnegative_and_finite(np.ascontiguousarray(arr)):
                raise ValueError(f"controller.weights.{name}: must be ({horizon}, {cols}) finite values >= 0")

    def is_contiguous(self, horizon: int) -> bool:
        """Are the three C-contiguous float64 arrays of the shapes for ``horizon`` (what a
        controller keeps as they are)?"""
        return all(isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous and a.shape == (horizon, cols)
                   for a, cols in ((self.q, 3), (self.r, 2), (self.r_delta, 2)))


@nb.njit(cache=True)
def _all_nonnegative_and_finite(q, r, r_delta) -> bool:
    return _nonnegative_and_finite(q) and _nonnegative_and_finite(r) and _nonnegative_and_finite(r_delta)


@nb.njit(cache=True)
def _nonnegative_and_finite(a) -> bool:
    """Every value of the 2-D array ``a`` finite and >= 0 (a NaN fails ``v >= 0``)."""
    for v in a.flat:
        if not (v >= 0.0 and v < math.inf):
            return False
    return True
