"""Bad input everywhere a user or a config can feed the library: one table per entry point, each
case with the expected error type and a ``match`` naming the bad value or what was expected.

Cases marked ``xfail(strict=True)`` are bugs: the library accepts the value silently or fails with
a message that names neither the parameter nor the expected value.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

from ergosense import SolverSettings, evaluate, make_problem, score_trajectory, solve
from ergosense.combine import CombineSettings, candidate_weights, combine
from ergosense.core.dynamics import make_dynamics
from ergosense.experiment import io, runner, schema, setups
from ergosense.maps import load_elevation, load_maps, perturb_maps
from ergosense.mission import MissionSettings, run_mission
from ergosense.sampling.projection import project
from ergosense.sampling.quotas import quotas

MAPS = np.random.default_rng(7).uniform(0.1, 1.0, size=(2, 8, 6))  # N = 2 objectives, 8 x 6
TEAM = np.ones((2, 2), bool)
from _config import CONF  # noqa: E402

TINY = ["setups=2", "iterations=2", "problem.T=8", "problem.K=3", "dataset.grid=8",
        "team_sizes=[2]", "budget=[0.5]", "progress=false", "combine.strategy=equal"]

schema.register()


def problem(maps=MAPS, teams=TEAM, budget=0.5, **kw):
    args = {"K": 3, "T": 8}
    args.update(kw)
    return make_problem(maps, teams, budget, **args)


def bug(reason: str):
    return pytest.mark.xfail(strict=True, reason=f"BUG: {reason}")


def with_cell(arr, index, value):
    out = np.array(arr, dtype=np.float64, copy=True)
    out[index] = value
    return out


def lam_for(p):
    S, M, T, N = p.n_setups, p.max_agents, p.T, p.n_objectives
    return torch.rand(S, M, T, N, generator=torch.Generator().manual_seed(0))


SMALL = problem()  # S = 1, M = 2, T = 8, N = 2


def _mission(*, mission=None, seed=0, element_setup=(0,), prior=None):
    """``run_mission`` on SMALL with one argument made bad (the checks run before any solve)."""
    truth = MAPS[None]
    return run_mission(SMALL, truth, truth if prior is None else prior, "uniform",
                       SolverSettings(iterations=1),
                       MissionSettings(enabled=True, rounds=2) if mission is None else mission,
                       seed=seed, setup_ids=[0], element_setup=list(element_setup))

NON_INT = ("validation.check_positive_int calls int(value) before its own check, so None, inf, "
           "nan and non-numeric strings escape as Python's TypeError/OverflowError/ValueError "
           "that name neither the parameter nor the expected integer")
STR_NUMBER = ("validation.check_budget/check_positive use float(value), which accepts a "
              "numeric string ('0.5') and a bool (True == 1.0) as numbers")
COMPLEX = ("validation.check_maps accepts complex dtypes (np.issubdtype(complex, np.number)) and "
           "astype(float64) silently drops the imaginary part (only a ComplexWarning)")
COMPLEX_FILE = ("maps/readers.py load_maps accepts complex arrays (np.issubdtype(complex, "
                "np.number)) and arr.astype(np.float64) silently drops the imaginary part")
NUMPY_REPR = ("validation.check_maps formats the index of an all-zero map as "
              "list(np.unravel_index(...)), and check_budget/check_positive[_int] format with "
              "{value!r}; under NumPy 2 these print 'maps[np.int64(1)]' and 'got "
              "np.float64(1.5)' instead of 'maps[1]' / 'got 1.5'")
SETTINGS = ("SolverSettings validates nothing: negative iterations run zero Adam steps, a "
            "negative lr ascends, temperature 0 gives NaN relaxed decisions; nothing is raised")

# =========================================================================== the library API

API_CASES = [
    # ---- malformed maps
    pytest.param(lambda: problem(np.ones(8)), ValueError,
                 r"maps must be a grid of shape \(\.\.\., G1, G2\), got shape \(8,\)", id="map-1d"),
    pytest.param(lambda: problem(np.ones((8, 6))), ValueError,
                 r"maps must have shape \(S, N, G1, G2\) or \(N, G1, G2\), got \(8, 6\)",
                 id="map-2d-needs-stack"),
    pytest.param(lambda: problem(np.ones((1, 1, 2, 8, 6))), ValueError,
                 r"got \(1, 1, 2, 8, 6\)", id="map-5d"),
    pytest.param(lambda: problem(np.ones((2, 1, 1))), ValueError,
                 r"grid must be at least 2 x 2 cells, got shape \(2, 1, 1\)", id="map-1x1-grid"),
    pytest.param(lambda: problem(np.ones((2, 1, 6))), ValueError,
                 r"at least 2 x 2 cells, got shape \(2, 1, 6\)", id="map-1xG-grid"),
    pytest.param(lambda: problem(np.full((2, 8, 6), "x")), TypeError,
                 r"maps must be a numeric array, got dtype <U1", id="map-str-dtype"),
    pytest.param(lambda: problem(np.full((2, 8, 6), None, dtype=object)), TypeError,
                 r"numeric array, got dtype object", id="map-object-dtype"),
    pytest.param(lambda: problem(np.ones((2, 8, 6), bool)), TypeError,
                 r"numeric array, got dtype bool", id="map-bool-dtype"),
    pytest.param(lambda: problem(MAPS + 1j), TypeError, r"complex128", id="map-complex-dtype"),
    pytest.param(lambda: problem(with_cell(MAPS, (1, 2, 3), np.nan)), ValueError,
                 r"maps contains 1 NaN/inf value\(s\); expected finite", id="map-nan"),
    pytest.param(lambda: problem(with_cell(with_cell(MAPS, (0, 0, 0), np.inf), (1, 0, 0),
                                           -np.inf)), ValueError,
                 r"contains 2 NaN/inf value\(s\)", id="map-inf"),
    pytest.param(lambda: problem(with_cell(MAPS, (0, 4, 4), -0.25)), ValueError,
                 r"negative values \(min -0\.25\); expected a non-negative map", id="map-negative"),
    pytest.param(lambda: problem(with_cell(MAPS, 1, 0.0)), ValueError,
                 r"maps\[.*1.*\] is zero everywhere; expected positive mass", id="map-all-zero"),
    pytest.param(lambda: problem(with_cell(MAPS, 1, 0.0)), ValueError,
                 r"maps\[1\] is zero everywhere", id="map-all-zero-index"),
    pytest.param(lambda: problem(np.zeros((2, 2, 8, 6)), [TEAM, TEAM]), ValueError,
                 r"maps\[.*0.*, .*0.*\] is zero everywhere", id="map-all-zero-batch"),
    pytest.param(lambda: SMALL.with_maps(np.ones((1, 3, 8, 6))), ValueError,
                 r"maps must have shape \(1, 2, G1, G2\), got \(1, 3, 8, 6\)",
                 id="with-maps-objectives"),
    pytest.param(lambda: SMALL.with_maps(np.ones((2, 8, 6))), ValueError,
                 r"maps must have 4 dimensions, got shape \(2, 8, 6\)", id="with-maps-ndim"),
    pytest.param(lambda: SMALL.with_maps(with_cell(np.ones((1, 2, 8, 6)), (0, 1, 0, 0), -1)),
                 ValueError, r"negative values \(min -1\)", id="with-maps-negative"),
    # ---- budgets
    pytest.param(lambda: problem(budget=0), ValueError,
                 r"budget must be a fraction in \(0, 1\], got 0$", id="budget-zero"),
    pytest.param(lambda: problem(budget=-0.25), ValueError, r"got -0\.25", id="budget-negative"),
    pytest.param(lambda: problem(budget=1.0000001), ValueError, r"got 1\.0000001",
                 id="budget-above-one"),
    pytest.param(lambda: problem(budget=float("nan")), ValueError,
                 r"fraction in \(0, 1\], got nan", id="budget-nan"),
    pytest.param(lambda: problem(budget="half"), TypeError,
                 r"budget must be a number in \(0, 1\], got 'half'", id="budget-string"),
    pytest.param(lambda: problem(budget=None), TypeError, r"got None", id="budget-none"),
    pytest.param(lambda: problem(budget="0.5"), TypeError, r"budget must be a number.*'0\.5'",
                 id="budget-numeric-string"),
    pytest.param(lambda: problem(budget=True), TypeError, r"budget must be a number.*True",
                 id="budget-bool"),
    pytest.param(lambda: problem(np.stack([MAPS] * 2), [TEAM, TEAM], [0.5, 0.0]), ValueError,
                 r"got 0\.0", id="budget-zero-in-array"),
    pytest.param(lambda: problem(np.stack([MAPS] * 2), [TEAM, TEAM], [0.5, 0.5, 0.5]),
                 ValueError, r"budget must be a scalar or have 2 entries, got 3",
                 id="budget-wrong-count"),
    pytest.param(lambda: SMALL.with_budget(1.5), ValueError, r"fraction in \(0, 1\].*1\.5",
                 id="with-budget-above-one"),
    pytest.param(lambda: SMALL.with_budget(1.5), ValueError, r"fraction in \(0, 1\], got 1\.5$",
                 id="with-budget-message"),
    pytest.param(lambda: SMALL.with_budget(-1e-9), ValueError, r"-1e-09",
                 id="with-budget-negative"),
    # ---- teams
    pytest.param(lambda: problem(teams=np.zeros((0, 2), bool)), ValueError,
                 r"team 0 is empty; expected at least one agent", id="team-size-0"),
    pytest.param(lambda: problem(teams=[]), ValueError,
                 r"teams is empty; expected at least one setup's team", id="teams-empty-list"),
    pytest.param(lambda: problem(teams=np.ones((1, 1, 2, 2), bool)), ValueError,
                 r"teams must be \(M, N\), \(S, M, N\) or a list of \(M_s, N\) arrays, got "
                 r"\(1, 1, 2, 2\)", id="teams-4d"),
    pytest.param(lambda: problem(teams=np.array([[1, 0], [0, 0], [1, 1], [0, 0]], bool)),
                 ValueError, r"team 0: agent\(s\) \[1, 3\] carry no sensor", id="agent-no-sensor"),
    pytest.param(lambda: problem(np.stack([MAPS] * 2),
                                 [TEAM, np.array([[1, 0], [1, 0]], bool)]), ValueError,
                 r"team 1: sensor\(s\) \[1\] are carried by no agent", id="sensor-uncarried"),
    pytest.param(lambda: problem(teams=np.ones((2, 3), bool)), ValueError,
                 r"team 0 must have shape \(M, 2\) \(agents x sensors\), got \(2, 3\)",
                 id="team-objective-count-mismatch"),
    pytest.param(lambda: problem(MAPS[:1], TEAM), ValueError,
                 r"team 0 must have shape \(M, 1\).*got \(2, 2\)", id="map-objective-count"),
    pytest.param(lambda: problem(np.stack([MAPS] * 2), [TEAM] * 3), ValueError,
                 r"maps give 2 setups but teams give 3", id="setup-count-mismatch"),
    # ---- K, T, dt, u_max, domain
    pytest.param(lambda: problem(K=0), ValueError,
                 r"K \(wave numbers per axis\) must be an integer >= 2, got 0$", id="K-0"),
    pytest.param(lambda: problem(K=-1), ValueError, r"integer >= 2, got -1", id="K-negative"),
    pytest.param(lambda: problem(K=3.5), TypeError, r"K \(wave numbers per axis\).*got 3\.5",
                 id="K-fraction"),
    pytest.param(lambda: problem(K="4"), TypeError, r"K \(wave numbers per axis\).*got '4'",
                 id="K-string"),
    pytest.param(lambda: problem(K=False), TypeError, r"K \(wave numbers.*got False", id="K-bool"),
    pytest.param(lambda: problem(K=None), TypeError, r"K \(wave numbers per axis\).*None",
                 id="K-none"),
    pytest.param(lambda: problem(K=float("inf")), TypeError, r"K \(wave numbers.*inf",
                 id="K-inf"),
    pytest.param(lambda: problem(K=float("nan")), TypeError, r"K \(wave numbers.*nan",
                 id="K-nan"),
    pytest.param(lambda: problem(K="ten"), TypeError, r"K \(wave numbers.*'ten'",
                 id="K-word"),
    pytest.param(lambda: problem(T=1), ValueError,
                 r"T \(time steps\) must be an integer >= 2, got 1$", id="T-1"),
    pytest.param(lambda: problem(T=-4), ValueError, r"T \(time steps\).*>= 2, got -4",
                 id="T-negative"),
    pytest.param(lambda: problem(T=9.5), TypeError, r"T \(time steps\).*got 9\.5",
                 id="T-fraction"),
    pytest.param(lambda: problem(T=None), TypeError, r"T \(time steps\).*None", id="T-none"),
    pytest.param(lambda: problem(dt=0), ValueError, r"dt must be a positive finite number, got 0$",
                 id="dt-zero"),
    pytest.param(lambda: problem(dt=-0.1), ValueError, r"dt must be .*got -0\.1",
                 id="dt-negative"),
    pytest.param(lambda: problem(dt=float("inf")), ValueError, r"dt must be .*got inf",
                 id="dt-inf"),
    pytest.param(lambda: problem(dt="fast"), TypeError,
                 r"dt must be a positive number, got 'fast'", id="dt-word"),
    pytest.param(lambda: problem(dt="0.1"), TypeError, r"dt must be a positive number.*'0\.1'",
                 id="dt-numeric-string"),
    pytest.param(lambda: problem(u_max=0.0), ValueError,
                 r"u_max must be a positive finite number, got 0\.0", id="u_max-zero"),
    pytest.param(lambda: problem(u_max=-2), ValueError, r"u_max must be .*got -2",
                 id="u_max-negative"),
    pytest.param(lambda: problem(domain=(0.0, 1.0)), ValueError,
                 r"domain L1 must be a positive finite number, got 0\.0", id="domain-L1-zero"),
    pytest.param(lambda: problem(domain=(1.0, float("nan"))), ValueError,
                 r"domain L2 must be .*got nan", id="domain-L2-nan"),
    # ---- starts
    pytest.param(lambda: problem(starts=[np.array([[0.5, 0.5], [0.5, 1.01]])]), ValueError,
                 r"starts\[0\] must lie inside the domain \[0, L1\] x \[0, L2\]",
                 id="start-outside-top"),
    pytest.param(lambda: problem(domain=(2.0, 0.5), starts=[np.array([[1.9, 0.4],
                                                                       [1.5, 0.6]])]),
                 ValueError, r"starts\[0\] must lie inside the domain",
                 id="start-outside-nonsquare"),
    pytest.param(lambda: problem(starts=[np.array([[-1e-9, 0.5], [0.5, 0.5]])]), ValueError,
                 r"starts\[0\] must lie inside", id="start-outside-negative"),
    pytest.param(lambda: problem(starts=[np.array([[0.5, 0.5], [np.inf, 0.5]])]), ValueError,
                 r"starts\[0\] must lie inside", id="start-inf"),
    pytest.param(lambda: problem(starts=[np.full((3, 2), 0.5)]), ValueError,
                 r"starts\[0\] must have shape \(2, 2\), got \(3, 2\)", id="start-too-many"),
    pytest.param(lambda: problem(starts=[np.full((2, 3), 0.5)]), ValueError,
                 r"starts\[0\] must have shape \(2, 2\), got \(2, 3\)", id="start-3d-points"),
    pytest.param(lambda: problem(starts=np.full((1, 2, 3), 0.5)), ValueError,
                 r"starts must have shape \(1, M, 2\), got \(1, 2, 3\)", id="start-array-shape"),
    pytest.param(lambda: problem(starts=[np.full((2, 2), 0.5)] * 2), ValueError,
                 r"starts must give 1 setups, got 2", id="start-setup-count"),
    pytest.param(lambda: problem(seeds=[1, 2, 3]), ValueError,
                 r"seeds must have shape \(1,\), got \(3,\)", id="seeds-shape"),
    pytest.param(lambda: problem(objective_names=["a", "b", "c"]), ValueError,
                 r"objective_names must have 2 entries, got 3", id="objective-names"),
    pytest.param(lambda: problem(combine_weights=[0.5, 0.25, 0.25]), ValueError,
                 r"combine weights must have shape \(1, 2\) or \(2,\), got \(3,\)",
                 id="combine-weights-shape"),
    pytest.param(lambda: problem(combine_weights=[0.0, 0.0]), ValueError,
                 r"combine weights must have a positive sum", id="combine-weights-zero"),
    # ---- methods, allocations, dynamics, solver settings
    pytest.param(lambda: solve(SMALL, "mosse_random", SolverSettings(iterations=1)), ValueError,
                 r"unknown method 'mosse_random'; expected one of \['uniform', 'heuristic', ",
                 id="unknown-method"),
    pytest.param(lambda: solve(SMALL, "", SolverSettings(iterations=1)), ValueError,
                 r"unknown method ''; expected one of", id="empty-method"),
    pytest.param(lambda: project(lam_for(SMALL), SMALL.sensor_mask, SMALL.agent_mask,
                                 SMALL.n_samples, "greedy"), ValueError,
                 r"unknown allocation 'greedy'; expected one of \['free', 'equal', 'weights'\]",
                 id="unknown-allocation"),
    pytest.param(lambda: quotas(np.array([4]), np.ones((1, 2, 2), bool), np.ones((1, 2), bool),
                                "random"), ValueError, r"unknown allocation 'random'",
                 id="unknown-allocation-quotas"),
    pytest.param(lambda: project(lam_for(SMALL), SMALL.sensor_mask, SMALL.agent_mask,
                                 SMALL.n_samples, "weights"), ValueError,
                 r"allocation 'weights' needs the combination weights", id="weights-missing"),
    pytest.param(lambda: project(lam_for(SMALL), SMALL.sensor_mask, SMALL.agent_mask,
                                 torch.tensor([17]), "free"), ValueError,
                 r"sample counts must lie in \[0, team size \* T\]", id="project-count-too-big"),
    pytest.param(lambda: problem(dynamics="car"), ValueError,
                 r"unknown dynamics 'car'; expected one of \['double_integrator', "
                 r"'single_integrator', 'unicycle'\]", id="unknown-dynamics"),
    pytest.param(lambda: problem(dynamics="Single_Integrator"), ValueError,
                 r"unknown dynamics 'Single_Integrator'", id="unknown-dynamics-case"),
    pytest.param(lambda: make_dynamics("rover"), ValueError, r"unknown dynamics 'rover'",
                 id="unknown-dynamics-lookup"),
    pytest.param(lambda: problem(dynamics="unicycle", omega_max=0.0), ValueError,
                 r"omega_max must be a positive finite number, got 0\.0", id="omega-max-zero"),
    pytest.param(lambda: make_dynamics(object()), TypeError, r"lacks \['controls', 'rollout'",
                 id="dynamics-not-a-model"),
    pytest.param(lambda: solve(SMALL, "mosse_free_polish", SolverSettings(iterations=6),
                               polish_iterations=6), ValueError,
                 r"polish_iterations must lie in \[0, iterations=6\), got 6", id="polish-all"),
    pytest.param(lambda: solve(SMALL, "mosse_equal_polish", SolverSettings(iterations=6),
                               polish_iterations=-1), ValueError,
                 r"polish_iterations \(or None: iterations // 3\) must be an integer >= 0, "
                 r"got -1",
                 id="polish-negative"),
    pytest.param(lambda: solve(SMALL, "uniform", SolverSettings(iterations=-3)), ValueError,
                 r"iterations", id="settings-negative-iterations"),
    pytest.param(lambda: solve(SMALL, "uniform", SolverSettings(iterations=2, lr=-0.05)),
                 ValueError, r"lr", id="settings-negative-lr"),
    pytest.param(lambda: solve(SMALL, "mosse_free", SolverSettings(iterations=2, temperature=0)),
                 ValueError, r"temperature", id="settings-zero-temperature"),
    # ---- evaluation and scoring
    pytest.param(lambda: evaluate(SMALL, SMALL.starts, torch.zeros(1, 2, 8, 2, dtype=torch.bool)),
                 ValueError, r"positions must have shape \(1, 2, 8, 2\), got \(1, 2, 2\)",
                 id="evaluate-positions-shape"),
    pytest.param(lambda: score_trajectory(np.zeros((6, 1)), np.ones((5, 5))), ValueError,
                 r"points must have shape \(P, 2\) with P >= 1, got \(6, 1\)",
                 id="score-points-1-column"),
    pytest.param(lambda: score_trajectory(np.zeros((2, 3, 2)), np.ones((5, 5))), ValueError,
                 r"got \(2, 3, 2\)", id="score-points-3d"),
    pytest.param(lambda: score_trajectory([[0.2, float("-inf")]], np.ones((5, 5))), ValueError,
                 r"points contain NaN/inf; expected finite positions", id="score-points-inf"),
    pytest.param(lambda: score_trajectory(np.full((4, 2), 0.3), np.ones((5, 5)),
                                          weights=np.ones((4, 1))), ValueError,
                 r"weights must have shape \(4,\), got \(4, 1\)", id="score-weights-shape"),
    pytest.param(lambda: score_trajectory(np.full((2, 2), 0.3), np.ones((5, 5)),
                                          weights=[1.0, -0.5]), ValueError,
                 r"weights must be finite and non-negative", id="score-weights-negative"),
    pytest.param(lambda: score_trajectory(np.full((2, 2), 0.3), np.ones((5, 5)),
                                          weights=[np.inf, 1.0]), ValueError,
                 r"weights must be finite", id="score-weights-inf"),
    pytest.param(lambda: score_trajectory(np.full((2, 2), 0.3), np.ones((5, 5)), K=0), ValueError,
                 r"K \(wave numbers per axis\) must be an integer >= 1, got 0", id="score-K-0"),
    pytest.param(lambda: score_trajectory(np.full((2, 2), 0.3), -np.eye(5)), ValueError,
                 r"negative values \(min -1\)", id="score-map-negative"),
    pytest.param(lambda: score_trajectory(np.full((2, 2), 0.3), np.ones((5, 5)),
                                          domain=(1.0, -1.0)), ValueError,
                 r"domain L2 must be a positive finite number, got -1\.0", id="score-domain"),
    # ---- perturbation, combination
    pytest.param(lambda: perturb_maps(MAPS[None], -0.1, 4.0, 0, [0]), ValueError,
                 r"prior noise must be a finite number >= 0, got -0\.1", id="perturb-noise-neg"),
    pytest.param(lambda: perturb_maps(MAPS[None], np.inf, 4.0, 0, [0]), ValueError,
                 r"prior noise must be a finite number >= 0, got inf", id="perturb-noise-inf"),
    pytest.param(lambda: perturb_maps(MAPS[None], 0.2, -1.0, 0, [0]), ValueError,
                 r"prior length must be a finite number >= 0 \(cells\), got -1\.0",
                 id="perturb-length-neg"),
    pytest.param(lambda: perturb_maps(MAPS[None], 0.2, 4.0, 0, [0, 1]), ValueError,
                 r"setup_ids must have 1 entries, got 2", id="perturb-ids"),
    pytest.param(lambda: perturb_maps(MAPS, 0.2, 4.0, 0, [0]), ValueError,
                 r"maps must have 4 dimensions, got shape \(2, 8, 6\)", id="perturb-ndim"),
    pytest.param(lambda: combine(SMALL, "pareto"), ValueError,
                 r"unknown combine strategy 'pareto'; expected one of \['equal', 'given', "
                 r"'topsis'\]", id="unknown-combine"),
    pytest.param(lambda: combine(SMALL, "given"), ValueError,
                 r"combine strategy 'given' needs weights", id="combine-given-no-weights"),
    pytest.param(lambda: combine(SMALL, CombineSettings("given", weights=[-1.0, 2.0])),
                 ValueError, r"finite and non-negative", id="combine-given-negative"),
    pytest.param(lambda: candidate_weights(2, kind="grid"), ValueError,
                 r"unknown combine candidates 'grid'; expected one of \['lattice', 'dirichlet'",
                 id="unknown-candidates"),
    pytest.param(lambda: CombineSettings(candidates="grid"), ValueError,
                 r"unknown combine candidates 'grid'", id="unknown-candidates-settings"),
    # ---- experiment setups
    pytest.param(lambda: setups.team_for("swarm", 2, 3, 0, 0), ValueError,
                 r"unknown scenario 'swarm'; expected one of \['heterogeneous', 'homogeneous', "
                 r"'single'\]", id="team-for-scenario"),
    pytest.param(lambda: setups.team_for("heterogeneous", 0, 3, 0, 0), ValueError,
                 r"team size must be an integer >= 1, got 0", id="team-for-size-0"),
    pytest.param(lambda: setups.team_for("single", 2, 3, 0, 0), ValueError,
                 r"scenario 'single' has one agent, got team size 2", id="team-for-single"),
    pytest.param(lambda: setups.dataset_maps({"name": "satellite"}, np.arange(2), 0, (1, 1)),
                 ValueError, r"unknown dataset 'satellite'; expected one of \['files', "
                 r"'synthetic', 'terrain'\]", id="dataset-maps-name"),
    pytest.param(lambda: setups.make_setups({"name": "satellite"},
                                            {"name": "single", "team_sizes": [1]},
                                            setups=2, seed=0, domain=(1, 1)),
                 ValueError, r"unknown dataset 'satellite'", id="make-setups-dataset"),
    pytest.param(lambda: setups.make_setups({"name": "synthetic"},
                                            {"name": "Homogeneous", "team_sizes": [2]},
                                            setups=2, seed=0, domain=(1, 1)),
                 ValueError, r"unknown scenario 'Homogeneous'", id="make-setups-scenario"),
    pytest.param(lambda: runner.budgets_of({"budget": []}), ValueError,
                 r"budget is empty; expected one or more fractions in \(0, 1\]",
                 id="runner-budget-empty"),
    pytest.param(lambda: runner.budgets_of({"budget": [0.5, 1.25]}), ValueError,
                 r"got 1\.25", id="runner-budget-above-one"),
    # ---- problem sizes and seeds
    pytest.param(lambda: problem(K=1), ValueError,
                 r"K \(wave numbers per axis\) must be an integer >= 2, got 1", id="K-1"),
    pytest.param(lambda: problem(seeds=[-1]), ValueError,
                 r"seeds must be non-negative integers, got min -1", id="seeds-negative"),
    pytest.param(lambda: problem(seeds=[0.5]), ValueError, r"seeds must be integers",
                 id="seeds-float"),
    # ---- combine settings, checked when made (not at the search)
    pytest.param(lambda: CombineSettings(step=0), ValueError,
                 r"combine step must be a number in \(0, 1\], got 0", id="combine-step-0"),
    pytest.param(lambda: CombineSettings(step=0.3), ValueError,
                 r"combine step must divide 1 exactly", id="combine-step-0.3"),
    pytest.param(lambda: CombineSettings(candidates="dirichlet", count=0), ValueError,
                 r"combine count must be an integer >= 1, got 0", id="combine-count-0"),
    pytest.param(lambda: CombineSettings(strategy="given"), ValueError,
                 r"combine strategy 'given' needs weights \(combine.weights", id="combine-given"),
    # ---- mission settings and the mission's arguments
    pytest.param(lambda: MissionSettings(enabled="yes"), TypeError,
                 r"closed_loop.enabled must be true or false, got 'yes'", id="mission-enabled"),
    pytest.param(lambda: MissionSettings(fit="no"), TypeError,
                 r"closed_loop.fit must be true or false, got 'no'", id="mission-fit-str"),
    pytest.param(lambda: MissionSettings(floor=2.0), ValueError,
                 r"closed_loop.floor must be in \(0, 1\), got 2\.0", id="mission-floor"),
    pytest.param(lambda: _mission(mission={"rounds": 2}), TypeError,
                 r"mission must be a MissionSettings .*, got dict", id="mission-dict"),
    pytest.param(lambda: _mission(seed=-1), ValueError, r"seed must be an integer >= 0, got -1",
                 id="mission-seed"),
    pytest.param(lambda: _mission(element_setup=[5]), ValueError,
                 r"element_setup must index the 1 setup_ids \(0 to 0\), got values 5 to 5",
                 id="mission-element-setup"),
    pytest.param(lambda: _mission(prior=np.ones((1, 2, 4, 3))), ValueError,
                 r"true_maps \(1, 2, 8, 6\) and prior_maps \(1, 2, 4, 3\) must have the same "
                 r"shape", id="mission-grids"),
]


@pytest.mark.parametrize(("call", "exc", "match"), API_CASES)
def test_api_rejects_bad_input(call, exc, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. ComplexWarning: the error is what is tested
        with pytest.raises(exc, match=match):
            call()


# =========================================================================== map files


def _npy(name, arr):
    def write(d: Path):
        np.save(d / name, arr)
        return d / name
    return write


def _text(name, text):
    def write(d: Path):
        (d / name).write_text(text)
        return d / name
    return write


def _truncated_npy(d: Path):
    path = d / "half.npy"
    np.save(path, np.ones((16, 16)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _directory(d: Path):
    (d / "maps.npy").mkdir()
    return d / "maps.npy"


def _mixed_shapes(d: Path):
    np.save(d / "big.npy", np.ones((8, 8)))
    np.save(d / "small.npy", np.ones((2, 6, 8)))
    return [d / "big.npy", d / "small.npy"]


def _binary_csv(d: Path):
    (d / "blob.csv").write_bytes(bytes(range(256)))
    return d / "blob.csv"


def _npz_objects(d: Path):
    np.savez(d / "obj.npz", a=np.array([{"x": 1}], dtype=object))
    return d / "obj.npz"


def _empty_npz(d: Path):
    np.savez(d / "none.npz")
    return d / "none.npz"


FILE_CASES = [
    pytest.param(lambda d: d / "missing.npy", FileNotFoundError,
                 r"map file not found: .*missing\.npy", id="missing-path"),
    pytest.param(_directory, ValueError, r"maps\.npy is not a file", id="directory"),
    pytest.param(_truncated_npy, ValueError, r"cannot read .*half\.npy as \.npy",
                 id="truncated-npy"),
    pytest.param(_text("words.txt", "1 2 3\nfoo bar baz\n"), ValueError,
                 r"words\.txt is not a whitespace-separated numeric grid", id="text-words"),
    pytest.param(_text("cells.csv", "1,2,3\n4,five,6\n"), ValueError,
                 r"cells\.csv is not a comma-separated numeric grid", id="csv-words"),
    pytest.param(_text("ragged.dat", "1 2 3\n4 5\n"), ValueError,
                 r"ragged\.dat is not a whitespace-separated numeric grid: the number of columns "
                 r"changed from 3 to 2 at row 2 \(expected the same number of values on every "
                 r"row\)$", id="text-ragged"),
    pytest.param(_text("row.tsv", "1 2 3 4\n"), ValueError,
                 r"row\.tsv grid must be at least 2 x 2 cells, got shape \(1, 1, 4\)",
                 id="text-one-row"),
    pytest.param(_binary_csv, ValueError, r"cannot read .*blob\.csv as a text grid",
                 id="csv-binary"),
    pytest.param(_text("maps.json", "[[1, 2], [3, 4]]"), ValueError,
                 r"unknown map file extension '\.json' for .*maps\.json; expected one of \.npy, "
                 r"\.npz", id="unknown-extension"),
    pytest.param(_text("maps", "1 2\n3 4\n"), ValueError, r"unknown map file extension ''",
                 id="no-extension"),
    pytest.param(_mixed_shapes, ValueError,
                 r"maps of one set must share a grid shape, got .*big\.npy: \(8, 8\); "
                 r".*small\.npy: \(6, 8\)", id="mixed-shapes"),
    pytest.param(_npy("strings.npy", np.array([["a", "b"], ["c", "d"]])), ValueError,
                 r"strings\.npy has dtype <U1; expected numbers", id="npy-strings"),
    pytest.param(_npy("vec.npy", np.ones(7)), ValueError,
                 r"vec\.npy has shape \(7,\); expected a 2-D grid \(G1, G2\) or a 3-D stack",
                 id="npy-1d"),
    pytest.param(_npy("allnan.npy", np.full((4, 4), np.nan)), ValueError,
                 r"allnan\.npy\[.*0.*\] is zero everywhere", id="npy-all-nan"),
    pytest.param(_npy("neg.npy", -np.ones((3, 3))), ValueError,
                 r"neg\.npy contains negative values \(min -1\)", id="npy-negative"),
    pytest.param(_npy("cplx.npy", np.ones((4, 4)) * (1 + 2j)), ValueError, r"complex",
                 id="npy-complex"),
    pytest.param(_npz_objects, ValueError, r"cannot read .*obj\.npz as \.npz", id="npz-pickled"),
    pytest.param(_empty_npz, ValueError, r"none\.npz contains no arrays", id="npz-empty"),
    pytest.param(lambda d: [], ValueError, r"no map files given; expected at least one path",
                 id="no-paths"),
    pytest.param(lambda d: 42, TypeError, r"expected a path or an iterable of paths, got 42",
                 id="not-a-path"),
]


@pytest.mark.parametrize(("make", "exc", "match"), FILE_CASES)
def test_load_maps_rejects_bad_files(tmp_path, make, exc, match):
    arg = make(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NaN-to-zero and empty-file warnings
        with pytest.raises(exc, match=match):
            load_maps(arg)


def test_files_dataset_with_mixed_shapes_names_both_files(tmp_path):
    paths = _mixed_shapes(tmp_path)
    dataset = {"name": "files", "paths": [str(p) for p in paths]}
    with pytest.raises(ValueError, match=r"share a grid shape.*big\.npy.*small\.npy"):
        setups.dataset_maps(dataset, np.arange(2), 0, (1.0, 1.0))


ELEVATION_CASES = [
    pytest.param({}, ValueError, r"dx and dy \(cell sizes in metres\) are required to read "
                 r".*dem\.npy", id="no-cell-size"),
    pytest.param({"dx": 10.0, "dy": 0.0}, ValueError, r"dy must be a positive cell size in "
                 r"metres, got 0\.0", id="zero-cell-size"),
    pytest.param({"dx": 10.0, "dy": 10.0, "layout": "xy"}, ValueError,
                 r"layout must be 'ij' or 'raster', got 'xy'", id="bad-layout"),
]


@pytest.mark.parametrize(("kwargs", "exc", "match"), ELEVATION_CASES)
def test_load_elevation_rejects_bad_arguments(tmp_path, kwargs, exc, match):
    np.save(tmp_path / "dem.npy", np.arange(16.0).reshape(4, 4))
    with pytest.raises(exc, match=match):
        load_elevation(tmp_path / "dem.npy", **kwargs)


def test_load_elevation_rejects_unknown_extension(tmp_path):
    (tmp_path / "dem.hgt").write_bytes(b"\0" * 8)
    with pytest.raises(ValueError, match=r"unknown elevation file extension '\.hgt'"):
        load_elevation(tmp_path / "dem.hgt", dx=1.0, dy=1.0)


# =========================================================================== Hydra config


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


@pytest.mark.parametrize("override, match", [
    pytest.param("method=mosse_nope", r"method/mosse_nope", id="method"),
    pytest.param("scenario=swarm", r"scenario/swarm", id="scenario"),
    pytest.param("dataset=satellite", r"dataset/satellite", id="dataset"),
])
def test_unknown_group_option_is_hydras_missing_config_error(override, match):
    with pytest.raises(MissingConfigException, match=match):
        _compose([*TINY, override])


@pytest.mark.parametrize("override, match", [
    pytest.param("budget=[0.5,1.5]", r"budget must be a fraction in \(0, 1\], got 1\.5",
                 id="budget"),
    pytest.param("combine.strategy=pareto", r"unknown combine strategy 'pareto'", id="combine"),
    pytest.param("problem.dynamics=rover", r"unknown dynamics 'rover'", id="dynamics"),
    pytest.param("dtype=float16", r"unknown dtype 'float16'; expected one of \['float32', "
                 r"'float64'\]", id="dtype"),
])
def test_values_the_schema_cannot_type_check_fail_in_run_cell(override, match):
    cfg = OmegaConf.to_container(_compose([*TINY, *override.split()]), resolve=True)
    with pytest.raises(ValueError, match=match):
        runner.run_cell(cfg)


# =========================================================================== results directory


@pytest.mark.parametrize("rel", ["results.csv", "deeper/results.csv"],
                         ids=["parent", "grandparent"])
def test_atomic_write_under_a_regular_file_names_the_file(tmp_path, rel):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("keep me")
    with pytest.raises(OSError, match=re.escape(str(blocker))):
        io.atomic_write(blocker / rel, lambda p: p.write_text("x"))
    assert blocker.read_text() == "keep me"


def test_write_table_under_a_regular_file_names_the_file(tmp_path):
    blocker = tmp_path / "results_file"
    blocker.write_text("")
    with pytest.raises(OSError, match=r"results_file"):
        io.write_table(pd.DataFrame({"a": [1]}), blocker / "results")
    assert list(tmp_path.iterdir()) == [blocker]


def test_a_cache_dir_that_cannot_be_made_is_named(tmp_path):
    from ergosense.experiment.cache import cached

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(OSError, match=r"cache folder '.*a_file/cache' cannot be created or "
                                      r"written .*expected a writable folder \(set cache_dir"):
        cached(blocker / "cache", "moes", {"k": 1}, lambda: {"x": np.zeros(1)})


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_atomic_write_into_read_only_directory_names_it(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(PermissionError, match=r"results directory .*ro is not writable"):
            io.atomic_write(ro / "results.csv", lambda p: p.write_text("x"))
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_solve_names_a_plain_trajectory_given_to_a_method_that_needs_decisions():
    """A MO-SS-E method chooses samples from a joint solution's relaxed decisions: a plain
    trajectory (no decisions) handed to it is refused with a clear error, not a crash deep in
    the projection; a plain-trajectory method takes it."""
    from ergosense import plain_trajectory

    p = problem()
    settings = SolverSettings(iterations=3)
    trajectory = plain_trajectory(p, settings)
    with pytest.raises(ValueError, match="relaxed decisions.*mosse_free|mosse_free.*relaxed"):
        solve(p, "mosse_free", settings, trajectory=trajectory)
    plan = solve(p, "uniform", settings, trajectory=trajectory)
    assert torch.equal(plan.positions, trajectory.positions)
