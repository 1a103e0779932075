"""The domain holds for the unicycle's polished plans (SPEC 3): the polish pass's scales."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core.dynamics import DoubleIntegrator, SingleIntegrator, Unicycle
from ergosense.core.optimise import polish_scales
from ergosense.maps import synthetic_maps

TEAMS = {"single": np.ones((1, 3), bool), "homogeneous": np.ones((3, 3), bool),
         "heterogeneous": np.array([[1, 1, 0], [0, 1, 1], [1, 0, 1]], bool)}


def _unicycle_problem(team, setups=3, budgets=(0.25, 0.5)):
    """``setups`` synthetic setups x ``budgets`` of one team on the default horizon."""
    maps = np.repeat(synthetic_maps(setups, grid=24), len(budgets), axis=0)
    return es.make_problem(maps, team, np.tile(budgets, setups), K=8, dynamics="unicycle",
                           seeds=np.repeat(np.arange(setups), len(budgets)))


@pytest.mark.parametrize("scenario", list(TEAMS))
def test_polished_unicycle_plans_stay_in_the_domain(scenario):
    """``mosse_systematic_polish``, 100 iterations: every plan's largest excursion is at most
    0.01 of the domain side (at the solver's own learning rate and boundary weight the polish
    pass throws these plans up to 0.1 out)."""
    p = _unicycle_problem(TEAMS[scenario])
    plan = es.solve(p, "mosse_systematic_polish", es.SolverSettings(iterations=100))
    ev = es.evaluate(p, plan.positions, plan.samples)
    assert ev.max_excursion.max() <= 0.01 * min(p.domain.lengths)


def test_the_polish_scales_of_the_built_in_models():
    maps = np.ones((3, 8, 8))

    def scales(dynamics, settings=None, **kw):
        p = es.make_problem(maps, np.ones((2, 3), bool), 0.3, K=3, dynamics=dynamics, **kw)
        return polish_scales(p, settings or es.SolverSettings())

    # the integrators' polish runs at the solver's lr and boundary weight exactly
    assert scales("single_integrator") == (1.0, 1.0)
    assert scales("double_integrator") == (1.0, 1.0)
    assert SingleIntegrator().polish_lr_scale(100, 0.1) == 1.0
    assert DoubleIntegrator().polish_boundary_scale == 1.0
    # the unicycle's: 2 pi over the largest heading change of the horizon, capped at 1
    assert scales("unicycle") == (2 * math.pi / (3.0 * 0.1 * 99), 3.0)
    assert scales("unicycle", T=60)[0] == pytest.approx(2 * math.pi / (3.0 * 0.1 * 59))
    assert scales("unicycle", omega_max=0.5, T=20) == (1.0, 3.0)
    assert Unicycle(omega_max=2.0).polish_lr_scale(50, 0.2) == pytest.approx(
        2 * math.pi / (2.0 * 0.2 * 49))
    # the settings override the model's own
    both = es.SolverSettings(polish_lr_scale=0.5,
                             objective=es.ObjectiveSettings(polish_boundary_scale=2.0))
    assert scales("unicycle", both) == (0.5, 2.0)
    assert scales("single_integrator", both) == (0.5, 2.0)


def test_a_model_without_polish_scales_polishes_unscaled():
    class Bare:  # a duck-typed model: controls, rollout, initial_states only
        control_dim, state_dim, u_max = 2, 2, 0.5

        def initial_states(self, starts, seeds):
            return starts

        def controls(self, v):
            return 0.5 * torch.tanh(v)

        def rollout(self, start, v, dt):
            steps = self.controls(v) * dt
            return torch.cat([start.unsqueeze(2), start.unsqueeze(2) + steps.cumsum(2)], 2)

    p = es.make_problem(np.ones((3, 8, 8)), np.ones((1, 3), bool), 0.3, K=3, T=8,
                        dynamics=Bare())
    assert polish_scales(p, es.SolverSettings()) == (1.0, 1.0)


def test_the_polish_scales_override_the_unicycle_and_are_checked():
    p = _unicycle_problem(TEAMS["homogeneous"], setups=1, budgets=(0.5,))
    own = es.SolverSettings(iterations=9)
    solver_scales = es.SolverSettings(iterations=9, polish_lr_scale=1.0,
                                      objective=es.ObjectiveSettings(polish_boundary_scale=1.0))
    a = es.solve(p, "mosse_systematic_polish", own)
    b = es.solve(p, "mosse_systematic_polish", solver_scales)
    assert torch.equal(a.samples, b.samples)  # the same joint solve and samples
    assert not torch.equal(a.positions, b.positions)  # a different polish
    with pytest.raises(ValueError, match="polish_lr_scale"):
        es.SolverSettings(polish_lr_scale=0.0)
    with pytest.raises(ValueError, match="polish_boundary_scale"):
        es.ObjectiveSettings(polish_boundary_scale=-1.0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", list(TEAMS))
def test_the_unicycle_cell_of_each_scenario_stays_in_the_domain(scenario):
    """``ergosense setups=3 iterations=100 method=mosse_systematic_polish
    problem.dynamics=unicycle scenario=<scenario>``: every row's ``max_excursion`` is at most
    0.01 of the domain side (~3 s per scenario)."""
    from _config import resolved

    from ergosense.experiment.runner import run_cell

    cfg = resolved([f"scenario={scenario}", "setups=3", "iterations=100",
                    "method=mosse_systematic_polish", "problem.dynamics=unicycle",
                    "progress=false"])
    rows = run_cell(cfg).rows
    assert len(rows) == 3 * 4 * 3  # setups x budgets x objectives
    assert rows["max_excursion"].max() <= 0.01 * min(cfg["problem"]["domain"])
