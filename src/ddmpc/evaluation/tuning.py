"""Weight tuning: search a controller's weights over a set of scenarios with SciPy's
differential evolution, the candidates of each generation evaluated in parallel on Dask.

The search runs over ``log10`` of four weights - the position weight (x and y), the heading
weight, the input weight R and the input-change weight Rd - within :data:`LOG10_BOUNDS`. The
cost is the mean over the scenarios of the RMS cross-track error plus ``jerk_weight`` x the
RMS angular jerk, so smoother tracking is preferred at equal accuracy; every evaluation is a
full closed-loop run. Differential evolution (a population method, derivative-free, robust to
the closed-loop cost's kinks) evaluates a whole generation at once, which SciPy hands to a
map: here the batch engine's cluster (a LocalCluster, or ``--scheduler``). The default
weights are in the first generation, so the result is never worse on the tuning scenarios;
``holdout`` scenarios, not tuned on, report whether the gain carries over.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import differential_evolution

from ddmpc.config import load_scenario

__all__ = ["tune_weights", "scenario_cost", "LOG10_BOUNDS"]

#: search box, log10 of (position weight, heading weight, R, Rd)
LOG10_BOUNDS = ((-1.0, 3.0), (-2.0, 2.0), (-3.0, 1.0), (-5.0, 0.0))
#: the weights the search starts from (the scenarios' usual defaults)
START_LOG10 = (1.0, 0.0, -1.0, -3.0)
#: candidates per generation (x the 4 dimensions)
_POPSIZE = 5


def _weights(x) -> dict:
    q_pos, q_head, r, rd = (10.0 ** np.asarray(x, dtype=float)).tolist()
    return {"q": [q_pos, q_pos, q_head], "r": [r, r], "r_delta": [rd, rd]}


def scenario_cost(x, scenarios: tuple[str, ...], controller: str, jerk_weight: float = 1e-4) -> float:
    """The tuning cost of the weights ``x`` (log10) on ``scenarios``: the mean of RMS
    cross-track error (m) + ``jerk_weight`` x RMS angular jerk. Runs in a worker."""
    from ddmpc.metrics import compute_metrics
    from ddmpc.runner import run_scenario

    total = 0.0
    for name in scenarios:
        sc = load_scenario(name)
        sc = dataclasses.replace(sc, controller={**sc.controller, "type": controller, "weights": _weights(x)})
        m = compute_metrics(run_scenario(sc))
        total += m["rms_cross_track_error_m"] + jerk_weight * m["rms_angular_jerk"]
    return total / len(scenarios)


class _Cost:
    """``scenario_cost`` with its settings bound: picklable, so the workers can run it."""

    def __init__(self, scenarios, controller, jerk_weight):
        self.args = (tuple(scenarios), controller, jerk_weight)

    def __call__(self, x) -> float:
        return scenario_cost(x, *self.args)


def tune_weights(scenarios, controller: str = "nmpc-rti", max_evaluations: int = 60, jerk_weight: float = 1e-4,
                 holdout=(), workers: int = 2, scheduler: str | None = None, seed: int = 0) -> dict:
    """Search weights for ``controller`` over ``scenarios`` within about ``max_evaluations``
    closed-loop evaluations (whole generations of 20); returns the start and best weights,
    their costs, the relative improvement and, for ``holdout`` scenarios, both weights' costs
    there."""
    from ddmpc.evaluation.batch import BatchConfig, open_client

    for name in (*scenarios, *holdout):
        load_scenario(name)                 # fail fast, before any worker starts
    generation = _POPSIZE * len(LOG10_BOUNDS)
    maxiter = max(1, max_evaluations // generation - 1)
    cost = _Cost(scenarios, controller, jerk_weight)
    client, cluster = open_client(BatchConfig(workers=workers, scheduler=scheduler, progress=False))
    evaluations = 0

    def parallel_map(fn, xs):
        nonlocal evaluations
        xs = [np.asarray(x) for x in xs]
        evaluations += len(xs)
        return client.gather(client.map(fn, xs, pure=False))

    try:
        x0 = np.array(START_LOG10)
        start = client.submit(cost, x0, pure=False).result()
        result = differential_evolution(cost, LOG10_BOUNDS, x0=x0, popsize=_POPSIZE, maxiter=maxiter, seed=seed,
                                        polish=False, updating="deferred", workers=parallel_map, tol=0.0)
        out = {"controller": controller, "scenarios": list(scenarios), "evaluations": evaluations + 1,
               "start_weights": _weights(x0), "start_cost": start, "best_weights": _weights(result.x),
               "best_cost": float(result.fun), "improvement": (start - result.fun) / start if start > 0 else 0.0}
        if holdout:
            held = _Cost(holdout, controller, jerk_weight)
            before, after = client.gather(client.map(held, [x0, result.x], pure=False))
            out.update(holdout=list(holdout), holdout_start_cost=before, holdout_best_cost=after,
                       holdout_improvement=(before - after) / before if before > 0 else 0.0)
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
