"""Reliability properties of the public API: random valid problems, numerical safety, divergence
isolation and determinism (of plans, of batching, and of a whole sweep cell).

Everything here is tiny (K 3-5, T 8-20, grids 4..16, 5-30 Adam steps) so that the file runs in a
few seconds on two shared cores. Hypothesis runs are derandomized (reproducible in CI).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ergosense
from ergosense import SolverSettings, evaluate, make_problem, method_names, solve
from ergosense.core.basis import FourierBasis
from ergosense.core.solver import Solver
from ergosense.experiment import runner
from ergosense.maps import synthetic_maps

METHODS = method_names()
from _config import resolved  # noqa: E402

# random problems include coarse grids with more wave numbers than cells per axis: make_problem
# warns of the aliasing (tested in test_problem_sensing.py), and the plans must stay valid anyway
pytestmark = pytest.mark.filterwarnings("ignore:K=.* wave numbers per axis exceed:UserWarning")
PROPERTY = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
CHEAP = settings(max_examples=40, deadline=None, derandomize=True, database=None)


# =========================================================================== strategies


@st.composite
def sensor_suites(draw, n_sensors: int) -> np.ndarray:
    """A team ``(M, N)`` with 1-4 agents, each carrying >= 1 sensor, every sensor carried."""
    M = draw(st.integers(1, 4))
    codes = draw(st.lists(st.integers(1, 2**n_sensors - 1), min_size=M, max_size=M))
    team = ((np.array(codes)[:, None] >> np.arange(n_sensors)) & 1).astype(bool)
    for i in range(n_sensors):
        if not team[:, i].any():
            team[draw(st.integers(0, M - 1)), i] = True
    return team


def random_maps(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """Non-negative maps with some exactly-zero cells and positive mass in every map."""
    rng = np.random.default_rng(seed)
    maps = rng.uniform(0.0, 1.0, size=shape) ** 3
    maps = np.where(rng.random(shape) < 0.3, 0.0, maps)
    flat = maps.reshape(-1, shape[-2] * shape[-1])
    flat[np.arange(flat.shape[0]), rng.integers(0, flat.shape[1], flat.shape[0])] += 1.0
    return flat.reshape(shape)


budgets = st.one_of(st.just(1.0), st.just(0.01), st.floats(0.01, 1.0))


@st.composite
def problems(draw):
    S = draw(st.integers(1, 3))
    N = draw(st.integers(1, 3))
    G1, G2 = draw(st.integers(4, 16)), draw(st.integers(4, 16))
    L1, L2 = draw(st.floats(0.5, 3.0)), draw(st.floats(0.5, 3.0))
    teams = [draw(sensor_suites(N)) for _ in range(S)]
    weights = draw(st.one_of(
        st.none(),
        st.lists(st.sampled_from([0.0, 0.1, 0.5, 1.0, 3.0]), min_size=N, max_size=N).filter(
            lambda w: sum(w) > 0),
    ))
    return make_problem(
        random_maps(draw(st.integers(0, 2**32 - 1)), (S, N, G1, G2)),
        teams,
        draw(st.lists(budgets, min_size=S, max_size=S)),
        combine_weights=weights,
        seeds=draw(st.lists(st.integers(0, 10**6), min_size=S, max_size=S)),
        K=draw(st.integers(3, 5)),
        T=draw(st.integers(8, 20)),
        domain=(L1, L2),
        one_sensor_at_a_time=draw(st.booleans()),
        dtype=draw(st.sampled_from([torch.float32, torch.float64])),
    )


def assert_counts_follow_the_budget(problem, counts) -> None:
    """``counts`` ``(S,)`` are ``round(b M T)`` (at least 1): within half a measurement of the
    budget's share (the stored budget may be float32: a half-way case can round either way)."""
    share = problem.budget.double().cpu().numpy() * problem.team_sizes.cpu().numpy() * problem.T
    counts = np.asarray(counts)
    assert (counts >= 1).all(), counts
    near = np.abs(counts - share) <= 0.5 + 1e-6 * np.maximum(share, 1)
    assert (near | ((counts == 1) & (share < 1))).all(), (counts, share)


