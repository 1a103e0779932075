"""Dynamics as part of the problem (SPEC 3): the protocol, the registry, the unicycle."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core.dynamics import Dynamics, Unicycle, dynamics_names, make_dynamics

MAPS = np.random.default_rng(5).uniform(0.1, 1.0, size=(3, 10, 8))


def unicycle_loop(start, v, dt, u_max, omega_max):
    """A plain per-step loop of the unicycle model (float64 reference)."""
    S, M, T1, _ = v.shape
    out = torch.zeros(S, M, T1 + 1, 3, dtype=torch.float64)
    for s in range(S):
        for m in range(M):
            x, y, th = (float(c) for c in start[s, m])
            out[s, m, 0] = torch.tensor([x, y, th], dtype=torch.float64)
            for t in range(T1):
                speed = u_max * math.tanh(float(v[s, m, t, 0]))
                turn = omega_max * math.tanh(float(v[s, m, t, 1]))
                x, y = x + speed * math.cos(th) * dt, y + speed * math.sin(th) * dt
                th = th + turn * dt
                out[s, m, t + 1] = torch.tensor([x, y, th], dtype=torch.float64)
    return out


def test_unicycle_rollout_equals_a_plain_loop():
    g = torch.Generator().manual_seed(0)
    dyn = Unicycle(u_max=0.7, omega_max=2.5)
    start = torch.cat([torch.rand(2, 3, 2, generator=g, dtype=torch.float64),
                       torch.rand(2, 3, 1, generator=g, dtype=torch.float64) * 6 - 3], -1)
    v = 2 * torch.randn(2, 3, 11, 2, generator=g, dtype=torch.float64)
    states = dyn.rollout(start, v, 0.1)
    torch.testing.assert_close(states, unicycle_loop(start, v, 0.1, 0.7, 2.5), atol=1e-13,
                               rtol=0)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3, 1e8])
def test_unicycle_bounds_hold_for_any_parameters(scale):
    g = torch.Generator().manual_seed(1)
    for dtype in (torch.float64, torch.float32):
        dyn = Unicycle(u_max=0.5, omega_max=1.5)
        v = scale * torch.randn(3, 2, 40, 2, generator=g, dtype=dtype)
        u = dyn.controls(v)
        assert torch.all(u[..., 0].abs() <= 0.5) and torch.all(u[..., 1].abs() <= 1.5)
        start = torch.zeros(3, 2, 3, dtype=dtype)
        states = dyn.rollout(start, v, 0.1)
        # steps from differences of positions: rounding of order eps * |x|
        slack = 8 * torch.finfo(dtype).eps * (1 + float(states.abs().max()))
        steps = torch.linalg.vector_norm(states[..., :2].diff(dim=2), dim=-1)
        assert float(steps.max()) <= 0.5 * 0.1 + slack
        turns = states[..., 2].diff(dim=2).abs()
        assert float(turns.max()) <= 1.5 * 0.1 + slack


def test_unicycle_gradients_check():
    g = torch.Generator().manual_seed(2)
    dyn = Unicycle(u_max=0.5, omega_max=2.0)
    start = torch.rand(1, 2, 3, generator=g, dtype=torch.float64)
    v = torch.randn(1, 2, 6, 2, generator=g, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: dyn.rollout(start, p, 0.1), (v,))


def test_start_headings_are_seeded_per_setup_and_padding_invariant():
    two, four = np.ones((2, 3), bool), np.ones((4, 3), bool)
    batch = es.make_problem(MAPS, [two, four], 0.3, K=3, T=6, seeds=[9, 1],
                            dynamics="unicycle", dtype=torch.float64)
    alone = es.make_problem(MAPS, [two], 0.3, K=3, T=6, seeds=[9], dynamics="unicycle",
                            dtype=torch.float64)
    assert batch.start_states.shape == (2, 4, 3)
    torch.testing.assert_close(batch.start_states[0, :2], alone.start_states[0], rtol=0, atol=0)
    assert not torch.equal(batch.start_states[0, 0, 2], batch.start_states[1, 0, 2])
    assert torch.all(batch.start_states[..., 2].abs() <= math.pi)
    again = es.make_problem(MAPS, [two], 0.3, K=3, T=6, seeds=[9], dynamics="unicycle",
                            state_seeds=[(7, 9)], dtype=torch.float64)
    assert not torch.equal(again.start_states[0, :, 2], alone.start_states[0, :, 2])


@pytest.mark.parametrize("method", ["uniform", "mosse_systematic_polish"])
def test_unicycle_plans_keep_the_bounds_and_are_batch_invariant(method):
    teams = [np.ones((2, 3), bool), np.array([[1, 0, 1], [0, 1, 0]], bool), np.ones((3, 3), bool)]
    p = es.make_problem(MAPS, teams, [0.3, 0.5, 0.25], K=4, T=15, seeds=[3, 4, 5],
                        dynamics="unicycle", omega_max=2.0, dtype=torch.float64)
    settings = es.SolverSettings(iterations=20)
    full = es.solve(p, method, settings)
    steps = torch.linalg.vector_norm(full.positions.diff(dim=2), dim=-1)
    assert float(steps.max()) <= p.u_max * p.dt * (1 + 1e-12)
    assert int(full.samples.sum()) == int(p.n_samples.sum())
    for s in range(3):
        one = es.solve(p.select([s]), method, settings)
        m = int(p.team_sizes[s])
        torch.testing.assert_close(full.positions[s, :m], one.positions[0], atol=1e-10, rtol=0)
        assert torch.equal(full.samples[s, :m], one.samples[0])


def test_double_integrator_state_carries_the_velocity():
    p = es.make_problem(MAPS, np.ones((1, 3), bool), 0.3, K=3, T=8, dynamics="double_integrator",
                        dtype=torch.float64)
    assert p.start_states.shape == (1, 1, 4) and torch.all(p.start_states[..., 2:] == 0)
    v = torch.randn(1, 1, 7, 2, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    states = p.dynamics.rollout(p.start_states, v, p.dt)
    later = p.dynamics.rollout(states[:, :, 3], v[:, :, 3:], p.dt)  # restart at t = 3, moving
    torch.testing.assert_close(later, states[:, :, 3:], atol=1e-12, rtol=0)


class Boat(Dynamics):
    """A user's model in a few lines: drifting single integrator (current along x1)."""

    def __init__(self, u_max, drift=0.05):
        super().__init__(u_max)
        self.drift = drift

    def controls(self, v):
        return self.u_max * torch.tanh(v)

    def rollout(self, start, v, dt):
        steps = (self.controls(v) + torch.tensor([self.drift, 0.0], dtype=v.dtype)) * dt
        return torch.cat([start.unsqueeze(2), start.unsqueeze(2) + steps.cumsum(2)], dim=2)


