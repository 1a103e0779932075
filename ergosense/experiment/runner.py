"""One experiment cell: (dataset, scenario, method) over all its setups, team sizes and budgets.

A cell is one batched computation:

1. the setups (maps, teams, starts; :mod:`.setups`) and one padded problem over all of them;
2. the combined map ``xi'`` per setup (MO-ES + TOPSIS, or equal/given weights;
   :mod:`ergosense.combine`), computed once and cached on disk (:mod:`.cache`), because every
   method of the cell needs it;
3. for methods on the plain trajectory, that trajectory on ``xi'`` (also cached and shared by
   every such method) and the samples at every budget; for the others, one batch of ``setups x
   budgets`` elements solved together (:func:`ergosense.methods.solve`);
4. evaluation into tidy long rows, one per (setup, budget, objective).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..combine import combine
from ..core.evaluate import evaluate
from ..core.optimise import Trajectory
from ..core.problem import Problem, make_problem
from ..core.solver import SolverResult, SolverSettings
from ..core.validation import check_choice
from ..maps import perturb_maps
from ..methods import MethodSpec, get_method, method_names, plain_trajectory, solve
from .cache import cached
from .config import (
    budgets_of,
    cell_key,
    combine_settings,
    problem_options,
    solver_settings,
)
from .setups import Setups, make_setups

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
        t = plain_trajectory(problem, settings, callbacks=callbacks)
        return {"positions": t.positions.cpu().numpy(), "parameters": t.parameters.cpu().numpy(),
                **{f"record_{k}": v for k, v in t.record.per_setup().items()},
                "record_iterations": np.array(t.record.iterations)}

    arr = cached(cache_dir, "trajectory", cell_key(cfg), compute)
    arrays = {k[7:]: v for k, v in arr.items()
              if k.startswith("record_") and k != "record_iterations"}
    return Trajectory(
        positions=torch.as_tensor(arr["positions"], dtype=problem.dtype, device=problem.device),
        parameters=torch.as_tensor(arr["parameters"], dtype=problem.dtype,
                                   device=problem.device),
        record=SolverResult.from_setup_arrays(arrays, int(arr["record_iterations"])),
    )


@dataclass
class CellResult:
    rows: pd.DataFrame
    plan: dict  # arrays for plan.npz
    moes: dict  # MO-ES record arrays (may be empty)


def run_cell(cfg: dict, *, cache_dir: Path | None = None, callbacks=(),
             provenance: dict | None = None) -> CellResult:
    """Run one (dataset, scenario, method) cell; ``cfg`` is the resolved job config (a dict)."""
    t0 = time.perf_counter()
    method = check_choice(cfg["method"]["name"], method_names(), name="method")
    spec = get_method(method)
    budgets = budgets_of(cfg)
    settings = solver_settings(cfg)
    setups = make_setups(cfg["dataset"], cfg["scenario"], setups=cfg["setups"], seed=cfg["seed"],
                         domain=cfg["problem"]["domain"])
    prior = cfg["prior"]
    planning_maps = perturb_maps(setups.maps, float(prior["noise"]), float(prior["length"]),
                                 cfg["seed"], setups.ids)
    base = build_problem(setups, cfg, planning_maps)
    weights, moes = combination(base, cfg, settings, cache_dir, callbacks)
    base = base.with_combined(weights)
    S, B = base.n_setups, len(budgets)
    element_setup = np.repeat(np.arange(S), B)
    element_budget = np.tile(budgets, S)
    expanded = base.select(element_setup).with_budget(element_budget)
    trajectory = None
    if isinstance(spec, MethodSpec) and spec.trajectory == "plain":
        trajectory = shared_trajectory(base, cfg, settings, cache_dir, callbacks).select(
            element_setup)
    plan = solve(expanded, method, settings, trajectory=trajectory,
                 polish_iterations=cfg["method"].get("polish_iterations"), callbacks=callbacks)
    record_terms = plan.per_setup()
    # an inaccurate prior plans on perturbed maps; the plan is scored against the true maps
    scored = expanded.with_maps(setups.maps[element_setup]) if prior["noise"] > 0 else expanded
    ev = evaluate(scored, plan.positions, plan.samples)
    wall = time.perf_counter() - t0
    rows = result_rows(cfg, method, setups, base, expanded, element_setup, element_budget,
                       weights, ev, record_terms)
    rows["wall_time_s"] = wall
    for k, v in (provenance or {}).items():
        rows[k] = v
    return CellResult(rows=rows, plan=plan_arrays(cfg, setups, base, planning_maps, weights,
                                                  element_setup, element_budget, plan),
                      moes=moes)


def result_rows(cfg, method, setups, base, expanded, element_setup, element_budget, weights,
                ev, record_terms) -> pd.DataFrame:
    """Tidy rows, one per (element, objective)."""
    N, E = base.n_objectives, len(element_setup)
    sizes = setups.team_sizes[element_setup]
    loss = np.asarray(record_terms.get("loss", np.full(E, np.nan)), dtype=float)
    # not optimised (a geometric path) is not diverged: only the guard's flags and the scores
    diverged = ~np.isfinite(ev.metric).all(-1)
    if "loss" in record_terms:
        diverged |= ~np.isfinite(loss)
    for key in ("diverged", "polish_diverged"):  # flagged by the solver's divergence guard
        if key in record_terms:
            diverged |= np.asarray(record_terms[key], dtype=bool)
    p = cfg["problem"]
    rows = pd.DataFrame({
        "dataset": cfg["dataset"]["name"], "scenario": cfg["scenario"]["name"], "method": method,
        "team_size": np.repeat(sizes, N),
        "budget": np.repeat(element_budget, N),
        "setup": np.repeat(setups.ids[element_setup], N),
        "objective": np.tile(np.array(base.objective_names), E),
        "objective_index": np.tile(np.arange(N), E),
        "metric": ev.metric.reshape(-1),
        "n_samples": ev.n_samples.reshape(-1),
        "total_samples": np.repeat(ev.total_samples, N),
        "budget_samples": np.repeat(expanded.n_samples.cpu().numpy(), N),
        "combined_metric": np.repeat(ev.combined, N),
        "max_excursion": np.repeat(ev.max_excursion, N),
        "final_loss": np.repeat(loss, N),
        "diverged": np.repeat(diverged, N),
        "combine_weights": np.repeat(
            [",".join(f"{x:.4f}" for x in w) for w in weights[element_setup]], N),
    })
    rows["K"], rows["T"], rows["dt"], rows["u_max"] = p["K"], p["T"], p["dt"], p["u_max"]
    rows["dynamics"] = str(p["dynamics"])
    rows["iterations"] = cfg["iterations"]
    rows["combine_strategy"] = cfg["combine"]["strategy"]
    rows["combine_candidates"] = cfg["combine"]["candidates"]
    rows["normalisation"] = cfg["objective"]["normalisation"]
    rows["beta"] = float(cfg["objective"]["beta"])
    rows["prior_noise"] = float(cfg["prior"]["noise"])
    rows["one_sensor_at_a_time"] = bool(p["one_sensor_at_a_time"])
    rows["seed"] = cfg["seed"]
    rows["dtype"], rows["device"] = cfg["dtype"], str(cfg["device"])
    rows["budget"] = rows["budget"].round(6)
    return rows


def plan_arrays(cfg, setups, base, planning_maps, weights, element_setup, element_budget,
                plan) -> dict:
    """Everything needed to recompute every reported number (``plan.npz``)."""
    p = cfg["problem"]
    noisy = cfg["prior"]["noise"] > 0
    return {
        "maps": setups.maps.astype(np.float32),
        "objective_names": np.array(base.objective_names),
        "domain": np.array(p["domain"], dtype=np.float64),
        "K": np.array(p["K"]), "T": np.array(p["T"]), "dt": np.array(p["dt"]),
        "u_max": np.array(p["u_max"]),
        "dynamics": np.array(str(p["dynamics"])),
        "setup_ids": setups.ids,
        "team_sizes": setups.team_sizes,
        "starts": base.starts.cpu().numpy(),
        "start_states": base.start_states.cpu().numpy(),
        "sensor_mask": base.sensor_mask.cpu().numpy(),
        "agent_mask": base.agent_mask.cpu().numpy(),
        "combine_weights": weights,
        "element_setup": element_setup,
        "element_budget": element_budget,
        "positions": plan.positions.detach().cpu().numpy(),
        "samples": plan.samples.cpu().numpy(),
        **({"planning_maps": planning_maps.astype(np.float32)} if noisy else {}),
        **{f"info_{k}": v for k, v in setups.info.items()},
    }