def assert_valid_plan(problem, plan, *, excursion_tol: float | None):
    """Invariants every plan of every method must satisfy."""
    S, M, T, N = problem.n_setups, problem.max_agents, problem.T, problem.n_objectives
    assert plan.positions.shape == (S, M, T, 2)
    assert plan.samples.shape == (S, M, T, N) and plan.samples.dtype == torch.bool
    assert torch.isfinite(plan.positions).all()
    samples = plan.samples.cpu()
    onboard = (problem.sensor_mask & problem.agent_mask.unsqueeze(-1)).cpu()
    assert not (samples & ~onboard[:, :, None, :]).any(), "sample from a sensor the agent lacks"
    assert not samples[~problem.agent_mask.cpu()].any(), "sample on a padded agent"
    if problem.one_sensor_at_a_time:
        assert int(samples.sum(-1).max()) <= 1, "two sensors at once on one agent"
    if plan.relaxed is not None:
        lam = plan.relaxed.detach().cpu()
        assert torch.isfinite(lam).all()
        assert lam.min() >= 0 and lam.max() <= 1
        assert not (lam * ~onboard[:, :, None, :]).any()
    ev = evaluate(problem, plan.positions, plan.samples)
    assert np.isfinite(ev.metric).all() and np.isfinite(ev.combined).all()
    assert np.isfinite(ev.max_excursion).all()
    np.testing.assert_array_equal(ev.total_samples, problem.n_samples.cpu().numpy())
    assert_counts_follow_the_budget(problem, ev.total_samples)
    np.testing.assert_array_equal(ev.n_samples.sum(-1), ev.total_samples)
    if excursion_tol is not None:
        assert ev.max_excursion.max() < excursion_tol * max(problem.domain.lengths), (
            ev.max_excursion)
    return ev


# =========================================================================== random problems


@PROPERTY
@given(problem=problems(), method=st.sampled_from(METHODS), iterations=st.integers(10, 30))
def test_every_method_gives_a_valid_plan_on_random_problems(problem, method, iterations):
    """Any valid problem (1-3 setups, heterogeneous teams of 1-4, 1-3 objectives, budgets in
    (0, 1] including 1.0 and 0.01, maps 4..16 with G1 != G2, domains [0.5, 3]^2, with and
    without one-sensor-at-a-time, float32/float64) and any method: finite positions, relaxed
    decisions and metrics; exactly ``n = max(1, round(b M T))`` samples; only onboard sensors of
    real agents; at most one sensor per agent and time when required; no divergence.

    Boundary tolerance: with the default settings (u_max 0.5, dt 0.1, boundary weight 1e3) and
    10-30 Adam steps, every real agent stays within ``0.05 * max(L1, L2)`` of the domain
    (observed worst case ~0.004; starts are drawn in the inner 80% of the domain).
    """
    event(f"method={method}")
    event(f"one_sensor_at_a_time={problem.one_sensor_at_a_time}")
    plan = solve(problem, method, SolverSettings(iterations=iterations))
    assert_valid_plan(problem, plan, excursion_tol=0.05)
    if plan.record is not None:  # geometric baselines optimise nothing
        terms = plan.per_setup()
        assert np.isfinite(terms["loss"]).all()
        assert not terms["diverged"].any() and (terms["diverged_at"] == -1).all()


@pytest.mark.parametrize("method", METHODS)
@settings(PROPERTY, max_examples=4)
@given(problem=problems(), iterations=st.integers(10, 30))
def test_each_method_gives_a_valid_plan_on_random_problems(method, problem, iterations):
    """The property above for every method explicitly (the drawn method above is biased)."""
    plan = solve(problem, method, SolverSettings(iterations=iterations))
    assert_valid_plan(problem, plan, excursion_tol=0.05)
    assert plan.record is None or not plan.per_setup()["diverged"].any()


