"""Solving one batch per team size gives the same plans as one padded batch."""

from dataclasses import replace

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.combine import mo_es
from ergosense.core.batching import needs_grouping, team_size_chunks
from ergosense.core.optimise import optimise_mosse, optimise_plain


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
    padded = es.solve(problem, method, replace(settings, grouped=False), polish_iterations=5)
    bucketed = es.solve(problem, method, settings, polish_iterations=5)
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
    padded = es.plain_trajectory(problem, replace(settings, grouped=False))
    bucketed = es.plain_trajectory(problem, settings)
    mask = problem.agent_mask
    assert torch.allclose(padded.positions[mask], bucketed.positions[mask], atol=1e-10)
    candidates = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1 / 3, 1 / 3, 1 / 3]])
    together = mo_es(problem, candidates, settings)
    for s in range(problem.n_setups):
        alone = mo_es(problem.select([s]), candidates, settings)
        np.testing.assert_allclose(together.costs[s], alone.costs[0], rtol=1e-9)
        np.testing.assert_array_equal(together.chosen[s], alone.chosen[0])


def test_optimisers_group_a_padded_batch_with_the_same_numbers():
    """optimise_mosse / optimise_plain on a mixed padded batch (grouped by default) equal the
    padded batch solved as one, with a given init and per-sensor targets passed through."""
    problem = _problem()
    settings = es.SolverSettings(iterations=12, log_every=4)
    g = torch.Generator().manual_seed(1)
    init = torch.randn(problem.n_setups, problem.max_agents, problem.T - 1, 2, generator=g,
                       dtype=torch.float64)
    targets = torch.tensor([[1, 2, 1], [2, 2, 1], [4, 3, 2], [3, 2, 2]])
    mask = problem.agent_mask
    flat = replace(settings, grouped=False)
    grouped = optimise_mosse(problem, settings, init=init, targets=targets)
    padded = optimise_mosse(problem, flat, init=init, targets=targets)
    for key in ("positions", "decisions", "parameters", "logits"):
        a, b = getattr(grouped, key), getattr(padded, key)
        torch.testing.assert_close(a[mask], b[mask], rtol=1e-9, atol=1e-11)
    for key in ("loss", "coverage", "budget", "diverged"):
        np.testing.assert_allclose(grouped.record.per_setup()[key],
                                   padded.record.per_setup()[key], rtol=1e-9)
    np.testing.assert_allclose(grouped.record.history, padded.record.history, rtol=1e-9)
    # padded agents of the grouped result: at the start, zero controls, no decisions
    starts = problem.starts[:, :, None, :].expand_as(grouped.positions)
    assert torch.equal(grouped.positions[~mask], starts[~mask])
    assert torch.all(grouped.decisions[~mask] == 0) and torch.all(grouped.parameters[~mask] == 0)
    plain = optimise_plain(problem, settings, init=init)
    ref = optimise_plain(problem, flat, init=init)
    torch.testing.assert_close(plain.positions[mask], ref.positions[mask], rtol=1e-9, atol=1e-11)
    # a warm start from a grouped result continues every setup from where it ended
    again = optimise_mosse(problem, replace(settings, iterations=0), init=grouped,
                           targets=targets)
    torch.testing.assert_close(again.positions[mask], grouped.positions[mask], rtol=0, atol=0)
    torch.testing.assert_close(again.decisions[mask], grouped.decisions[mask], rtol=0, atol=0)


@pytest.mark.parametrize("chunk_points,expected", [
    (0, [[0], [1, 3], [2]]),
    (24, [[0], [1], [3], [2]]),   # 2 agents x 12 steps = 24 agent-steps per setup
    (60, [[0], [1, 3], [2]]),
])
def test_team_size_chunks(chunk_points, expected):
    chunks = team_size_chunks(_problem(), chunk_points)
    assert [c.tolist() for c in chunks] == expected


def test_team_size_chunks_are_balanced():
    maps = np.random.default_rng(0).uniform(0.1, 1, size=(7, 2, 8, 8))
    problem = es.make_problem(maps, np.ones((1, 2), bool), 0.3, K=3, T=10)
    sizes = [len(c) for c in team_size_chunks(problem, chunk_points=50)]  # at most 5 setups
    assert sizes == [4, 3]
    assert not needs_grouping(problem.select([0]), chunk_points=1)  # one setup: never cut
    assert needs_grouping(problem, chunk_points=50) and not needs_grouping(problem, 0)


def test_small_team_size_groups_are_packed_with_the_same_numbers():
    """Packing consecutive small team sizes into one padded batch changes nothing but float
    rounding (float64 here) and cuts the number of batches."""
    problem = _problem()  # sizes 1, 2, 3, 2
    assert [c.tolist() for c in team_size_chunks(problem, 0, pack_points=24)] == [[0, 1, 3],
                                                                                [2]]
    assert [c.tolist() for c in team_size_chunks(problem, 0, pack_points=10 ** 6)] == [
        [0, 1, 3, 2]]
    settings = es.SolverSettings(iterations=10, pack_points=0)
    packed = es.solve(problem, "mosse_equal_polish", replace(settings, pack_points=10 ** 6),
                      polish_iterations=3)
    alone = es.solve(problem, "mosse_equal_polish", settings, polish_iterations=3)
    mask = problem.agent_mask
    torch.testing.assert_close(packed.positions[mask], alone.positions[mask], rtol=0, atol=1e-10)
    assert torch.equal(packed.samples, alone.samples)
