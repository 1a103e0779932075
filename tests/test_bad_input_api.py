"""Bad input to the Python API that used to pass silently or fail deep inside torch: each case
asserts the error type and a message naming the bad value and what was expected; valid
neighbours of each case still work."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _config import resolved

import ergosense as es
from ergosense.experiment import runner

MAPS = np.random.default_rng(7).uniform(0.1, 1.0, size=(2, 8, 6))  # N = 2 objectives, 8 x 6
TEAM = np.ones((2, 2), bool)
FAST = es.SolverSettings(iterations=2)
NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
TINY = ["setups=2", "iterations=2", "problem.T=8", "problem.K=3", "dataset.grid=8",
        "team_sizes=[2]", "budget=[0.5]", "progress=false", "combine.strategy=equal"]


def problem(maps=MAPS, teams=TEAM, budget=0.5, **kw):
    return es.make_problem(maps, teams, budget, **{"K": 3, "T": 8, **kw})


@pytest.fixture(scope="module")
def small():
    return problem()  # S = 1, M = 2, T = 8, N = 2


@pytest.fixture(scope="module")
def plan(small):
    return es.solve(small, "mosse_free", FAST)


# --------------------------------------------------------------------------- 1. dtype


@pytest.mark.parametrize("dtype, shown", [
    pytest.param(torch.float16, r"torch\.float16", id="float16"),
    pytest.param(torch.bfloat16, r"torch\.bfloat16", id="bfloat16"),
    pytest.param(torch.int64, r"torch\.int64", id="int64"),
    pytest.param("float16", r"'float16'", id="string-float16"),
])
def test_make_problem_rejects_unsupported_dtype(dtype, shown):
    with pytest.raises(ValueError, match=rf"dtype {shown}.*expected torch\.float32 or "
                                         r"torch\.float64"):
        problem(dtype=dtype)


def test_make_problem_rejects_non_dtype():
    with pytest.raises(TypeError, match=r"dtype must be a torch\.dtype, got 64"):
        problem(dtype=64)


@pytest.mark.parametrize("dtype, expected", [(torch.float32, torch.float32),
                                             (torch.float64, torch.float64),
                                             ("float32", torch.float32),
                                             ("float64", torch.float64)])
def test_make_problem_accepts_float_dtypes(dtype, expected):
    p = problem(dtype=dtype)
    assert p.dtype == expected and p.xi.dtype == expected and p.budget.dtype == expected
    np.testing.assert_array_equal(p.xi.double().numpy(),
                                  problem(dtype=expected).xi.double().numpy())


# --------------------------------------------------------------------------- 2. device


@NO_CUDA
@pytest.mark.parametrize("device", ["cuda", "cuda:0", torch.device("cuda")], ids=str)
def test_make_problem_names_unavailable_cuda(device):
    with pytest.raises(ValueError, match=r"device 'cuda(:0)?' is not available "
                                         r"\(torch\.cuda\.is_available\(\) is False\); use 'cpu'"):
        problem(device=device)


def test_make_problem_names_unparseable_device():
    with pytest.raises(ValueError, match=r"device 'nonsense' is not a torch device; expected a "
                                         r"device such as 'cpu', 'cuda' or 'cuda:0'"):
        problem(device="nonsense")


def test_make_problem_rejects_device_of_wrong_type():
    with pytest.raises(TypeError, match=r"device must be a torch device or a string.*got 1\.5"):
        problem(device=1.5)


@pytest.mark.parametrize("device", ["cpu", torch.device("cpu")], ids=str)
def test_make_problem_accepts_cpu(device):
    assert problem(device=device).device == torch.device("cpu")


@NO_CUDA
def test_hydra_device_gets_the_same_message():
    cfg = resolved([*TINY, "device=cuda"])
    with pytest.raises(ValueError, match=r"device 'cuda' is not available "
                                         r"\(torch\.cuda\.is_available\(\) is False\)"):
        runner.run_cell(cfg)


# --------------------------------------------------------------------------- 3. starts


def test_nan_starts_are_named():
    maps = np.stack([MAPS] * 2)
    with pytest.raises(ValueError, match=r"starts\[0\] must lie inside the domain \[0, L1\] x "
                                         r"\[0, L2\] = \[0, 1\] x \[0, 1\]; 1 of 1 agent\(s\) "
                                         r"are NaN/inf.*agent 0 at \(nan, nan\)"):
        es.make_problem(maps, [np.ones((1, 2), bool)] * 2, 0.5, K=3, T=8,
                        starts=np.full((2, 1, 2), np.nan))


def test_outside_starts_show_their_values():
    with pytest.raises(ValueError, match=r"starts\[0\] must lie inside the domain .*= \[0, 2\] x "
                                         r"\[0, 0\.5\].*agent 1 at \(1\.5, 0\.6\)"):
        problem(domain=(2.0, 0.5), starts=[np.array([[1.9, 0.4], [1.5, 0.6]])])


def test_starts_on_the_boundary_are_valid():
    p = problem(starts=[np.array([[0.0, 1.0], [1.0, 0.0]])])
    np.testing.assert_array_equal(p.starts[0].numpy(), [[0.0, 1.0], [1.0, 0.0]])


# --------------------------------------------------------------------------- 4. sensor suites


def test_fractional_team_entry_is_named():
    maps = np.random.default_rng(0).uniform(0.1, 1.0, size=(3, 8, 6))
    with pytest.raises(ValueError, match=r"team 0 must hold booleans or 0/1.*got 0\.5 at "
                                         r"\[agent 0, sensor 0\]"):
        problem(maps, [np.full((1, 3), 0.5)] * 2)


def test_team_entry_2_is_named():
    with pytest.raises(ValueError, match=r"team 0 must hold booleans or 0/1.*got 2 at "
                                         r"\[agent 1, sensor 0\]"):
        problem(teams=np.array([[1, 1], [2, 1]]))


def test_team_of_strings_is_a_type_error():
    with pytest.raises(TypeError, match=r"team 0 must hold booleans or 0/1, got dtype <U"):
        problem(teams=np.array([["a", "b"], ["c", "d"]]))


@pytest.mark.parametrize("team", [np.array([[1, 0], [1, 1]]), np.array([[1.0, 0.0], [1.0, 1.0]]),
                                  [[[True, False], [True, True]]]], ids=["int", "float", "list"])
def test_zero_one_teams_still_work(team):
    p = problem(teams=team)
    assert p.sensor_mask.dtype == torch.bool
    assert p.sensor_mask[0].tolist() == [[True, False], [True, True]]


# --------------------------------------------------------------------------- 5. combine weights


@pytest.mark.parametrize("weights, shown", [([-1.0, 2.0], r"\[-1, 2\]"),
                                            ([np.nan, 0.5], r"\[nan, 0\.5\]")],
                         ids=["negative", "nan"])
def test_bad_combine_weights_are_shown(weights, shown):
    with pytest.raises(ValueError, match=rf"combine weights must be finite and non-negative, "
                                         rf"got {shown}$"):
        problem(combine_weights=weights)


def test_bad_combine_weights_row_is_named():
    maps = np.stack([MAPS] * 2)
    with pytest.raises(ValueError, match=r"got \[0\.5, -0\.5\] \(setup 1, of 1 such setups\)"):
        problem(maps, [TEAM] * 2, combine_weights=[[0.5, 0.5], [0.5, -0.5]])


# --------------------------------------------------------------------------- 6. warm starts


@pytest.mark.parametrize("init, shown", [("foo", r"str 'foo'"), (12345, r"int 12345")],
                         ids=["string", "int"])
@pytest.mark.parametrize("entry", ["optimise_mosse", "optimise_plain", "solve"])
def test_unreadable_init_is_a_type_error(small, entry, init, shown):
    with pytest.raises(TypeError, match=rf"init must be None, a Trajectory or Plan.*dict holding "
                                        rf"'parameters' and/or 'logits'.*got {shown}"):
        if entry == "solve":
            es.solve(small, "uniform", FAST, init=init)
        else:
            getattr(es, entry)(small, FAST, init=init)


def test_init_dict_without_known_keys_is_named(small):
    with pytest.raises(TypeError, match=r"must hold 'parameters' and/or 'logits', got keys "
                                        r"\['params'\]"):
        es.optimise_mosse(small, FAST, init={"params": torch.zeros(1)})


def test_numpy_parameters_are_a_warm_start(small, plan):
    a = es.optimise_plain(small, FAST, init=plan.parameters)
    b = es.optimise_plain(small, FAST, init=plan.parameters.numpy())
    torch.testing.assert_close(a.positions, b.positions, rtol=0, atol=0)


# --------------------------------------------------------------------------- 7. score_trajectory


def test_points_outside_the_domain_are_scored_as_their_mirror_image():
    """Intended, not rejected: evaluate() scores a plan's excursions the same way, and
    score_trajectory must agree with it (tests/test_solver.py); the cosine basis is even about
    each side of the domain."""
    pts = np.array([[0.3, 0.2], [0.6, 0.9], [0.1, 0.5]])
    outside = np.array([[-0.3, 0.2], [0.6, 1.1], [0.1, 0.5]])  # mirrored about x1 = 0, x2 = 1
    assert es.score_trajectory(outside, MAPS[0]) == pytest.approx(
        es.score_trajectory(pts, MAPS[0]), rel=1e-12)


def test_points_on_the_boundary_are_scored():
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.3, 0.7]])
    assert np.isfinite(es.score_trajectory(pts, MAPS[0]))


def test_map_of_three_dimensions_is_named():
    with pytest.raises(ValueError, match=r"map_grid must be one map of shape \(G1, G2\), got "
                                         r"shape \(2, 8, 6\)"):
        es.score_trajectory(np.full((4, 2), 0.5), MAPS)


# --------------------------------------------------------------------------- 8. evaluate


def test_relaxed_samples_are_rejected(small, plan):
    with pytest.raises(TypeError, match=r"samples must be a bool tensor of 0/1 decisions; got "
                                        r"float32 \(round relaxed decisions first"):
        es.evaluate(small, plan.positions, plan.relaxed)


def test_numpy_plan_is_converted(small, plan):
    a = es.evaluate(small, plan.positions, plan.samples)
    b = es.evaluate(small, plan.positions.numpy(), plan.samples.numpy())
    for field in ("metric", "n_samples", "combined", "max_excursion", "total_samples"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


@pytest.mark.parametrize("cut, shown", [
    pytest.param((slice(None), slice(0, 1)), r"\(1, 1, 8, 2\)", id="agents"),
    pytest.param((Ellipsis, slice(0, 1)), r"\(1, 2, 8, 1\)", id="sensors"),
])
def test_samples_of_the_wrong_team_are_named(small, plan, cut, shown):
    with pytest.raises(ValueError, match=rf"samples must have shape \(1, 2, T', 2\) \(setups, "
                                         rf"agents, time steps T' <= 8, sensors\), got {shown}"):
        es.evaluate(small, plan.positions, plan.samples[cut])


def test_samples_of_the_wrong_setup_count_are_named(small, plan):
    with pytest.raises(ValueError, match=r"samples must have shape \(1, 2, T', 2\).*got "
                                         r"\(2, 2, 8, 2\)"):
        es.evaluate(small, plan.positions, torch.cat([plan.samples] * 2))


def test_samples_longer_than_the_horizon_are_named(small, plan):
    with pytest.raises(ValueError, match=r"T' <= 8.*got \(1, 2, 16, 2\)"):
        es.evaluate(small, torch.cat([plan.positions] * 2, 2), torch.cat([plan.samples] * 2, 2))


def test_partial_mission_prefix_still_scores(small, plan):
    ev = es.evaluate(small, plan.positions[:, :, :3], plan.samples[:, :, :3])
    assert ev.n_samples.sum() == int(plan.samples[:, :, :3].sum())


def test_evaluate_needs_a_problem(plan):
    with pytest.raises(TypeError, match=r"problem must be an ergosense Problem \(from "
                                        r"make_problem\), got ndarray"):
        es.evaluate(np.zeros(3), plan.positions, plan.samples)


# --------------------------------------------------------------------------- 9. solve


def test_settings_dict_is_accepted(small):
    a = es.solve(small, "uniform", {"iterations": 2})
    b = es.solve(small, "uniform", FAST)
    torch.testing.assert_close(a.positions, b.positions, rtol=0, atol=0)
    assert torch.equal(a.samples, b.samples)


def test_settings_dict_with_objective_dict(small):
    a = es.solve(small, "uniform", {"iterations": 2, "objective": {"boundary_weight": 5.0}})
    b = es.solve(small, "uniform", es.SolverSettings(
        iterations=2, objective=es.ObjectiveSettings(boundary_weight=5.0)))
    torch.testing.assert_close(a.positions, b.positions, rtol=0, atol=0)


def test_unknown_setting_is_named(small):
    with pytest.raises(TypeError, match=r"unknown solver setting\(s\) \['iterationz'\]; expected "
                                        r"some of \[.*'iterations'"):
        es.solve(small, "uniform", {"iterationz": 2})


def test_settings_of_wrong_type_is_named(small):
    with pytest.raises(TypeError, match=r"settings must be a SolverSettings, a dict of its "
                                        r"fields or None, got int 5"):
        es.solve(small, "uniform", 5)


def test_solve_needs_a_problem():
    with pytest.raises(TypeError, match=r"problem must be an ergosense Problem \(from "
                                        r"make_problem\), got ndarray"):
        es.solve(np.zeros((2, 2)), "uniform", FAST)


@pytest.mark.parametrize("value, error", [(2.7, TypeError), ("abc", TypeError), (-1, ValueError),
                                          (True, TypeError)])
def test_polish_iterations_of_the_wrong_kind_are_named(small, value, error):
    """2.7 used to be truncated to 2 silently and "abc" gave int()'s message."""
    with pytest.raises(error, match="polish_iterations"):
        es.solve(small, "mosse_systematic_polish", {"iterations": 3}, polish_iterations=value)
