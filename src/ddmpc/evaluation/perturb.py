"""Seeded perturbations of a scenario, for Monte Carlo robustness studies.

A perturbation set names what is randomised; each run draws its values from
``numpy.random.default_rng(seed)``, so a (scenario, controller, seed) triple is reproducible.

``default`` (all of the below), ``noise`` (pose measurement noise 5 mm / 5 mm / 0.01 rad std),
``slip`` (wheel slip std 0-5 %), ``mismatch`` (wheel base and wheel radius each off by up to
+-10 %), ``delay`` (actuator delay of 1 or 2 steps), ``offset`` (initial offset up to 0.1 m in
x and y and 0.2 rad in heading), ``none``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ddmpc.config import Scenario

__all__ = ["PERTURBATION_SETS", "perturb"]

PERTURBATION_SETS = {
    "none": (),
    "noise": ("noise",),
    "slip": ("slip",),
    "mismatch": ("mismatch",),
    "delay": ("delay",),
    "offset": ("offset",),
    "default": ("noise", "slip", "mismatch", "delay", "offset"),
}


def perturb(scenario: Scenario, set_name: str, seed: int) -> tuple[Scenario, dict]:
    """``scenario`` with the perturbations of ``set_name`` drawn from ``seed``; returns the new
    scenario and the drawn values (for the results table)."""
    if set_name not in PERTURBATION_SETS:
        raise ValueError(f"perturb.set_name: must be one of {', '.join(PERTURBATION_SETS)}, got {set_name!r}")
    rng = np.random.default_rng(seed)
    kinds = PERTURBATION_SETS[set_name]
    plant = scenario.plant
    drawn: dict = {}
    initial = np.array(scenario.initial_state, dtype=float)
    if "noise" in kinds:
        plant = dataclasses.replace(plant, measurement_noise_std=(0.005, 0.005, 0.01))
        drawn["noise_std_m"] = 0.005
    if "slip" in kinds:
        slip = float(rng.uniform(0.0, 0.05))
        plant = dataclasses.replace(plant, wheel_slip_std=slip)
        drawn["wheel_slip_std"] = slip
    if "mismatch" in kinds:
        base, radius = rng.uniform(0.9, 1.1, 2)
        plant = dataclasses.replace(plant, wheel_base_scale=float(base), wheel_radius_scale=float(radius))
        drawn["wheel_base_scale"], drawn["wheel_radius_scale"] = float(base), float(radius)
    if "delay" in kinds:
        delay = int(rng.integers(1, 3))
        plant = dataclasses.replace(plant, delay_steps=delay)
        drawn["delay_steps"] = delay
    if "offset" in kinds:
        offset = rng.uniform([-0.1, -0.1, -0.2], [0.1, 0.1, 0.2])
        initial = initial + offset
        drawn["offset_x_m"], drawn["offset_y_m"], drawn["offset_theta_rad"] = (float(v) for v in offset)
    return dataclasses.replace(scenario, plant=plant, initial_state=tuple(initial), seed=int(seed)), drawn
