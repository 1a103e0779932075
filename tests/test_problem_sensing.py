"""Tests for the batched problem, sensing decisions, projection and the baselines (SPEC 4, 7)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ergosense import SolverSettings, make_problem, solve
from ergosense.core.basis import Domain, FourierBasis
from ergosense.core.problem import random_starts, sample_count
from ergosense.core.sensing import initial_logits, option_mask, relaxed_decisions
from ergosense.sampling.baselines import density_at, heuristic_samples, uniform_samples
from ergosense.sampling.projection import project
from ergosense.sampling.quotas import quotas

RNG = np.random.default_rng(12345)
MAPS3 = RNG.uniform(0.1, 1.0, size=(3, 8, 6))


def positions_for(problem, seed=0):
    """Random in-domain positions ``(S, M, T, 2)`` for a problem."""
    rng = np.random.default_rng(seed)
    S, M, T = problem.n_setups, problem.max_agents, problem.T
    pos = rng.uniform(size=(S, M, T, 2)) * np.array(problem.domain.lengths)
    return torch.as_tensor(pos, dtype=problem.dtype)


# ---------------------------------------------------------------------------------------------
# make_problem
# ---------------------------------------------------------------------------------------------


def test_make_problem_shapes_padding_and_counts():
    teams = [
        np.array([[1, 1, 1]], dtype=bool),
        np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=bool),
        np.array([[1, 1, 0], [0, 0, 1]], dtype=bool),
    ]
    budgets = [0.1, 0.25, 0.85]
    T, K = 20, 5
    p = make_problem(MAPS3, teams, budgets, K=K, T=T, seeds=[4, 5, 6], domain=(1.5, 1.0))
    assert p.n_setups == 3 and p.n_objectives == 3 and p.max_agents == 3
    assert p.xi.shape == (3, 3, K, K)
    assert p.xi_combined.shape == (3, K, K)
    assert p.densities.shape == (3, 3, 8, 6)
    assert p.starts.shape == (3, 3, 2)
    assert p.sensor_mask.shape == (3, 3, 3) and p.sensor_mask.dtype == torch.bool
    assert p.agent_mask.shape == (3, 3) and p.agent_mask.dtype == torch.bool
    assert p.dtype == torch.float32 and p.T == T
    assert p.agent_mask.tolist() == [[True, False, False], [True, True, True], [True, True, False]]
    assert p.team_sizes.tolist() == [1, 3, 2]
    for s, team in enumerate(teams):
        m = team.shape[0]
        assert np.array_equal(p.sensor_mask[s, :m].numpy(), team)
        assert not p.sensor_mask[s, m:].any()  # padded agents carry nothing
    expected_n = [round(b * m * T) for b, m in zip(budgets, [1, 3, 2], strict=True)]
    assert p.n_samples.tolist() == expected_n == [2, 15, 34]
    assert p.seeds.tolist() == [4, 5, 6]
    assert np.allclose(p.budget.numpy(), budgets)
    # densities are normalised: sum * cell area = 1
    area = Domain(1.5, 1.0).cell_area((8, 6))
    np.testing.assert_allclose(p.densities.double().sum(dim=(-2, -1)).numpy() * area, 1.0,
                               rtol=1e-6)
    # the default combined map is the equal-weight mean
    np.testing.assert_allclose(p.combine_weights.numpy(), 1.0 / 3.0, rtol=1e-6)
    np.testing.assert_allclose(p.xi_combined.numpy(), p.xi.mean(1).numpy(), rtol=1e-5, atol=1e-7)
    # starts of real agents lie inside the domain
    for s, m in enumerate([1, 3, 2]):
        st_ = p.starts[s, :m].numpy()
        assert np.all(st_ >= 0) and np.all(st_ <= np.array([1.5, 1.0]))


def test_n_samples_rounding_and_at_least_one():
    assert sample_count(0.25, 1, 10) == 2  # round half to even
    assert sample_count(0.35, 1, 10) == round(0.35 * 10)
    assert sample_count(1e-6, 1, 10) == 1
    assert sample_count(1.0, 3, 7) == 21
    p = make_problem(MAPS3, np.ones((1, 3), bool), 1e-3, T=10, K=3)
    assert int(p.n_samples[0]) == 1


def test_make_problem_maps_per_setup_and_dtype():
    maps = RNG.uniform(0.1, 1, size=(2, 3, 5, 5))
    p = make_problem(maps, np.ones((2, 3), bool), 0.5, K=4, T=5, dtype=torch.float64)
    assert p.n_setups == 2 and p.dtype == torch.float64
    basis = FourierBasis(4)
    np.testing.assert_allclose(p.xi.numpy(), basis.map_coefficients(maps), rtol=1e-13)
    # a (S, M, N) team array is S setups
    p2 = make_problem(MAPS3, np.ones((4, 2, 3), bool), 0.5, K=3, T=5)
    assert p2.n_setups == 4 and p2.max_agents == 2


def test_seeds_and_starts_are_per_setup():
    teams = [np.ones((2, 3), bool), np.ones((3, 3), bool)]
    p = make_problem(MAPS3, teams, 0.5, K=3, T=5, seeds=[3, 7], dtype=torch.float64)
    alone = make_problem(MAPS3, [teams[1]], 0.5, K=3, T=5, seeds=[7], dtype=torch.float64)
    assert torch.equal(p.starts[1], alone.starts[0])
    ref = random_starts([2, 3], [3, 7], Domain())
    np.testing.assert_array_equal(p.starts[0, :2].numpy(), ref[0])
    np.testing.assert_array_equal(p.starts[1].numpy(), ref[1])
    # default seeds are 0 .. S-1
    assert make_problem(MAPS3, teams, 0.5, K=3, T=5).seeds.tolist() == [0, 1]
    # padded agents start at the centre (inside the domain)
    assert torch.allclose(p.starts[0, 2], torch.tensor([0.5, 0.5], dtype=torch.float64))
    # explicit starts are kept
    starts = [np.array([[0.1, 0.2], [0.3, 0.4]]), np.array([[0.5, 0.6], [0.7, 0.8], [0.9, 1.0]])]
    p3 = make_problem(MAPS3, teams, 0.5, K=3, T=5, starts=starts, dtype=torch.float64)
    np.testing.assert_array_equal(p3.starts[0, :2].numpy(), starts[0])
    np.testing.assert_array_equal(p3.starts[1].numpy(), starts[1])


def test_combine_weights_normalised_and_with_combined():
    teams = [np.ones((1, 3), bool), np.ones((2, 3), bool)]
    p = make_problem(MAPS3, teams, 0.5, K=4, T=5, combine_weights=[2.0, 1.0, 1.0],
                     dtype=torch.float64)
    np.testing.assert_allclose(p.combine_weights.numpy(), [[0.5, 0.25, 0.25]] * 2, rtol=1e-15)
    np.testing.assert_allclose(
        p.xi_combined.numpy(), np.einsum("sn,snkl->skl", p.combine_weights.numpy(), p.xi.numpy()),
        rtol=1e-13, atol=1e-16,
    )
    w = np.array([[1.0, 0.0, 3.0], [0.2, 0.2, 0.6]])
    q = p.with_combined(w)
    wn = w / w.sum(-1, keepdims=True)
    np.testing.assert_allclose(q.combine_weights.numpy(), wn, rtol=1e-15)
    np.testing.assert_allclose(
        q.xi_combined.numpy(), np.einsum("sn,snkl->skl", wn, p.xi.numpy()), rtol=1e-13,
        atol=1e-16,
    )
    # combining coefficients equals the coefficients of the combined (density) map
    dens = p.densities[0].numpy()
    direct = FourierBasis(4).map_coefficients(np.einsum("n,nij->ij", wn[0], dens))
    np.testing.assert_allclose(q.xi_combined[0].numpy(), direct, rtol=1e-12, atol=1e-15)
    assert torch.equal(p.xi, q.xi)  # original unchanged
    with pytest.raises(ValueError, match="non-negative"):
        p.with_combined([1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="positive sum"):
        p.with_combined([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="combine weights must have shape"):
        p.with_combined(np.ones((3, 3)))


def test_with_combined_wrong_length_vector_is_a_clear_error():
    p = make_problem(MAPS3, np.ones((1, 3), bool), 0.5, K=3, T=5)
    with pytest.raises(ValueError, match="combine weights must have shape"):
        p.with_combined([1.0, 1.0])


def test_select_subbatch_drops_unused_agent_columns():
    teams = [np.ones((1, 3), bool), np.ones((3, 3), bool), np.ones((2, 3), bool)]
    p = make_problem(MAPS3, teams, [0.1, 0.5, 0.85], K=3, T=5, seeds=[10, 11, 12])
    sub = p.select([2])
    assert sub.n_setups == 1 and sub.max_agents == 2
    assert sub.seeds.tolist() == [12] and sub.n_samples.tolist() == [p.n_samples[2].item()]
    assert torch.equal(sub.starts[0], p.starts[2, :2])
    sub2 = p.select([0, 2])
    assert sub2.max_agents == 2 and sub2.team_sizes.tolist() == [1, 2]


# ---------------------------------------------------------------------------------------------
# Relaxed decisions
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("temperature", [0.3, 1.0, 5.0])
def test_relaxed_decisions_structure(temperature):
    S, M, T, N = 3, 4, 7, 3
    gen = torch.Generator().manual_seed(0)
    sensor_mask = torch.rand(S, M, N, generator=gen) < 0.6
    sensor_mask[..., 0] |= ~sensor_mask.any(-1)
    agent_mask = torch.tensor([[1, 1, 1, 1], [1, 1, 0, 0], [1, 0, 0, 0]], dtype=torch.bool)
    sensor_mask[2, 1:] = True  # garbage on padded agents must not leak through
    logits = 30.0 * torch.randn(S, M, T, N + 1, generator=gen, dtype=torch.float64)
    lam = relaxed_decisions(logits, sensor_mask, agent_mask, temperature)
    assert lam.shape == (S, M, T, N)
    assert torch.all(lam >= 0) and torch.all(lam <= 1)
    assert torch.all(lam.sum(-1) <= 1 + 1e-12)
    onboard = (sensor_mask & agent_mask[..., None])[:, :, None, :].expand_as(lam)
    assert torch.all(lam[~onboard] == 0)  # exactly zero, not approximately
    assert torch.all(lam[~agent_mask] == 0)
    assert torch.all(torch.isfinite(lam))
    # the "none" option is always available: with a huge none-logit nothing is measured
    logits2 = logits.clone()
    logits2[..., -1] = 1e4
    assert torch.all(relaxed_decisions(logits2, sensor_mask, agent_mask) < 1e-30)


def test_relaxed_decisions_is_the_softmax_over_open_options():
    gen = torch.Generator().manual_seed(1)
    sensor_mask = torch.tensor([[[1, 0, 1], [0, 1, 0]]], dtype=torch.bool)
    agent_mask = torch.ones(1, 2, dtype=torch.bool)
    logits = 3.0 * torch.randn(1, 2, 4, 4, generator=gen, dtype=torch.float64)
    lam = relaxed_decisions(logits, sensor_mask, agent_mask, temperature=0.5)
    for m, open_idx in [(0, [0, 2, 3]), (1, [1, 3])]:
        ref = torch.softmax(logits[0, m][:, open_idx] / 0.5, dim=-1)
        sensors = [i for i in open_idx if i < 3]
        torch.testing.assert_close(lam[0, m][:, sensors], ref[:, : len(sensors)], rtol=1e-12,
                                   atol=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_relaxed_decisions_ignores_closed_logits(dtype):
    sensor_mask = torch.tensor([[[1, 0]]], dtype=torch.bool)  # sensor 1 not onboard
    agent_mask = torch.ones(1, 1, dtype=torch.bool)
    logits = torch.tensor([[[[0.0, 1000.0, 0.0]]]], dtype=dtype)  # closed logit dominates
    lam = relaxed_decisions(logits, sensor_mask, agent_mask)
    assert torch.all(torch.isfinite(lam))
    torch.testing.assert_close(lam[0, 0, 0], torch.tensor([0.5, 0.0], dtype=dtype))


def test_option_mask_and_initial_logits():
    sensor_mask = torch.tensor([[[1, 0], [1, 1], [1, 1]]], dtype=torch.bool)
    agent_mask = torch.tensor([[1, 1, 0]], dtype=torch.bool)
    opts = option_mask(sensor_mask, agent_mask)
    assert opts.tolist() == [[[True, False, True], [True, True, True], [False, False, True]]]
    b = torch.tensor([0.3], dtype=torch.float64)
    z = initial_logits(b, sensor_mask & agent_mask[..., None], T=5, generator_seeds=[1],
                       noise=0.0, dtype=torch.float64)
    lam = relaxed_decisions(z, sensor_mask, agent_mask)
    # measures with probability b, split equally over the onboard sensors
    np.testing.assert_allclose(lam[0, 0].sum(-1).numpy(), 0.3, rtol=1e-12)
    np.testing.assert_allclose(lam[0, 1].numpy(), 0.15, rtol=1e-12)
    assert torch.all(lam[0, 2] == 0)


# ---------------------------------------------------------------------------------------------
# Projection and quotas
# ---------------------------------------------------------------------------------------------


@st.composite
def projection_cases(draw):
    S = draw(st.integers(1, 3))
    N = draw(st.integers(1, 3))
    T = draw(st.integers(2, 6))
    M = draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**31 - 1))
    homogeneous = draw(st.booleans())
    rng = np.random.default_rng(seed)
    sizes = [int(rng.integers(1, M + 1)) for _ in range(S)]
    sizes[0] = M
    agent_mask = np.zeros((S, M), bool)
    sensor_mask = rng.uniform(size=(S, M, N)) < 0.5  # padded rows keep random garbage
    for s, m in enumerate(sizes):
        agent_mask[s, :m] = True
        if homogeneous:
            sensor_mask[s, :m] = True
        for a in range(m):
            if not sensor_mask[s, a].any():
                sensor_mask[s, a, rng.integers(N)] = True
    n = np.array([int(rng.integers(0, m * T + 1)) for m in sizes])
    # scores with ties (from a small set) or continuous
    if draw(st.booleans()):
        lam = rng.choice([0.0, 0.25, 0.5, 1.0], size=(S, M, T, N))
    else:
        lam = rng.uniform(size=(S, M, T, N))
    weights = rng.uniform(size=(S, N)) * (rng.uniform(size=(S, N)) < 0.8)
    weights[:, 0] += 0.01
    return dict(lam=lam, sensor_mask=sensor_mask, agent_mask=agent_mask, n=n, weights=weights,
                homogeneous=homogeneous)


def _t(case):
    return (
        torch.as_tensor(case["lam"]), torch.as_tensor(case["sensor_mask"]),
        torch.as_tensor(case["agent_mask"]), torch.as_tensor(case["n"]),
        torch.as_tensor(case["weights"]),
    )


@settings(max_examples=30, deadline=None)
@given(case=projection_cases(), allocation=st.sampled_from(["free", "equal", "weights"]))
def test_projection_invariants(case, allocation):
    lam, sensor_mask, agent_mask, n, weights = _t(case)
    out = project(lam, sensor_mask, agent_mask, n, allocation, weights)
    assert out.dtype == torch.bool and out.shape == lam.shape
    assert out.sum(dim=(1, 2, 3)).tolist() == case["n"].tolist()  # exactly n per setup
    assert int(out.sum(-1).max()) <= 1  # one sensor per agent and time
    onboard = (sensor_mask & agent_mask[..., None])[:, :, None, :].expand_as(out)
    assert not torch.any(out & ~onboard)  # never an absent sensor
    assert not torch.any(out[~agent_mask])  # never a padded agent

    onb = case["sensor_mask"] & case["agent_mask"][..., None]
    q = quotas(case["n"], onb, case["agent_mask"], allocation, case["weights"])
    counts = out.sum(dim=(1, 2)).numpy()  # (S, N)
    if allocation == "free":
        assert q is None
        # the kept slots are the ones with the largest onboard lambda
        score = np.where(onb[:, :, None, :], case["lam"], -np.inf).max(-1)
        taken = out.any(-1).numpy()
        for s in range(len(case["n"])):
            if taken[s].any() and (~taken[s] & case["agent_mask"][s][:, None]).any():
                free_best = score[s][~taken[s] & case["agent_mask"][s][:, None]].max()
                assert score[s][taken[s]].min() >= free_best
            # and in each kept slot the sensor of the largest lambda
            for m, t in zip(*np.nonzero(taken[s]), strict=True):
                i = int(np.flatnonzero(out[s, m, t].numpy())[0])
                assert case["lam"][s, m, t, i] == score[s, m, t]
        return
    assert q.sum(-1).tolist() == case["n"].tolist()
    carried = onb.any(1)
    assert np.all(q[~carried] == 0)
    if allocation == "equal":
        c = carried.sum(-1)
        for s in range(len(case["n"])):
            vals = q[s][carried[s]]
            assert vals.max() - vals.min() <= 1
            assert np.all(np.abs(vals - case["n"][s] / c[s]) < 1)
    else:
        share = case["weights"] * carried
        # no weight on any carried sensor: the documented fallback is an equal split
        share = np.where(share.sum(-1, keepdims=True) > 0, share, carried.astype(float))
        share = share / share.sum(-1, keepdims=True)
        assert np.all(np.abs(q - share * case["n"][:, None]) < 1)
    if case["homogeneous"]:
        # every agent carries every sensor: the quotas are always met exactly
        assert np.array_equal(counts, q)


def test_quotas_largest_remainder_examples():
    one = np.ones((1, 1, 3), bool)
    agents = np.ones((1, 1), bool)
    assert quotas(np.array([7]), one, agents, "equal").tolist() == [[3, 2, 2]]
    assert quotas(np.array([10]), one, agents, "weights", np.array([[0.5, 0.3, 0.2]])).tolist() \
        == [[5, 3, 2]]
    assert quotas(np.array([10]), one, agents, "weights", np.array([[5.0, 3.0, 2.0]])).tolist() \
        == [[5, 3, 2]]
    # 11 * (0.45, 0.35, 0.2) = (4.95, 3.85, 2.2): floors 4, 3, 2, the one left to sensor 0
    assert quotas(np.array([11]), one, agents, "weights", np.array([[0.45, 0.35, 0.2]])).tolist() \
        == [[5, 4, 2]]
    assert quotas(np.array([5]), one, agents, "free") is None
    # an uncarried sensor gets nothing
    part = np.array([[[1, 0, 1]]], bool)
    assert quotas(np.array([9]), part, agents, "equal").tolist() == [[5, 0, 4]]
    assert quotas(np.array([9]), part, agents, "weights", np.array([[1.0, 5.0, 2.0]])).tolist() \
        == [[3, 0, 6]]
    with pytest.raises(ValueError, match="needs the combination weights"):
        quotas(np.array([9]), part, agents, "weights")
    with pytest.raises(ValueError, match="unknown allocation"):
        quotas(np.array([9]), part, agents, "greedy")


def test_projection_heterogeneous_infeasible_quota_still_exact():
    # sensor 1 only on agent 1: a weights quota of 7 for it cannot be met with T = 4
    sensor_mask = torch.tensor([[[1, 0], [0, 1]]], dtype=torch.bool)
    agent_mask = torch.ones(1, 2, dtype=torch.bool)
    lam = torch.rand(1, 2, 4, 2, generator=torch.Generator().manual_seed(0))
    n = torch.tensor([8])
    out = project(lam, sensor_mask, agent_mask, n, "weights", torch.tensor([[0.1, 0.9]]))
    assert int(out.sum()) == 8
    assert out.sum(dim=(1, 2)).tolist() == [[4, 4]]
    out = project(lam, sensor_mask, agent_mask, torch.tensor([5]), "weights",
                  torch.tensor([[0.1, 0.9]]))
    assert int(out.sum()) == 5
    assert int(out[0, 1, :, 1].sum()) == 4  # every slot of sensor 1's carrier


def test_projection_free_prefers_large_lambda():
    lam = torch.zeros(1, 2, 5, 2, dtype=torch.float64)
    lam[0, 0, 3, 1] = 0.9
    lam[0, 1, 0, 0] = 0.8
    lam[0, 1, 4, 1] = 0.7
    lam[0, 0, 3, 0] = 0.6  # same slot as the 0.9: only one of the two is kept
    sensor_mask = torch.ones(1, 2, 2, dtype=torch.bool)
    out = project(lam, sensor_mask, torch.ones(1, 2, dtype=torch.bool), torch.tensor([3]))
    assert sorted(map(tuple, torch.nonzero(out[0]).tolist())) == [(0, 3, 1), (1, 0, 0), (1, 4, 1)]


def test_projection_rejects_bad_counts_and_allocation():
    lam = torch.rand(1, 2, 3, 2)
    sm = torch.ones(1, 2, 2, dtype=torch.bool)
    am = torch.tensor([[True, False]])
    with pytest.raises(ValueError, match="sample counts"):
        project(lam, sm, am, torch.tensor([4]))  # only 1 agent * 3 steps
    with pytest.raises(ValueError, match="sample counts"):
        project(lam, sm, am, torch.tensor([-1]))
    with pytest.raises(ValueError, match="unknown allocation"):
        project(lam, sm, am, torch.tensor([1]), "proportional")


# ---------------------------------------------------------------------------------------------
# Baselines
# ---------------------------------------------------------------------------------------------


def test_uniform_single_agent_round_robin_evenly_spaced():
    p = make_problem(MAPS3, np.ones((1, 3), bool), 0.5, K=3, T=12)
    out = uniform_samples(p, positions_for(p))
    n = int(p.n_samples[0])
    assert n == 6 and int(out.sum()) == n
    idx = torch.nonzero(out[0, 0]).tolist()  # (t, sensor) sorted by t
    times = [t for t, _ in idx]
    sensors = [i for _, i in idx]
    assert times == [1, 3, 5, 7, 9, 11]  # floor((j + 1/2) T / n)
    assert sensors == [0, 1, 2, 0, 1, 2]
    assert np.all(np.diff(times) == 2)


def test_uniform_heterogeneous_onboard_and_exact():
    teams = [np.array([[1, 0, 1], [0, 1, 0]], bool), np.array([[0, 0, 1], [1, 1, 0], [1, 1, 1]],
                                                              bool)]
    for b in (0.1, 0.3, 0.85, 1.0):
        p = make_problem(MAPS3, teams, b, K=3, T=10)
        out = uniform_samples(p, positions_for(p))
        assert out.sum(dim=(1, 2, 3)).tolist() == p.n_samples.tolist()
        assert int(out.sum(-1).max()) <= 1
        onboard = (p.sensor_mask & p.agent_mask[..., None])[:, :, None, :].expand_as(out)
        assert not torch.any(out & ~onboard)
        # per agent, onboard sensors are used in turn
        for s in range(2):
            for a in range(int(p.team_sizes[s])):
                used = [int(np.flatnonzero(r)[0]) for r in out[s, a].numpy() if r.any()]
                onb = np.flatnonzero(p.sensor_mask[s, a].numpy())
                assert used == [int(onb[j % onb.size]) for j in range(len(used))]


def test_uniform_spreads_measurements_over_agents():
    team = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], bool)
    p = make_problem(MAPS3, team, 0.25, K=3, T=20)
    out = uniform_samples(p, positions_for(p))
    n = int(p.n_samples[0])
    per_agent = out[0].sum(dim=(1, 2)).tolist()
    assert sum(per_agent) == n == 20
    assert max(per_agent) - min(per_agent) <= 1, per_agent  # actual: [0, 0, 20, 0]
    assert torch.all(out[0].sum(dim=(0, 1)) > 0)  # every sensor is used


def _two_cell_problem(T=40, budget=0.25):
    maps = np.ones((1, 2, 2))
    maps[0, 0, 0] = 99.0  # cell [0, 0] (x < 0.5, y < 0.5) is high-density
    p = make_problem(maps, np.ones((1, 1), bool), budget, K=2, T=T, dtype=torch.float64)
    pos = torch.zeros(1, 1, T, 2, dtype=torch.float64)
    pos[0, 0, : T // 2] = torch.tensor([0.25, 0.25])
    pos[0, 0, T // 2:] = torch.tensor([0.75, 0.75])
    return p, pos


def test_density_at_uses_ij_cells():
    maps = np.zeros((1, 4, 2))
    maps[0, 3, 0] = 1.0  # x1 in [0.75, 1], x2 in [0, 0.5]
    p = make_problem(maps + 1e-9, np.ones((1, 1), bool), 0.5, K=2, T=2, dtype=torch.float64)
    pos = torch.tensor([[[[0.8, 0.1], [0.1, 0.8]]]], dtype=torch.float64)
    d = density_at(p, pos)[0, 0, :, 0]
    assert d[0] > 1e6 * d[1]
    # outside the domain: clamped to the nearest cell
    d2 = density_at(p, torch.tensor([[[[1.3, -0.2], [-1.0, 3.0]]]], dtype=torch.float64))
    assert d2[0, 0, 0, 0] == d[0] and d2[0, 0, 1, 0] == d[1]


def test_heuristic_exact_onboard_seeded():
    teams = [np.array([[1, 0, 1], [0, 1, 0]], bool), np.array([[0, 0, 1], [1, 1, 0], [1, 1, 1]],
                                                              bool)]
    p = make_problem(MAPS3, teams, [0.3, 0.6], K=3, T=10, seeds=[1, 2])
    pos = positions_for(p)
    a = heuristic_samples(p, pos, seed=0)
    assert a.sum(dim=(1, 2, 3)).tolist() == p.n_samples.tolist()
    assert int(a.sum(-1).max()) <= 1
    onboard = (p.sensor_mask & p.agent_mask[..., None])[:, :, None, :].expand_as(a)
    assert not torch.any(a & ~onboard)
    assert not torch.any(a[~p.agent_mask])
    assert torch.equal(a, heuristic_samples(p, pos, seed=0))
    assert not torch.equal(a, heuristic_samples(p, pos, seed=1))
    # a setup's draw does not depend on the batch (per-setup seeds)
    alone = heuristic_samples(p.select([0]), pos[:1, :2], seed=0)
    assert torch.equal(alone[0], a[0, :2])


def test_heuristic_prefers_high_density_slots():
    p, pos = _two_cell_problem()
    n = int(p.n_samples[0])
    assert n == 10
    high = []
    for seed in range(20):
        out = heuristic_samples(p, pos, seed=seed)
        assert int(out.sum()) == n
        high.append(int(out[0, 0, :20].sum()))
    assert np.mean(high) > 0.9 * n
    # uniform, by contrast, splits evenly
    assert int(uniform_samples(p, pos)[0, 0, :20].sum()) == 5


def test_heuristic_sampling_frequencies_match_sequential_draw():
    """Inclusion frequencies equal those of sequential sampling without replacement."""
    maps = np.array([[[3.0, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, 5.0]]])
    T = 3
    p = make_problem(maps, np.ones((1, 2), bool), 2 / 3, K=2, T=T, dtype=torch.float64)
    assert int(p.n_samples[0]) == 2
    pos = torch.tensor([[[[0.25, 0.25], [0.75, 0.75], [0.25, 0.75]]]], dtype=torch.float64)
    prob = density_at(p, pos)[0, 0].numpy()  # (T, N)
    # exact: draw a triple w.p. proportional to p, remove its slot, draw again
    triples = [(t, i) for t in range(T) for i in range(2)]
    incl = {tr: 0.0 for tr in triples}
    total = prob.sum()
    for a, b in itertools.permutations(triples, 2):
        if a[0] == b[0]:
            continue
        pa = prob[a] / total
        pb = prob[b] / (total - prob[a[0]].sum())
        incl[a] += pa * pb
        incl[b] += pa * pb
    draws = 3000
    freq = {tr: 0 for tr in triples}
    for seed in range(draws):
        out = heuristic_samples(p, pos, seed=seed)[0, 0].numpy()
        for t, i in zip(*np.nonzero(out), strict=True):
            freq[(int(t), int(i))] += 1
    for tr in triples:
        q = incl[tr]
        sigma = math.sqrt(q * (1 - q) / draws)
        assert abs(freq[tr] / draws - q) < 4.5 * sigma + 1e-3, (tr, freq[tr] / draws, q)


def test_heuristic_zero_density_slots_still_give_n():
    maps = np.zeros((1, 4, 4))
    maps[0, 0, 0] = 1.0  # positive only in one cell
    T = 10
    p = make_problem(maps, np.ones((1, 1), bool), 0.5, K=3, T=T, dtype=torch.float64)
    pos = torch.full((1, 1, T, 2), 0.9, dtype=torch.float64)
    pos[0, 0, [2, 7]] = torch.tensor([0.1, 0.1], dtype=torch.float64)  # two positive slots
    out = heuristic_samples(p, pos, seed=3)
    assert int(out.sum()) == int(p.n_samples[0]) == 5
    assert out[0, 0, 2, 0] and out[0, 0, 7, 0]  # the positive slots are always taken
    # zero-density slots are taken by index
    assert torch.nonzero(out[0, 0, :, 0]).flatten().tolist() == [0, 1, 2, 3, 7]


# ---------------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------------

TEAM = np.ones((2, 3), bool)


@pytest.mark.parametrize(
    "maps, match",
    [
        (np.where(np.arange(8)[None, :, None] == 3, np.nan, MAPS3), "NaN"),
        (np.where(np.arange(8)[None, :, None] == 3, np.inf, MAPS3), "NaN/inf"),
        (MAPS3 - 0.5, "negative"),
        (np.concatenate([MAPS3[:2], np.zeros((1, 8, 6))]), r"zero everywhere"),
        (np.ones(6), r"grid of shape"),
        (np.ones((8, 6)), r"maps must have shape \(S, N, G1, G2\) or \(N, G1, G2\)"),
        (np.ones((1, 1, 3, 8, 6)), r"maps must have shape \(S, N, G1, G2\)"),
        (np.ones((3, 1, 6)), r"at least 2 x 2"),
    ],
)
def test_make_problem_rejects_bad_maps(maps, match):
    with pytest.raises(ValueError, match=match):
        make_problem(maps, TEAM, 0.5, K=3, T=5)


def test_make_problem_rejects_non_numeric_maps():
    with pytest.raises(TypeError, match="numeric"):
        make_problem(np.array([["a", "b"], ["c", "d"]]), TEAM, 0.5, K=3, T=5)


@pytest.mark.parametrize("budget", [0, 0.0, -0.1, 1.5, float("nan"), float("inf")])
def test_make_problem_rejects_bad_budget(budget):
    with pytest.raises(ValueError, match=r"budget must be a fraction in \(0, 1\]"):
        make_problem(MAPS3, TEAM, budget, K=3, T=5)


def test_make_problem_rejects_bad_budget_in_array():
    with pytest.raises(ValueError, match="budget"):
        make_problem(MAPS3, [TEAM, TEAM], [0.5, 1.2], K=3, T=5)


@pytest.mark.parametrize(
    "teams, match",
    [
        (np.zeros((0, 3), bool), "team 0 is empty"),
        ([np.ones((1, 3), bool), np.zeros((0, 3), bool)], "team 1 is empty"),
        (np.array([[1, 1, 1], [0, 0, 0]], bool), r"agent\(s\) \[1\] carry no sensor"),
        (np.array([[1, 0, 1], [1, 0, 0]], bool), r"sensor\(s\) \[1\] are carried by no agent"),
        (np.ones((2, 2), bool), r"team 0 must have shape \(M, 3\)"),
        (np.ones(3, bool), r"teams must be \(M, N\), \(S, M, N\)"),
        ([], "teams is empty"),
        ([TEAM, TEAM], r"maps give 3 setups but teams give 2; expected equal"),
    ],
)
def test_make_problem_rejects_bad_teams(teams, match):
    maps = MAPS3
    if isinstance(teams, list) and len(teams) == 2 and teams[0] is TEAM:
        maps = np.stack([MAPS3] * 3)  # 3 setups of maps vs 2 teams
    with pytest.raises(ValueError, match=match):
        make_problem(maps, teams, 0.5, K=3, T=5)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(T=1), ValueError, r"T \(time steps\) must be an integer >= 2"),
        (dict(T=0), ValueError, r"T \(time steps\)"),
        (dict(T=2.5), TypeError, r"T \(time steps\)"),
        (dict(K=0), ValueError, r"K \(wave numbers per axis\) must be an integer >= 2"),
        (dict(K=-3), ValueError, r"K \(wave numbers"),
        (dict(dt=0.0), ValueError, "dt must be a positive"),
        (dict(u_max=-1.0), ValueError, "u_max must be a positive"),
        (dict(u_max=float("nan")), ValueError, "u_max"),
        (dict(domain=(1.0, 0.0)), ValueError, "domain L2"),
        (dict(starts=[np.array([[0.5, 0.5], [1.2, 0.5]])]), ValueError, "inside the domain"),
        (dict(starts=[np.array([[0.5, -0.01], [0.2, 0.5]])]), ValueError, "inside the domain"),
        (dict(starts=[np.array([[0.5, np.nan], [0.2, 0.5]])]), ValueError, "inside the domain"),
        (dict(starts=[np.array([[0.5, 0.5]])]), ValueError, r"starts\[0\] must have shape"),
        (dict(starts=np.zeros((2, 2, 2))), ValueError, r"starts must have shape \(1, M, 2\)"),
        (dict(seeds=[1, 2]), ValueError, r"seeds must have shape \(1,\)"),
        (dict(objective_names=["a"]), ValueError, "objective_names must have 3"),
        (dict(combine_weights=[1.0, -1.0, 0.0]), ValueError, "non-negative"),
    ],
)
def test_make_problem_rejects_bad_parameters(kwargs, exc, match):
    args = dict(K=3, T=5)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        make_problem(MAPS3, TEAM, 0.5, **args)


def test_starts_inside_non_square_domain_accepted():
    p = make_problem(MAPS3, TEAM, 0.5, K=3, T=5, domain=(2.0, 1.0),
                     starts=[np.array([[1.5, 0.5], [2.0, 1.0]])])
    assert p.starts[0, 0, 0] == 1.5
    with pytest.raises(ValueError, match="inside the domain"):
        make_problem(MAPS3, TEAM, 0.5, K=3, T=5, domain=(2.0, 1.0),
                     starts=[np.array([[0.5, 1.5], [0.2, 0.2]])])


def test_solve_rejects_unknown_method_and_dynamics():
    p = make_problem(MAPS3, TEAM, 0.5, K=3, T=5)
    with pytest.raises(ValueError, match=r"unknown method 'mosse_nope'; expected one of"):
        solve(p, "mosse_nope", SolverSettings(iterations=1))
    with pytest.raises(ValueError, match=r"unknown dynamics 'car'; expected one of"):
        make_problem(MAPS3, TEAM, 0.5, K=3, T=5, dynamics="car")
    with pytest.raises(TypeError, match="dynamics"):  # a problem's part, not a solver setting
        SolverSettings(iterations=1, dynamics="unicycle")


def test_more_wave_numbers_than_map_cells_warn_of_aliasing():
    """Sampled at the G cell centres of an axis (SPEC 1), cos(G pi x / L) is zero and wave
    number k > G reads as minus 2G - k: the map's coefficients there are not the map's."""
    import warnings

    from ergosense.core.basis import Domain as _Domain
    from ergosense.core.basis import FourierBasis

    maps = np.random.default_rng(0).random((1, 2, 4, 6))
    with pytest.warns(UserWarning, match=r"K=6 wave numbers per axis exceed the 4x6 map grid.*"
                                         r"use K <= 4"):
        make_problem(maps, np.ones((1, 2), bool), 0.25, K=6, T=10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_problem(maps, np.ones((1, 2), bool), 0.25, K=4, T=10)
    # the aliasing the warning states, on the 4-cell axis: k = 4 is zero, k = 5 is minus k = 3
    xi = FourierBasis(6, _Domain(1.0, 1.0)).map_coefficients(maps[0, 0])
    np.testing.assert_allclose(xi[4], 0.0, atol=1e-12)
    np.testing.assert_allclose(xi[5], -xi[3], rtol=1e-10, atol=1e-12)
