"""Tests for the batched solver, the dynamics, the methods and the evaluation (SPEC 2-5, 7)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from ergosense import SolverSettings, evaluate, make_problem, score_trajectory, solve
from ergosense.core.basis import metric_weights
from ergosense.core.boundary import excursion
from ergosense.core.dynamics import DoubleIntegrator, SingleIntegrator, bounded_controls
from ergosense.core.optimise import initial_controls, optimise_mosse, optimise_plain
from ergosense.core.sensing import initial_logits
from ergosense.methods import plain_trajectory

RNG = np.random.default_rng(2024)
MAPS3 = RNG.uniform(0.1, 1.0, size=(3, 10, 8))
FAST = SolverSettings(iterations=30)
METHODS = ["uniform", "heuristic", "mosse_free", "mosse_equal"]

# team sizes 1, 3, 2 with heterogeneous sensor suites
MIXED_TEAMS = [
    np.array([[1, 1, 1]], bool),
    np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], bool),
    np.array([[1, 1, 0], [0, 1, 1]], bool),
]


def mixed_problem(**kw):
    args = dict(K=4, T=20, dtype=torch.float64, seeds=[3, 4, 5])
    args.update(kw)
    return make_problem(MAPS3, MIXED_TEAMS, [0.25, 0.5, 0.3], **args)


def assert_same_plan(full, one, s, atol=1e-8):
    m = one.positions.shape[1]
    torch.testing.assert_close(full.positions[s, :m], one.positions[0], atol=atol, rtol=0)
    assert torch.equal(full.samples[s, :m], one.samples[0])
    assert not full.samples[s, m:].any()


# ---------------------------------------------------------------------------------------------
# Determinism and initialisation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["heuristic", "mosse_equal"])
def test_same_seed_same_numbers(method):
    p = mixed_problem(dtype=torch.float32)
    a = solve(p, method, FAST)
    b = solve(p, method, FAST)
    assert torch.equal(a.positions, b.positions)
    assert torch.equal(a.samples, b.samples)
    c = solve(p, method, SolverSettings(iterations=30, seed=1))
    assert not torch.equal(a.positions, c.positions)


def test_settings_seed_changes_initial_controls():
    p = mixed_problem()
    v0 = initial_controls(p, SolverSettings(seed=0))
    assert torch.equal(v0, initial_controls(p, SolverSettings(seed=0)))
    v1 = initial_controls(p, SolverSettings(seed=1))
    assert v0.shape == v1.shape == (3, 3, 19, 2)
    assert not torch.any(v0 == v1)
    # setups with different seeds draw differently
    assert not torch.equal(v0[0], v0[1])


def test_initial_controls_not_exactly_zero():
    p = mixed_problem()
    settings = SolverSettings(init_scale=0.5)
    v = initial_controls(p, settings)
    assert torch.all(v != 0)
    u = bounded_controls(v, p.u_max)
    assert torch.all(torch.linalg.vector_norm(u, dim=-1) > 0)
    assert 0.35 < float(v.std()) < 0.65
    # the initial rollout moves: no agent is parked at its start
    x = p.dynamics.rollout(p.start_states, v, p.dt)
    assert torch.all((x[:, :, 1:] - x[:, :, :1]).abs().sum(dim=(-1, -2)) > 0)


# ---------------------------------------------------------------------------------------------
# Controls and dynamics
# ---------------------------------------------------------------------------------------------


def test_bounded_controls_extreme_inputs():
    u_max = 0.7
    big = torch.tensor([1e-3, 1.0, 10.0, 1e3, 1e6], dtype=torch.float64)
    dirs = torch.tensor([[1.0, 0.0], [0.0, -1.0], [1.0, 1.0], [-0.3, 0.8], [-1.0, -1.0]],
                        dtype=torch.float64)
    v = (big[:, None, None] * dirs[None]).reshape(1, 1, -1, 2)
    u = bounded_controls(v, u_max)
    norm = torch.linalg.vector_norm(u, dim=-1)
    assert torch.all(norm < u_max)  # strictly, in float64, up to |v| = 1e6 * sqrt(2)
    # direction is preserved
    cos = (u * v).sum(-1) / (norm * torch.linalg.vector_norm(v, dim=-1))
    torch.testing.assert_close(cos, torch.ones_like(cos))
    # never above the bound beyond rounding (one ulp) for absurd inputs, float32 included
    for dtype in (torch.float64, torch.float32):
        vv = (torch.tensor([1e6, 1e9, 1e15], dtype=dtype)[:, None, None] * dirs[None].to(dtype))
        uu = bounded_controls(vv.reshape(1, 1, -1, 2), u_max)
        assert torch.all(torch.isfinite(uu))
        ulp = torch.finfo(dtype).eps
        assert torch.all(torch.linalg.vector_norm(uu, dim=-1) <= u_max * (1 + 2 * ulp))
    # near zero, u ~ u_max v
    small = torch.tensor([[[[1e-4, -2e-4]]]], dtype=torch.float64)
    torch.testing.assert_close(bounded_controls(small, u_max), u_max * small, rtol=1e-7, atol=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_controls_of_the_time_last_view_are_the_same_numbers(dtype):
    """The single integrator's rollout takes the controls of ``v``'s time-last view
    (``dim=2``): bitwise the controls of ``v`` itself, and the rollout equals the running sum
    of ``controls(v) dt`` from the start (float64 reference)."""
    g = torch.Generator().manual_seed(5)
    v = torch.randn(3, 2, 29, 2, generator=g, dtype=dtype) * 3
    u = bounded_controls(v, 0.6)
    assert torch.equal(bounded_controls(v.transpose(2, 3), 0.6, dim=2).transpose(2, 3), u)
    start = torch.rand(3, 2, 2, generator=g, dtype=dtype)
    x = SingleIntegrator(u_max=0.6).rollout(start, v, 0.1)
    v64 = v.double()
    steps = v64 * (0.6 / torch.sqrt(1 + (v64 * v64).sum(-1, keepdim=True))) * 0.1
    ref = torch.cat([start.double().unsqueeze(2), start.double().unsqueeze(2)
                     + steps.cumsum(2)], dim=2)
    tol = 1e-13 if dtype == torch.float64 else 2e-6
    torch.testing.assert_close(x.double(), ref, rtol=0, atol=tol)


@pytest.mark.parametrize("method", ["uniform", "mosse_free"])
def test_solved_steps_are_bounded(method):
    p = mixed_problem()
    plan = solve(p, method, SolverSettings(iterations=30, lr=0.5))
    steps = torch.linalg.vector_norm(plan.positions.diff(dim=2), dim=-1)
    assert float(steps.max()) <= p.u_max * p.dt * (1 + 1e-12)
    assert torch.equal(plan.positions[:, :, 0], p.starts)


def test_single_integrator_rollout():
    dyn = SingleIntegrator(u_max=0.5)
    start = torch.tensor([[[0.2, 0.3]]], dtype=torch.float64)
    v = torch.randn(1, 1, 9, 2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    x = dyn.rollout(start, 10 * v, 0.1)
    u = dyn.controls(10 * v)
    ref = [start[0, 0]]
    for t in range(9):
        ref.append(ref[-1] + u[0, 0, t] * 0.1)
    torch.testing.assert_close(x[0, 0], torch.stack(ref), atol=1e-14, rtol=0)


def test_double_integrator_rollout_bounded_and_consistent():
    dt, u_max = 0.1, 0.5
    dyn = DoubleIntegrator(u_max=u_max)
    start = torch.tensor([[[0.5, 0.5], [0.1, 0.9]]], dtype=torch.float64)
    v = 1e3 * torch.randn(1, 2, 14, 2, generator=torch.Generator().manual_seed(1),
                          dtype=torch.float64)
    states = dyn.rollout(dyn.initial_states(start, [0]), v, dt)
    assert states.shape == (1, 2, 15, 4)
    x = states[..., :2]
    torch.testing.assert_close(states[:, :, 1:, 2:], x.diff(dim=2) / dt, atol=1e-12, rtol=0)
    assert x.shape == (1, 2, 15, 2)
    assert torch.equal(x[:, :, 0], start)
    vel = x.diff(dim=2) / dt  # xdot_{t+1}, t = 0 .. T-2
    # starts at rest: the first velocity is one bounded acceleration step
    assert float(torch.linalg.vector_norm(vel[:, :, 0], dim=-1).max()) <= u_max * dt * (1 + 1e-9)
    dv = torch.linalg.vector_norm(vel.diff(dim=2), dim=-1)
    assert float(dv.max()) <= u_max * dt * (1 + 1e-9)
    # explicit semi-implicit Euler loop
    u = bounded_controls(v, u_max)
    for m in range(2):
        pos, velo = start[0, m].clone(), torch.zeros(2, dtype=torch.float64)
        for t in range(14):
            velo = velo + u[0, m, t] * dt
            pos = pos + velo * dt
            torch.testing.assert_close(x[0, m, t + 1], pos, atol=1e-12, rtol=0)


def test_double_integrator_solve_runs():
    p = make_problem(MAPS3, np.ones((2, 3), bool), 0.3, K=4, T=15, dtype=torch.float64,
                     dynamics="double_integrator")
    plan = solve(p, "mosse_free", SolverSettings(iterations=20))
    vel = plan.positions.diff(dim=2) / p.dt
    assert float(torch.linalg.vector_norm(vel.diff(dim=2), dim=-1).max()) <= p.u_max * p.dt * (
        1 + 1e-9
    )
    assert int(plan.samples.sum()) == int(p.n_samples[0])


def test_excursion():
    pos = torch.tensor([[[[0.5, 0.5], [1.3, -0.4], [-0.1, 0.2], [2.0, 1.0]]]],
                       dtype=torch.float64)
    e = excursion(pos, (2.0, 1.0))
    torch.testing.assert_close(e, torch.tensor([[[0.0, 0.4, 0.1, 0.0]]], dtype=torch.float64))


def test_boundary_penalty_value_and_gradient():
    """Against the definition (squared excursion per coordinate, mean over real agent-steps) and
    autograd of that definition; padded agents count for nothing."""
    from ergosense.core.boundary import boundary_penalty

    g = torch.Generator().manual_seed(2)
    pos = (3.0 * torch.rand(2, 3, 7, 2, generator=g, dtype=torch.float64) - 1.0)
    pos[0, 0, 0] = torch.tensor([0.0, 1.0], dtype=torch.float64)  # exactly on the boundary
    pos.requires_grad_()
    mask = torch.tensor([[1, 1, 0], [1, 1, 1]], dtype=torch.bool)
    lengths = (2.0, 1.0)
    pen = boundary_penalty(pos, lengths, mask)
    upper = torch.tensor(lengths, dtype=torch.float64)
    ref = ((torch.relu(-pos) ** 2 + torch.relu(pos - upper) ** 2).sum(dim=(2, 3))
           * mask).sum(-1) / (mask.sum(-1) * 7)
    torch.testing.assert_close(pen, ref, rtol=1e-14, atol=0)
    probe = torch.tensor([0.7, -1.3], dtype=torch.float64)
    (ga,) = torch.autograd.grad((pen * probe).sum(), pos)
    (gb,) = torch.autograd.grad((ref * probe).sum(), pos)
    torch.testing.assert_close(ga, gb, rtol=1e-14, atol=0)
    assert torch.all(ga[0, 2] == 0)
    inside = torch.full((1, 1, 4, 2), 0.5, dtype=torch.float64)
    assert float(boundary_penalty(inside, lengths, torch.ones(1, 1, dtype=torch.bool))) == 0.0
    assert torch.autograd.gradcheck(lambda x: boundary_penalty(x, lengths, mask), (pos,))
    # second order (Hessian-vector product) like the definition's, away from the kink at the
    # boundary itself (where either one-sided value is a valid choice)
    off = pos.detach().clone()
    off[0, 0, 0] = torch.tensor([0.3, 0.4], dtype=torch.float64)
    off.requires_grad_()
    vec = torch.randn(pos.shape, generator=g, dtype=torch.float64)
    hvp = []
    for fn in (boundary_penalty, None):
        val = fn(off, lengths, mask) if fn else ((torch.relu(-off) ** 2 + torch.relu(
            off - upper) ** 2).sum(dim=(2, 3)) * mask).sum(-1) / (mask.sum(-1) * 7)
        (grad,) = torch.autograd.grad(val.sum(), off, create_graph=True)
        hvp.append(torch.autograd.grad((grad * vec).sum(), off)[0])
    torch.testing.assert_close(hvp[0], hvp[1], rtol=1e-14, atol=0)


# ---------------------------------------------------------------------------------------------
# Batching and padding
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_batched_equals_loop_same_team_size(method):
    """Setups share no parameters: batching equal-size (heterogeneous) teams changes nothing."""
    teams = [np.array([[1, 0, 0], [0, 1, 1]], bool), np.array([[1, 1, 1], [0, 1, 0]], bool),
             np.array([[0, 0, 1], [1, 1, 0]], bool)]
    p = make_problem(MAPS3, teams, [0.25, 0.5, 0.3], K=4, T=20, dtype=torch.float64,
                     seeds=[3, 4, 5])
    full = solve(p, method, FAST)
    for s in range(3):
        assert_same_plan(full, solve(p.select([s]), method, FAST), s)


@pytest.mark.parametrize("method", METHODS)
def test_batched_equals_loop_mixed_team_sizes(method):
    p = mixed_problem()
    full = solve(p, method, replace(FAST, grouped=False))  # the padded batch itself
    for s in range(3):
        assert_same_plan(full, solve(p.select([s]), method, FAST), s)


@pytest.mark.parametrize("method", ["uniform", "mosse_free"])
def test_padding_changes_nothing(method):
    two = np.array([[1, 0, 1], [0, 1, 0]], bool)
    four = np.ones((4, 3), bool)
    starts2 = np.array([[0.2, 0.3], [0.7, 0.6]])
    batch = make_problem(MAPS3, [two, four], 0.4, K=4, T=20, dtype=torch.float64, seeds=[9, 1],
                         starts=[starts2, RNG.uniform(0.1, 0.9, size=(4, 2))])
    alone = make_problem(MAPS3, [two], 0.4, K=4, T=20, dtype=torch.float64, seeds=[9],
                         starts=[starts2])
    assert batch.max_agents == 4 and alone.max_agents == 2
    assert_same_plan(solve(batch, method, replace(FAST, grouped=False)),
                     solve(alone, method, FAST), 0)


def test_initial_controls_independent_of_padding():
    two = np.ones((2, 3), bool)
    batch = make_problem(MAPS3, [two, np.ones((4, 3), bool)], 0.4, K=4, T=20, seeds=[9, 1])
    alone = make_problem(MAPS3, [two], 0.4, K=4, T=20, seeds=[9])
    torch.testing.assert_close(initial_controls(batch, FAST)[0, :2],
                               initial_controls(alone, FAST)[0])


def test_initial_logits_independent_of_padding():
    sm_alone = torch.ones(1, 2, 3, dtype=torch.bool)
    sm_batch = torch.ones(1, 4, 3, dtype=torch.bool)
    b = torch.tensor([0.4], dtype=torch.float64)
    z_alone = initial_logits(b, sm_alone, 20, [123], noise=0.1, dtype=torch.float64)
    z_batch = initial_logits(b, sm_batch, 20, [123], noise=0.1, dtype=torch.float64)
    torch.testing.assert_close(z_batch[0, :2], z_alone[0])


def test_plain_padding_given_same_init():
    """optimise_plain with an explicit init: padded agents do not affect real ones."""
    two = np.ones((2, 3), bool)
    starts2 = np.array([[0.2, 0.3], [0.7, 0.6]])
    batch = make_problem(MAPS3, [two, np.ones((4, 3), bool)], 0.4, K=4, T=20,
                         dtype=torch.float64, seeds=[9, 1], starts=[starts2, np.full((4, 2), 0.4)])
    alone = make_problem(MAPS3, [two], 0.4, K=4, T=20, dtype=torch.float64, seeds=[9],
                         starts=[starts2])
    v_alone = initial_controls(alone, FAST)
    v_batch = initial_controls(batch, FAST).clone()
    v_batch[0, :2] = v_alone[0]
    v_batch[0, 2:] = 5.0  # padded agents: wild controls
    b = optimise_plain(batch, replace(FAST, grouped=False), init=v_batch)
    a = optimise_plain(alone, FAST, init=v_alone)
    torch.testing.assert_close(b.positions[0, :2], a.positions[0], atol=1e-10, rtol=0)
    assert b.record.loss[0] == pytest.approx(a.record.loss[0], rel=1e-10)


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------


def _hand_made_plan(p, seed=0):
    rng = np.random.default_rng(seed)
    S, M, T, N = p.n_setups, p.max_agents, p.T, p.n_objectives
    pos = rng.uniform(size=(S, M, T, 2)) * np.array(p.domain.lengths)
    samples = np.zeros((S, M, T, N), bool)
    onboard = (p.sensor_mask & p.agent_mask[..., None]).numpy()
    for s in range(S):
        for m in range(M):
            for t in range(T):
                choices = np.flatnonzero(onboard[s, m])
                if choices.size and rng.uniform() < 0.5:
                    samples[s, m, t, rng.choice(choices)] = True
    return torch.as_tensor(pos), torch.as_tensor(samples)


def test_evaluate_matches_score_trajectory():
    L = (1.4, 0.9)
    maps = RNG.uniform(0.0, 1.0, size=(2, 3, 9, 7))
    teams = [np.array([[1, 0, 1], [0, 1, 0]], bool), np.array([[1, 1, 1]], bool)]
    K = 5
    p = make_problem(maps, teams, 0.5, K=K, T=12, domain=L, dtype=torch.float64,
                     combine_weights=[[0.2, 0.3, 0.5], [1.0, 1.0, 2.0]])
    pos, samples = _hand_made_plan(p)
    ev = evaluate(p, pos, samples)
    assert ev.metric.shape == (2, 3) and ev.n_samples.shape == (2, 3)
    for s in range(2):
        m = int(p.team_sizes[s])
        for i in range(3):
            sel = samples[s, :m, :, i].numpy()
            pts = pos[s, :m].numpy()[sel]
            assert ev.n_samples[s, i] == sel.sum()
            expected = score_trajectory(pts, maps[s, i], domain=L, K=K)
            assert ev.metric[s, i] == pytest.approx(expected, rel=1e-10)
        # combined map: the whole (real) team trajectory on sum_i w_i density_i
        w = p.combine_weights[s].numpy()
        combined_map = np.einsum("n,nij->ij", w, p.densities[s].numpy())
        expected = score_trajectory(pos[s, :m].reshape(-1, 2).numpy(), combined_map, domain=L,
                                    K=K)
        assert ev.combined[s] == pytest.approx(expected, rel=1e-10)
    assert ev.total_samples.tolist() == samples.sum(dim=(1, 2, 3)).tolist()
    assert np.all(ev.max_excursion == 0)


def test_evaluate_zero_sample_sensor_and_excursion():
    K = 4
    p = make_problem(MAPS3, [np.ones((2, 3), bool), np.ones((1, 3), bool)], 0.5, K=K, T=6,
                     dtype=torch.float64)
    pos = torch.full((2, 2, 6, 2), 0.5, dtype=torch.float64)
    pos[0, 1, 3] = torch.tensor([1.3, -0.4], dtype=torch.float64)  # 0.5 outside
    pos[1, 1] = 7.0  # padded agent far outside: ignored
    samples = torch.zeros(2, 2, 6, 3, dtype=torch.bool)
    samples[0, 0, :3, 0] = True
    samples[0, 1, 4, 2] = True
    samples[1, 0, 1, 1] = True
    ev = evaluate(p, pos, samples)
    lam = metric_weights(K)
    xi = p.xi.numpy()
    assert ev.n_samples.tolist() == [[3, 0, 1], [0, 1, 0]]
    assert np.all(np.isfinite(ev.metric))
    for s, i in [(0, 1), (1, 0), (1, 2)]:
        assert ev.metric[s, i] == pytest.approx(float((lam * xi[s, i] ** 2).sum()), rel=1e-12)
    assert ev.max_excursion[0] == pytest.approx(0.5, rel=1e-12)
    assert ev.max_excursion[1] == 0.0
    with pytest.raises(ValueError, match="positions must have shape"):
        evaluate(p, pos[:, :, :5], samples)


def test_evaluate_float32_plan_in_float64():
    p32 = make_problem(MAPS3, np.ones((2, 3), bool), 0.5, K=4, T=8)
    p64 = make_problem(MAPS3, np.ones((2, 3), bool), 0.5, K=4, T=8, dtype=torch.float64)
    pos, samples = _hand_made_plan(p64, seed=3)
    e32 = evaluate(p32, pos.float(), samples)
    e64 = evaluate(p64, pos, samples)
    assert e32.metric.dtype == np.float64
    np.testing.assert_allclose(e32.metric, e64.metric, rtol=1e-5)


# ---------------------------------------------------------------------------------------------
# Optimisation quality
# ---------------------------------------------------------------------------------------------


def test_optimiser_reduces_plain_loss():
    p = make_problem(MAPS3, [np.ones((2, 3), bool), np.ones((1, 3), bool)], 0.5, K=5, T=30,
                     dtype=torch.float64)
    traj = plain_trajectory(p, SolverSettings(iterations=100, log_every=1))
    hist = traj.record.history
    assert hist.shape == (100, 2)
    final = traj.record.loss
    assert np.all(final < 0.7 * hist[0])
    assert np.all(final <= hist.min(0) + 1e-6)
    assert traj.record.iterations == 100
    assert set(traj.record.per_setup()) >= {"loss", "combined", "boundary", "control"}


def test_mosse_relaxed_count_close_to_budget_and_loss_drops():
    p = make_problem(MAPS3, [np.ones((2, 3), bool), np.array([[1, 0, 1], [0, 1, 0]], bool)],
                     [0.25, 0.5], K=4, T=30, dtype=torch.float64)
    joint = optimise_mosse(p, SolverSettings(iterations=300, log_every=10))
    lam, rec = joint.decisions, joint.record
    n = p.n_samples.numpy()
    relaxed = rec.terms["relaxed_samples"]
    assert np.all(np.abs(relaxed - n) < 0.2 * n), (relaxed, n)
    np.testing.assert_allclose(lam.sum(dim=(1, 2, 3)).numpy(), relaxed, rtol=1e-10)
    assert np.all(rec.loss < rec.history[0])
    assert torch.all(lam[1, 0, :, 1] == 0) and torch.all(lam[1, 1, :, [0, 2]] == 0)


def test_max_excursion_small_after_optimisation():
    starts = [np.array([[0.01, 0.01], [0.99, 0.5]]), np.array([[0.5, 0.99]])]
    p = make_problem(MAPS3, [np.ones((2, 3), bool), np.ones((1, 3), bool)], 0.3, K=4, T=30,
                     dtype=torch.float64, starts=starts)
    x0 = p.dynamics.rollout(p.start_states, initial_controls(p, SolverSettings()), p.dt)
    assert float((excursion(x0, (1.0, 1.0)) * p.agent_mask[..., None]).max()) > 0.02
    for method in ("uniform", "mosse_free"):
        plan = solve(p, method, SolverSettings(iterations=150))
        ev = evaluate(p, plan.positions, plan.samples)
        assert np.all(ev.max_excursion < 1e-2), (method, ev.max_excursion)
        assert ev.total_samples.tolist() == p.n_samples.tolist()


def test_polish_keeps_samples_and_moves_trajectory():
    p = make_problem(MAPS3, np.ones((2, 3), bool), 0.3, K=4, T=15, dtype=torch.float64)
    # the polish variant spends 20 joint + 10 polish steps of its 30: same samples as 20 joint
    base = solve(p, "mosse_equal", SolverSettings(iterations=20))
    pol = solve(p, "mosse_equal_polish", FAST, polish_iterations=10)
    assert torch.equal(base.samples, pol.samples)
    assert not torch.equal(base.positions, pol.positions)
    assert "polish_loss" in pol.per_setup()
    steps = torch.linalg.vector_norm(pol.positions.diff(dim=2), dim=-1)
    assert float(steps.max()) <= p.u_max * p.dt * (1 + 1e-12)


def test_evaluation_in_chunks_equals_one_batch():
    p = mixed_problem()
    pos, samples = _hand_made_plan(p, seed=4)
    whole = evaluate(p, pos, samples)
    chunked = evaluate(p, pos, samples, chunk_points=1)  # one setup per chunk
    for field in ("metric", "n_samples", "combined", "max_excursion", "total_samples"):
        np.testing.assert_allclose(getattr(chunked, field), getattr(whole, field), rtol=1e-13,
                                   err_msg=field)
