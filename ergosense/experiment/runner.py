"""One experiment cell: (dataset, scenario, method) over all its setups, team sizes and budgets.

A cell is one batched computation:

1. the setups (maps, teams, starts; :mod:`.setups`) and one padded problem over all of them;
2. the combined map ``xi'`` per setup (MO-ES + TOPSIS, or equal/given weights;
   :mod:`ergosense.combine`), computed once and cached on disk (:mod:`.cache`), because every
   method of the cell needs it;
3. for methods on the plain trajectory, that trajectory on ``xi'`` (also cached and shared by
   every such method) and the samples at every budget; for MO-SS-E methods, the joint
   optimisation of one batch of ``setups x budgets`` elements (cached too, so that methods with
   the same joint problem share it), then each method's sample choice and polish
   (:func:`ergosense.methods.solve`);
4. evaluation into tidy long rows, one per (setup, budget, objective) (:mod:`.outputs`).

With ``closed_loop.enabled`` the cell's missions run instead (:mod:`.missions`). Cached results
go through :mod:`.serialise`; the memory estimate before anything is allocated is
:func:`.memory.memory_parts`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..combine import combine
from ..core.evaluate import evaluate
from ..core.optimise import Trajectory, optimise_mosse
from ..core.problem import Problem, make_problem
from ..core.solver import SolverSettings
from ..core.validation import check_choice, check_integer
from ..methods import MethodSpec, get_method, method_names, plain_trajectory, solve
from ..methods.solve import joint_settings, sensor_targets
from ..mission import MissionSettings
from .cache import cached
from .config import (
    NEUTRAL_KEYS,
    budgets_of,
    cache_key,
    cell_key,
    combine_settings,
    problem_options,
    solver_settings,
)
from .memory import check_memory, memory_parts
from .missions import mission_cell
from .outputs import Cell, plan_arrays, result_rows
from .serialise import trajectory_from_arrays, trajectory_to_arrays
from .setups import Setups, exact_prior, make_setups, planning_prior

MOES_FIELDS = ("chosen", "candidates", "costs", "pareto", "closeness", "chosen_index", "valid")


def build_problem(setups: Setups, cfg: dict, maps=None) -> Problem:
    """The cell's padded problem at budget 1 (budgets are set per element later) on ``maps``
    (default the setups' maps)."""
    return make_problem(
        setups.maps if maps is None else maps, setups.teams, 1.0, starts=setups.starts,
        seeds=setups.ids, state_seeds=[(int(cfg["seed"]), int(s)) for s in setups.ids],
        objective_names=setups.objective_names, **problem_options(cfg),
    )


def combination(problem: Problem, cfg: dict, settings: SolverSettings, cache_dir, callbacks):
    """Combined-map weights ``(S, N)`` and the MO-ES record (dict of arrays, may be empty)."""
    c = combine_settings(cfg)
    if c.strategy != "topsis":
        combined, _ = combine(problem, c)
        return combined.combine_weights.cpu().numpy().astype(np.float64), {}

    def compute():
        _, res = combine(problem, c, solver=settings, callbacks=callbacks)
        return {k: getattr(res, k) for k in MOES_FIELDS}

    record = cached(cache_dir, "moes", cell_key(cfg), compute)
    return record["chosen"], record


def shared_trajectory(problem: Problem, cfg: dict, settings, cache_dir, callbacks) -> Trajectory:
    """The plain ergodic trajectory on ``xi'`` every plain-trajectory method uses (cached)."""

    def compute():
        return trajectory_to_arrays(plain_trajectory(problem, settings, callbacks=callbacks))

    arr = cached(cache_dir, "trajectory", cell_key(cfg), compute)
    return trajectory_from_arrays(arr, problem)


def shared_joint_solve(problem: Problem, spec: MethodSpec, cfg: dict, settings, polish_iterations,
                       cache_dir, callbacks) -> Trajectory:
    """MO-SS-E's joint optimisation of a cell's elements, cached: methods with the same joint
    problem (the same per-sensor targets and joint iterations; e.g. ``mosse_equal`` and
    ``mosse_systematic``) share one solve. Keyed by the whole config but the method."""
    joint = joint_settings(spec, settings, polish_iterations)

    def compute():
        return trajectory_to_arrays(optimise_mosse(
            problem, joint, targets=sensor_targets(problem, spec.targets), callbacks=callbacks))

    key = {**cache_key(cfg, (*NEUTRAL_KEYS, "method", "save_plans")),
           "joint": {"targets": spec.targets, "iterations": joint.iterations}}
    arr = cached(cache_dir, "joint", key, compute)
    return trajectory_from_arrays(arr, problem)


@dataclass
class CellResult:
    rows: pd.DataFrame
    plan: dict  # arrays for plan.npz
    moes: dict  # MO-ES record arrays (may be empty)


def run_cell(cfg: dict, *, cache_dir: Path | None = None, callbacks=(),
             provenance: dict | None = None) -> CellResult:
    """Run one (dataset, scenario, method) cell; ``cfg`` is the resolved job config (a dict).

    With ``closed_loop.enabled`` the cell runs a mission per element (:mod:`ergosense.mission`)
    and reports one set of rows per round.
    """
    t0 = time.perf_counter()
    method = check_choice(cfg["method"]["name"], method_names(), name="method")
    spec = get_method(method)
    budgets = budgets_of(cfg)
    settings = solver_settings(cfg)
    if cfg["method"].get("polish_iterations") is not None:
        check_integer(cfg["method"]["polish_iterations"],
                      name="method.polish_iterations (or null: iterations // 3)")
    mission = MissionSettings(**cfg["closed_loop"])
    if not mission.enabled and mission.rounds != 1:  # else an offline plan, silently
        raise ValueError(f"closed_loop.rounds={mission.rounds} needs closed_loop.enabled=true "
                         "(or experiment=closed_loop); without it the job plans offline")
    check_memory(memory_parts(cfg), cfg.get("memory_limit_gb"))
    setups = make_setups(cfg["dataset"], cfg["scenario"], setups=cfg["setups"], seed=cfg["seed"],
                         domain=cfg["problem"]["domain"])
    prior = cfg["prior"]
    prior_maps = planning_prior(setups, prior, cfg["seed"])
    base = build_problem(setups, cfg, prior_maps)
    weights, moes = combination(base, cfg, settings, cache_dir, callbacks)
    base = base.with_combined(weights)
    S, B = base.n_setups, len(budgets)
    element_setup = np.repeat(np.arange(S), B)
    element_budget = np.tile(budgets, S)
    expanded = base.select(element_setup).with_budget(element_budget)
    cell = Cell(cfg, method, setups, base, expanded, element_setup, element_budget, weights)
    polish_iterations = cfg["method"].get("polish_iterations")
    if mission.enabled:
        rows, result = mission_cell(cell, mission, settings, polish_iterations, prior_maps,
                                    cache_dir, callbacks)
        arrays = plan_arrays(cfg, setups, base, prior_maps, weights, element_setup,
                             element_budget, result)
        arrays.update({"round_bounds": np.array(result.boundaries),
                       "belief_mean": result.belief_mean, "belief_sd": result.belief_sd})
    else:
        trajectory = None
        if isinstance(spec, MethodSpec) and spec.trajectory == "plain":
            trajectory = shared_trajectory(base, cfg, settings, cache_dir, callbacks).select(
                element_setup)
        elif isinstance(spec, MethodSpec) and spec.trajectory == "mosse":
            trajectory = shared_joint_solve(expanded, spec, cfg, settings, polish_iterations,
                                            cache_dir, callbacks)
        plan = solve(expanded, method, settings, trajectory=trajectory,
                     polish_iterations=polish_iterations, callbacks=callbacks)
        # an inaccurate prior plans on perturbed maps; the plan is scored against the true maps
        scored = expanded if exact_prior(setups, prior) \
            else expanded.with_maps(setups.maps[element_setup])
        ev = evaluate(scored, plan.positions, plan.samples)
        rows = result_rows(cell, ev, plan.per_setup())
        arrays = plan_arrays(cfg, setups, base, prior_maps, weights, element_setup,
                             element_budget, plan)
    rows["wall_time_s"] = time.perf_counter() - t0
    for k, v in (provenance or {}).items():
        rows[k] = v
    return CellResult(rows=rows, plan=arrays, moes=moes)


