"""Evaluation at scale: seeded perturbations, Monte Carlo sweeps on Dask, weight tuning."""