@CHEAP
@given(problem=problems(), data=st.data())
def test_select_and_with_budget_keep_per_setup_data(problem, data):
    S = problem.n_setups
    idx = data.draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=4), label="idx")
    sub = problem.select(idx)
    assert sub.n_setups == len(idx)
    torch.testing.assert_close(sub.xi, problem.xi[idx], rtol=0, atol=0)
    assert torch.equal(sub.seeds, problem.seeds[idx])
    assert torch.equal(sub.team_sizes, problem.team_sizes[idx])
    assert sub.max_agents == int(problem.team_sizes[idx].max())
    new = data.draw(st.lists(budgets, min_size=len(idx), max_size=len(idx)), label="budgets")
    moved = sub.with_budget(new)
    assert_counts_follow_the_budget(moved, moved.n_samples.numpy())
    sizes = moved.team_sizes.tolist()
    exact = [max(1, round(b * m * moved.T)) for b, m in zip(new, sizes, strict=True)]
    np.testing.assert_array_equal(moved.n_samples.numpy(), exact)  # from the budgets as given
    assert moved.budget.tolist() == pytest.approx(new)


@CHEAP
@given(seed=st.integers(0, 2**32 - 1), exponent=st.floats(-300.0, 307.0),
       G1=st.integers(2, 16), G2=st.integers(2, 16))
def test_map_coefficients_invariant_to_map_scale(seed, exponent, G1, G2):
    """A map and the same map times ``10**e`` (-300 <= e <= 307) have the same coefficients."""
    maps = random_maps(seed, (2, G1, G2))
    basis = FourierBasis(4, ergosense.Domain(1.3, 0.6))
    np.testing.assert_allclose(basis.map_coefficients(maps * 10.0**exponent),
                               basis.map_coefficients(maps), rtol=1e-10, atol=1e-12)


