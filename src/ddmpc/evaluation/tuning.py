"""Weight tuning: search a controller's weights over a set of scenarios with SciPy.

The search runs over ``log10`` of four weights - the position weight (x and y), the heading
weight, the input weight R and the input-change weight Rd - with SciPy's Nelder-Mead (a
derivative-free method suited to a noisy-free but non-smooth closed-loop cost). The cost is
the mean over the scenarios of the RMS cross-track error plus ``jerk_weight`` x the RMS
angular jerk, so smoother tracking is preferred at equal accuracy. Every evaluation is a
full closed-loop run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import minimize

from ddmpc.config import load_scenario
from ddmpc.metrics import compute_metrics
from ddmpc.runner import run_scenario

__all__ = ["tune_weights"]


def _weights(x: np.ndarray) -> dict:
    q_pos, q_head, r, rd = (10.0 ** x).tolist()
    return {"q": [q_pos, q_pos, q_head], "r": [r, r], "r_delta": [rd, rd]}


def tune_weights(scenarios, controller: str = "nmpc-rti", max_evaluations: int = 60,
                 jerk_weight: float = 1e-4) -> dict:
    """Search weights for ``controller`` over ``scenarios``; returns the start and best weights,
    their costs and the relative improvement."""
    loaded = [load_scenario(s) for s in scenarios]

    def cost(x: np.ndarray) -> float:
        total = 0.0
        for sc in loaded:
            sc = dataclasses.replace(sc, controller={**sc.controller, "type": controller, "weights": _weights(x)})
            m = compute_metrics(run_scenario(sc))
            total += m["rms_cross_track_error_m"] + jerk_weight * m["rms_angular_jerk"]
        return total / len(loaded)

    x0 = np.log10([10.0, 1.0, 0.1, 1e-3])
    start = cost(x0)
    result = minimize(cost, x0, method="Nelder-Mead",
                      options={"maxfev": max_evaluations, "xatol": 0.05, "fatol": 1e-5, "initial_simplex": None})
    best = float(result.fun)
    return {"controller": controller, "scenarios": list(scenarios), "evaluations": int(result.nfev),
            "start_weights": _weights(x0), "start_cost": start, "best_weights": _weights(result.x),
            "best_cost": best, "improvement": (start - best) / start if start > 0 else 0.0}
