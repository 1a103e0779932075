"""The closed-loop belief's oracle bound (experiments/closed_loop_belief_bound.py) on small maps
whose answers are known."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import closed_loop_belief_bound as bound  # noqa: E402


def _grid(G: int) -> np.ndarray:
    c = (np.arange(G) + 0.5) / G
    return np.stack(np.meshgrid(c, c, indexing="ij"), -1).reshape(-1, 2)


def _kernel(a, b, length):
    return np.exp(-((a[:, None] - b[None]) ** 2).sum(-1) / (2 * length ** 2))


def test_samples_at_every_cell_reproduce_the_map():
    grid = _grid(8)
    truth = np.sin(3 * grid[:, 0]) + grid[:, 1] ** 2
    rmse = bound.oracle_gp(grid, truth - truth.mean(), grid, np.full_like(truth, truth.mean()),
                           truth)
    assert rmse < 1e-3 * truth.std()


def test_the_oracle_is_the_best_of_its_choices_by_brute_force():
    g = np.random.default_rng(1)
    grid = _grid(10)
    truth = np.exp(-((grid - 0.4) ** 2).sum(-1) / 0.05)
    xs = g.uniform(0, 1, (15, 2))
    y = np.exp(-((xs - 0.4) ** 2).sum(-1) / 0.05)
    got = bound.oracle_gp(xs, y - y.mean(), grid, np.full_like(truth, y.mean()), truth)
    every = []
    for length in bound.LENGTH_SCALES:
        for ratio in bound.NOISE_RATIOS:
            est = y.mean() + _kernel(grid, xs, length) @ np.linalg.solve(
                _kernel(xs, xs, length) + ratio * np.eye(15), y - y.mean())
            every.append(np.sqrt(((est - truth) ** 2).mean()))
    assert got == min(every)
    assert got < np.sqrt(((y.mean() - truth) ** 2).mean())  # better than the samples' mean


def test_an_exact_prior_scaled_or_as_a_log_ratio_is_recovered():
    g = np.random.default_rng(2)
    grid = _grid(12)
    prior = 1.0 + np.cos(4 * grid[:, 0]) * np.sin(3 * grid[:, 1])
    truth = 0.5 + 2.0 * prior  # an affine function of the prior: the scaled prior is exact
    idx = g.choice(len(grid), 20, replace=False)
    out = bound.element_bounds(grid[idx], truth[idx], prior[idx], prior, truth, grid)
    assert out["scaled prior"] < 1e-6
    assert out["log ratio"] > out["scaled prior"]  # not a power law of the prior
    power = (prior + bound.LOG_OFFSET * prior.max()) ** 1.5  # log(truth + c') affine in log prior
    c = bound.LOG_OFFSET * prior.max()
    truth = power - c
    out = bound.element_bounds(grid[idx], truth[idx], prior[idx], prior, truth, grid)
    assert out["log ratio"] < 1e-6 * truth.std()