def test_map_normalisation_does_not_overflow_for_huge_finite_maps():
    """Finite maps whose sum exceeds the float64 range normalise like any other map."""
    maps = random_maps(3, (2, 8, 8)) + 0.5
    huge = maps / maps.max() * 1e307  # finite, passes check_maps; sum over 64 cells > 1.8e308
    ref = make_problem(maps, np.ones((1, 2), bool), 0.5, K=4, T=8, dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # see the xfail below
        big = make_problem(huge, np.ones((1, 2), bool), 0.5, K=4, T=8,
                           dtype=torch.float64)
    torch.testing.assert_close(big.xi, ref.xi, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(big.densities, ref.densities, rtol=1e-10, atol=1e-12)


def test_validating_huge_finite_maps_warns_nothing():
    huge = random_maps(3, (2, 8, 8)) * 1e307 + 1e307
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_problem(huge, np.ones((1, 2), bool), 0.5, K=3, T=8)


# =========================================================================== numerical safety

MIXED_TEAMS = [np.array([[1, 0], [0, 1], [1, 1]], bool), np.array([[1, 1]], bool)]
GRID = (12, 10)


def extreme_maps(kind: str) -> np.ndarray:
    rng = np.random.default_rng(11)
    if kind == "one_hot_cell":
        maps = np.zeros((2, 2, *GRID))
        for s, i, a, b in [(0, 0, 3, 4), (0, 1, 11, 0), (1, 0, 0, 9), (1, 1, 6, 6)]:
            maps[s, i, a, b] = 1.0
        return maps
    if kind == "near_uniform":
        return 1.0 + 1e-12 * rng.standard_normal((2, 2, *GRID))
    return 10.0 ** rng.uniform(-30.0, 0.0, (2, 2, *GRID))  # huge dynamic range


@pytest.mark.parametrize("kind", ["one_hot_cell", "near_uniform", "huge_range"])
def test_extreme_maps_give_finite_plans(kind):
    problem = make_problem(extreme_maps(kind), MIXED_TEAMS, [0.4, 1.0], K=4, T=12,
                           domain=(1.3, 0.7), seeds=[5, 6])
    for method in METHODS:
        plan = solve(problem, method, SolverSettings(iterations=10))
        assert_valid_plan(problem, plan, excursion_tol=0.05)
        assert plan.record is None or np.isfinite(plan.per_setup()["loss"]).all(), method


@pytest.mark.parametrize("u_max", [1e-6, 1e2])
@pytest.mark.parametrize("lr", [1e-8, 1e4])
def test_extreme_learning_rates_and_speeds_give_finite_plans(lr, u_max):
    """Tiny/huge step sizes and control bounds: never a NaN/inf position, decision or metric
    (positions may leave the domain for u_max = 100: no excursion bound is asserted)."""
    maps = np.random.default_rng(4).uniform(0.1, 1.0, (2, 2, *GRID))
    problem = make_problem(maps, MIXED_TEAMS, [0.4, 1.0], K=4, T=12, domain=(1.3, 0.7),
                           u_max=u_max, seeds=[1, 2])
    sets = SolverSettings(iterations=15, lr=lr, lr_sensing=lr)
    for method in ["uniform", "heuristic", "mosse_free_polish", "mosse_weights"]:
        plan = solve(problem, method, sets)
        assert_valid_plan(problem, plan, excursion_tol=None)
        terms = plan.per_setup()
        assert (np.isfinite(terms["loss"]) | terms["diverged"]).all(), method


# --------------------------------------------------------------------------- divergence guard

START = torch.tensor([[1.0, -2.0], [0.5, 3.0], [-1.5, 0.25]], dtype=torch.float64)
TARGET = torch.tensor([[0.3, 0.1], [-0.2, 0.4], [0.9, -0.7]], dtype=torch.float64)


def toy_run(rows, iterations, nan_from=None, nan_below=None):
    """Adam through :class:`Solver` on ``loss_s = |p_s - target_s|^2`` for setups ``rows``.

    ``nan_from=k``: the second row's loss is NaN from iteration ``k`` on (its gradient stays
    finite). ``nan_below=c``: the second row's loss is NaN wherever ``p[1, 0] < c``.
    """
    target = TARGET[rows]
    calls = [0]

    def loss_fn(params, iteration):
        p = params["p"]
        loss = ((p - target) ** 2).sum(-1)
        off = torch.zeros_like(loss)
        if nan_from is not None and calls[0] >= nan_from:
            off[1] = float("nan")
        if nan_below is not None and float(p.detach()[1, 0]) < nan_below:
            off[1] = float("nan")
        calls[0] += 1
        return loss + off, {"square": loss.detach()}

    record = Solver(loss_fn, SolverSettings(iterations=iterations)).solve(
        {"p": START[rows].clone()}, {"p": 0.1})
    return record.params["p"], record


def test_diverged_setup_is_flagged_frozen_and_isolated():
    k, iters = 5, 12
    params, record = toy_run([0, 1, 2], iters, nan_from=k)
    alone, alone_record = toy_run([0, 2], iters)
    # the other setups end bitwise as without the diverging one
    assert torch.equal(params[[0, 2]], alone[[0, 1]])
    np.testing.assert_array_equal(record.loss[[0, 2]], alone_record.loss)
    np.testing.assert_array_equal(record.diverged, [False, True, False])
    np.testing.assert_array_equal(record.diverged_at, [-1, k, -1])
    # the diverging setup is held at its last iterate with a finite loss: p_{k-1}, the iterate
    # after k - 1 Adam steps of its own clean path
    assert torch.isfinite(params).all()
    assert torch.equal(params[1], toy_run([0, 1, 2], k - 1)[0][1])


def test_diverged_setup_is_held_at_its_last_finite_iterate():
    # setup 1 walks from 0.5 towards -0.2; its loss is NaN once p[1, 0] < 0.05, which first
    # happens at iterate 5 (p_4[1, 0] ~ 0.107, p_5[1, 0] ~ 0.015)
    params, record = toy_run([0, 1, 2], 12, nan_below=0.05)
    assert record.diverged_at[1] == 5
    last_finite = toy_run([0, 1, 2], 4)[0][1]
    assert torch.equal(params[1], last_finite)
    assert np.isfinite(record.loss).all()


def test_finite_losses_and_gradients_whose_sums_overflow_are_not_divergence():
    # every loss and gradient entry is finite, but the losses' sum (1.5e308 twice) and a
    # gradient's sum overflow float64: the guard's one-sum shortcut must fall back to the
    # per-setup test, which finds nothing to hold
    c = torch.tensor([[1.5e308, 0.0], [0.0, 0.5e308], [0.0, 0.0]], dtype=torch.float64)

    def loss_fn(params, iteration):
        return (params["p"] * c).sum(-1) + torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), {}

    record = Solver(loss_fn, SolverSettings(iterations=3)).solve(
        {"p": START.clone()}, {"p": 0.1})
    assert not record.diverged.any() and record.iterations == 3
    assert np.isfinite(record.loss).all() and torch.isfinite(record.params["p"]).all()
    # entries with a zero gradient never move
    assert torch.equal(record.params["p"][c == 0], START[c == 0])


def compose_cell(overrides):
    return resolved(overrides)


def test_run_cell_reports_a_setup_the_solver_flagged_as_diverged(monkeypatch):
    """Element 0's loss is NaN wherever its trajectory differs from its first iterate, so the
    guard freezes it at iteration 1 on its initial (finite) iterate."""
    import ergosense.core.losses as solver_module

    original = solver_module.mosse_terms
    first = {}

    def objective(data, weights, dynamics, positions, controls, lam, *args, **kwargs):
        loss, terms = original(data, weights, dynamics, positions, controls, lam, *args,
                               **kwargs)
        x0 = positions.detach()[0].clone()
        first.setdefault("x0", x0)
        if not torch.equal(x0, first["x0"]):
            loss = loss + torch.tensor([float("nan")] + [0.0] * (len(loss) - 1),
                                       dtype=loss.dtype)
        return loss, terms

    monkeypatch.setattr(solver_module, "mosse_terms", objective)
    cfg = compose_cell(["setups=2", "iterations=4", "problem.T=8", "problem.K=3",
                        "dataset.grid=8", "budget=[0.5]", "progress=false",
                        "scenario=single", "method=mosse_free", "combine.strategy=equal"])
    rows = runner.run_cell(cfg).rows
    assert np.isfinite(rows["metric"]).all()
    first_setup = rows["setup"] == rows["setup"].iloc[0]
    assert rows.loc[first_setup, "diverged"].all()
    assert not rows.loc[~first_setup, "diverged"].any()


def test_a_job_with_diverged_solves_says_so_in_its_log(tmp_path, caplog):
    """A step far too large diverges every solve: the rows flag it, and the job's log warns
    (with the count) instead of finishing as if nothing happened."""
    from ergosense.experiment.job import run_job

    cfg = compose_cell(["setups=1", "iterations=2", "problem.T=8", "problem.K=3",
                        "dataset.grid=8", "budget=[0.5]", "progress=false",
                        "combine.strategy=equal", "problem.dt=1e30"])
    with caplog.at_level("WARNING", logger="ergosense"):
        run_job(cfg, tmp_path / "job")
    rows = pd.read_parquet(tmp_path / "job" / "results.parquet")
    assert rows["diverged"].all()
    assert f"{len(rows)} of {len(rows)} rows come from a diverged solve" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="ergosense"):
        run_job(compose_cell(["setups=1", "iterations=2", "problem.T=8", "problem.K=3",
                              "dataset.grid=8", "budget=[0.5]", "progress=false",
                              "combine.strategy=equal"]), tmp_path / "fine")
    assert "diverged" not in caplog.text


