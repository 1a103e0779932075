"""Edge cases: feasible quotas always met, last-iterate divergence, grouped histories, stale files,
zero iterations."""

import numpy as np
import pytest
import torch

from ergosense import SolverSettings, make_problem, plain_trajectory, solve
from ergosense.core.solver import Solver
from ergosense.experiment.job import run_job
from ergosense.sampling.projection import project
from ergosense.sampling.quotas import quotas, quotas_feasible


def test_equal_quotas_met_when_an_assignment_exists():
    # agent 0 carries sensors {0, 1}, agent 1 only sensor 0; the high lambda of sensor 0 on
    # agent 0 would take the only slot sensor 1 can use
    sensor_mask = torch.tensor([[[True, True], [True, False]]])
    agent_mask = torch.tensor([[True, True]])
    lam = torch.tensor([[[[0.9, 0.1]], [[0.5, 0.0]]]])
    out = project(lam, sensor_mask, agent_mask, torch.tensor([2]), "equal")
    assert out.sum(dim=(1, 2)).tolist() == [[1, 1]]
    assert out[0, 1, 0, 1].item() is False  # agent 1 never uses a sensor it lacks


def test_random_heterogeneous_feasible_quotas_are_met():
    rng = np.random.default_rng(0)
    for _ in range(60):
        M, T, N = 3, 6, 3
        mask = rng.random((M, N)) < 0.5
        mask[np.arange(M), rng.integers(0, N, M)] = True
        mask[rng.integers(0, M, N), np.arange(N)] = True
        n = int(rng.integers(1, M * T + 1))
        q = quotas(np.array([n]), mask[None], np.ones((1, M), bool), "equal")[0]
        lam = torch.as_tensor(rng.random((1, M, T, N)))
        out = project(lam, torch.as_tensor(mask[None]), torch.ones(1, M, dtype=torch.bool),
                      torch.tensor([n]), "equal")
        assert int(out.sum()) == n
        assert out.sum(-1).max() <= 1
        if quotas_feasible(mask, T, q):
            assert out.sum(dim=(1, 2))[0].tolist() == q.tolist()


def test_divergence_at_the_last_step_is_caught():
    p = torch.zeros(2, 1, requires_grad=True)

    def loss_fn(params, iteration):
        x = params["p"]
        bad = torch.where(x[:, 0] > 0.45, torch.nan, 0.0)
        return -x[:, 0] * torch.tensor([3.0, 3.0]) + bad, {}

    rec = Solver(loss_fn, SolverSettings(iterations=5)).solve({"p": p}, {"p": 0.1})
    assert np.isfinite(rec.loss).all()
    assert rec.diverged.all() and (rec.diverged_at == 5).all()
    assert torch.isfinite(rec.params["p"]).all()


def test_grouped_solve_with_a_given_logged_trajectory():
    maps = np.random.default_rng(1).uniform(0.1, 1, (2, 2, 8, 8))
    teams = [np.ones((2, 2), bool), np.ones((1, 2), bool)]
    problem = make_problem(maps, teams, 0.5, K=4, T=6, dtype=torch.float64)
    settings = SolverSettings(iterations=4, log_every=1)
    plan = solve(problem, "uniform", settings, trajectory=plain_trajectory(problem, settings))
    assert plan.record.history.shape == (4, 2)


def test_polish_with_zero_iterations():
    maps = np.random.default_rng(2).uniform(0.1, 1, (1, 2, 8, 8))
    problem = make_problem(maps, np.ones((1, 2), bool), 0.5, K=3, T=5)
    plan = solve(problem, "mosse_free_polish", SolverSettings(iterations=0))
    assert int(plan.samples.sum()) == int(problem.n_samples[0])
    with pytest.raises(ValueError, match="polish_iterations"):
        solve(problem, "mosse_free_polish", SolverSettings(iterations=3), polish_iterations=3)


def test_rerun_with_other_config_removes_stale_plan_files(tmp_path):
    from _config import resolved

    tiny = ["setups=1", "iterations=2", "problem.T=6", "problem.K=3", "dataset.grid=8",
            "budget=[0.5]", "method=uniform", "progress=false"]
    first = resolved(tiny)
    second = resolved([*tiny, "combine.strategy=equal", "save_plans=false"])
    run_job(first, tmp_path, cache_dir=tmp_path / "cache")
    assert (tmp_path / "plan.npz").exists() and (tmp_path / "moes.npz").exists()
    run_job(second, tmp_path, cache_dir=tmp_path / "cache")
    assert not (tmp_path / "plan.npz").exists() and not (tmp_path / "moes.npz").exists()
