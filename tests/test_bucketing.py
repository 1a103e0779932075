"""Solving one batch per team size gives the same plans as one padded batch."""

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.combine import mo_es
from ergosense.methods import plain_trajectory_by_team_size, solve_by_team_size


def _problem():
    rng = np.random.default_rng(3)
    maps = rng.uniform(0.1, 1.0, size=(4, 3, 8, 8))
    teams = [np.ones((1, 3), bool), np.array([[1, 0, 1], [0, 1, 0]], bool),
             np.ones((3, 3), bool), np.array([[1, 1, 0], [0, 0, 1]], bool)]
    return es.make_problem(maps, teams, [0.3, 0.5, 0.25, 0.4], K=4, T=12, seeds=[5, 6, 7, 8],
                           dtype=torch.float64)


@pytest.mark.parametrize("method", ["uniform", "heuristic", "mosse_free", "mosse_equal_polish"])
def test_by_team_size_equals_padded_batch(method):
    problem = _problem()
    settings = es.SolverSettings(iterations=15)
    padded = es.solve(problem, method, settings, polish_iterations=5, grouped=False)
    bucketed = solve_by_team_size(problem, method, settings, polish_iterations=5)
    mask = problem.agent_mask
    assert torch.allclose(padded.positions[mask], bucketed.positions[mask], atol=1e-10)
    assert torch.equal(padded.samples, bucketed.samples)
    a = es.evaluate(problem, padded.positions, padded.samples)
    b = es.evaluate(problem, bucketed.positions, bucketed.samples)
    np.testing.assert_allclose(a.metric, b.metric, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a.n_samples, b.n_samples)


def test_trajectory_by_team_size_and_moes_batched_equal_per_setup():
    problem = _problem()
    settings = es.SolverSettings(iterations=10)
    padded = es.plain_trajectory(problem, settings)
    bucketed = plain_trajectory_by_team_size(problem, settings)
    mask = problem.agent_mask
    assert torch.allclose(padded.positions[mask], bucketed.positions[mask], atol=1e-10)
    candidates = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1 / 3, 1 / 3, 1 / 3]])
    together = mo_es(problem, candidates, settings)
    for s in range(problem.n_setups):
        alone = mo_es(problem.select([s]), candidates, settings)
        np.testing.assert_allclose(together.costs[s], alone.costs[0], rtol=1e-9)
        np.testing.assert_array_equal(together.chosen[s], alone.chosen[0])