# =========================================================================== determinism


def mixed_batch(dtype=torch.float32, one_sensor_at_a_time=True, sizes=(3, 1, 4, 2)):
    """Setups of different team sizes, heterogeneous suites, N = 3, non-square domain."""
    rng = np.random.default_rng(21)
    teams = []
    for m in sizes:
        team = rng.random((m, 3)) < 0.5
        team[np.arange(m), rng.integers(0, 3, m)] = True
        team[rng.integers(0, m, 3), np.arange(3)] = True
        teams.append(team)
    maps = random_maps(9, (len(sizes), 3, 10, 8))
    budget = [0.3, 0.01, 1.0, 0.55][: len(sizes)]
    return make_problem(maps, teams, budget, K=3, T=10, domain=(1.4, 0.8),
                        seeds=[40 + s for s in range(len(sizes))],
                        combine_weights=[0.5, 0.2, 0.3], dtype=dtype,
                        one_sensor_at_a_time=one_sensor_at_a_time)


FAST = SolverSettings(iterations=8)
TOL = {torch.float32: 1e-5, torch.float64: 1e-10}


@pytest.mark.parametrize("method", METHODS)
def test_rerun_gives_bitwise_identical_plans(method):
    runs = [solve(mixed_batch(one_sensor_at_a_time=False), method, FAST) for _ in range(2)]
    a, b = runs
    assert torch.equal(a.positions, b.positions)
    assert torch.equal(a.samples, b.samples)
    assert (a.relaxed is None) == (b.relaxed is None)
    if a.relaxed is not None:
        assert torch.equal(a.relaxed, b.relaxed)
    for key, value in a.per_setup().items():
        np.testing.assert_array_equal(value, b.per_setup()[key], err_msg=key)