def test_a_user_dynamics_instance_or_registered_name_runs_through_solve():
    p = es.make_problem(MAPS, np.ones((1, 3), bool), 0.3, K=3, T=8, dynamics=Boat(0.4))
    plan = es.solve(p, "mosse_free", es.SolverSettings(iterations=5))
    assert plan.positions.shape == (1, 1, 8, 2)
    es.register_dynamics("test_boat", Boat)
    try:
        assert "test_boat" in dynamics_names()
        dyn = make_dynamics("test_boat", u_max=0.3, omega_max=9.0)  # omega_max not asked for
        assert isinstance(dyn, Boat) and dyn.u_max == 0.3
        q = es.make_problem(MAPS, np.ones((1, 3), bool), 0.3, K=3, T=8, dynamics="test_boat")
        assert isinstance(q.dynamics, Boat) and q.u_max == 0.5
    finally:
        from ergosense.core import dynamics as module

        module._REGISTRY.pop("test_boat", None)


def test_registry_rejects_bad_entries():
    with pytest.raises(ValueError, match="non-empty string"):
        es.register_dynamics("", Boat)
    with pytest.raises(TypeError, match="expected a class or factory"):
        es.register_dynamics("x", 3)


def test_a_unicycle_cell_keeps_every_saved_step_within_the_bound(tmp_path):
    """``ergosense problem.dynamics=unicycle method=mosse_systematic_polish
    scenario=homogeneous``, tiny: every step in plan.npz is at most ``u_max dt``."""
    from _config import resolved

    from ergosense.experiment import io
    from ergosense.experiment.job import run_job

    cfg = resolved(["problem.dynamics=unicycle", "method=mosse_systematic_polish",
                    "scenario=homogeneous", "setups=2", "team_sizes=[2,3]", "iterations=6",
                    "problem.T=12", "problem.K=4", "dataset.grid=12", "budget=[0.3]",
                    "combine.strategy=equal", "progress=false"])
    assert run_job(cfg, tmp_path / "job", cache_dir=tmp_path / "cache") == "done"
    plan = io.read_npz(tmp_path / "job" / "plan.npz")
    assert str(plan["dynamics"]) == "unicycle" and plan["start_states"].shape[-1] == 3
    steps = np.linalg.norm(np.diff(plan["positions"].astype(np.float64), axis=2), axis=-1)
    real = plan["agent_mask"][plan["element_setup"]]
    bound = float(plan["u_max"]) * float(plan["dt"])
    assert steps[real].max() <= bound * (1 + 1e-5)