def assert_same_on_real_agents(problem, full, other, s_full, s_other, atol):
    m = int(problem.team_sizes[s_full])
    torch.testing.assert_close(full.positions[s_full, :m], other.positions[s_other, :m],
                               atol=atol, rtol=0)
    assert torch.equal(full.samples[s_full, :m], other.samples[s_other, :m])
    assert not full.samples[s_full, m:].any() and not other.samples[s_other, m:].any()
    if full.relaxed is not None:
        torch.testing.assert_close(full.relaxed[s_full, :m], other.relaxed[s_other, :m],
                                   atol=atol, rtol=0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("dtype", "exclusive"), [(torch.float32, True), (torch.float64, False)],
                         ids=["float32", "float64-shared"])
def test_setup_result_does_not_depend_on_its_batch(dtype, exclusive, method):
    """Setup ``s`` solved alone (``problem.select([s])``) vs inside a batch of 4 setups with team
    sizes 3, 1, 4, 2 (padded to 4 agents): positions and relaxed decisions of its real agents
    agree within 1e-5 in float32 and 1e-10 in float64 (reduction order over padded points may
    differ in the last bits); binary samples are identical."""
    problem = mixed_batch(dtype, exclusive)
    full = solve(problem, method, replace(FAST, grouped=False))  # the padded batch itself
    for s in range(problem.n_setups):
        sub = problem.select([s])
        one = solve(sub, method, FAST)
        if dtype == torch.float32 and "systematic" in method:
            # systematic rounding places samples where a running sum of lambda crosses a mark, so
            # float32 round-off (~1e-7) between batch layouts can move a sample by one slot at a
            # near-crossing; the coverage it reaches is the same to float tolerance
            a = evaluate(problem.select([s]), full.positions[s:s + 1, :sub.max_agents],
                         full.samples[s:s + 1, :sub.max_agents])
            b = evaluate(sub, one.positions, one.samples)
            np.testing.assert_allclose(a.metric, b.metric, rtol=0.05, atol=1e-4)
            np.testing.assert_array_equal(a.n_samples.sum(), b.n_samples.sum())
            continue
        assert_same_on_real_agents(problem, full, one, s, 0, TOL[dtype])


def _batch_differences(method: str) -> int:
    """Of setups of one team size solved 7 together, how many of (the first 2 together, the
    first alone, the second alone, the last alone) differ in any bit (float32, 100 steps)."""
    maps = synthetic_maps(7, 3, 16, seed=4)
    problem = make_problem(maps, [np.ones((3, 3), bool)] * 7, 0.3, K=4, T=20,
                           dtype=torch.float32, seeds=list(range(7)))
    settings = SolverSettings(iterations=100)
    full = solve(problem, method, settings)
    differ = 0
    for part in ([0, 1], [0], [1], [6]):
        sub = solve(problem.select(part), method, settings)
        same = (torch.equal(full.positions[part], sub.positions)
                and torch.equal(full.samples[part], sub.samples)
                and (full.relaxed is None or torch.equal(full.relaxed[part], sub.relaxed)))
        differ += not same
    return differ


@pytest.mark.parametrize("method", ["uniform", "greedy", "mosse_free", "mosse_equal",
                                    "mosse_systematic_polish", "mosse_weights_polish"])
def test_a_setups_float32_plan_is_bitwise_the_same_in_any_batch_of_its_team_size(method):
    """The same bits in every batch of the setup's team size: Adam's fused kernel runs on
    buffers longer than the parameters, so no element takes its scalar tail loop
    (``ergosense.core.step._fused_adam``)."""
    assert _batch_differences(method) == 0


def test_without_the_padded_buffers_the_batch_changes_the_bits(monkeypatch):
    """The check above has teeth: with the kernel on the parameters themselves
    (``ADAM_TAIL = 0``) the batch changes a setup's float32 plan."""
    from ergosense.core import step

    monkeypatch.setattr(step, "ADAM_TAIL", 0)
    assert _batch_differences("mosse_free") > 0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("chunk_points", [0, 25], ids=["one-batch-per-size", "chunked"])
def test_grouped_solve_equals_padded_solve(method, chunk_points):
    """Same numbers on real agents (float32 tolerance 1e-5), identical samples, same losses,
    whether each team size is one batch or cut into chunks of at most 25 agent-steps (here one
    setup per chunk)."""
    problem = mixed_batch(torch.float32, True, sizes=(3, 1, 3, 2))
    sets = replace(FAST, chunk_points=chunk_points)
    full = solve(problem, method, replace(sets, grouped=False))
    grouped = solve(problem, method, sets)
    for s in range(problem.n_setups):
        assert_same_on_real_agents(problem, full, grouped, s, s, TOL[torch.float32])
    assert (grouped.record is None) == (full.record is None)
    if full.record is not None:
        np.testing.assert_allclose(grouped.per_setup()["loss"], full.per_setup()["loss"],
                                   rtol=1e-5)
        np.testing.assert_array_equal(grouped.per_setup()["diverged"],
                                      full.per_setup()["diverged"])


# --------------------------------------------------------------------------- sweep cell

CELL = ["setups=2", "iterations=5", "problem.T=10", "problem.K=4", "dataset.grid=12",
        "team_sizes=[1,3]", "budget=[0.01,0.4,1.0]", "progress=false",
        "scenario=heterogeneous", "method=mosse_weights_polish", "prior.noise=0.3",
        "problem.domain=[1.5,0.75]", "problem.one_sensor_at_a_time=false"]


def test_run_cell_twice_gives_identical_metrics():
    cfg = compose_cell(CELL)
    first, second = runner.run_cell(cfg), runner.run_cell(cfg)
    assert len(first.rows) == 2 * 3 * 3  # setups x budgets x objectives
    for col in ["metric", "n_samples", "total_samples", "budget_samples", "combined_metric",
                "max_excursion", "final_loss", "diverged", "combine_weights"]:
        np.testing.assert_array_equal(first.rows[col].to_numpy(), second.rows[col].to_numpy(),
                                      err_msg=col)
    assert np.isfinite(first.rows["metric"]).all() and not first.rows["diverged"].any()
    for key in ("positions", "samples", "prior_maps"):
        np.testing.assert_array_equal(first.plan[key], second.plan[key], err_msg=key)
    np.testing.assert_array_equal(first.rows["total_samples"], first.rows["budget_samples"])
