"""What a cell reports: tidy rows, one per (element, objective), and the arrays of its
``plan.npz`` (everything needed to recompute every reported number).

The rows carry the element's identity (dataset, scenario, method, team size, budget, setup,
objective), its scores (metric, samples, combined metric, excursion, final loss, divergence),
the mission's round and belief columns, and the settings that produced it
(:data:`CONFIG_COLUMNS`: the column and its config path).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..core.evaluate import Evaluation
from ..core.problem import Problem
from ..mission import MissionSettings
from .setups import Setups, applied_strengths, exact_prior

#: Result columns copied from the job config: ``column -> (config path, type)``.
CONFIG_COLUMNS = {
    "K": ("problem.K", None), "T": ("problem.T", None), "dt": ("problem.dt", None),
    "u_max": ("problem.u_max", None), "dynamics": ("problem.dynamics", str),
    "iterations": ("iterations", None), "combine_strategy": ("combine.strategy", None),
    "combine_candidates": ("combine.candidates", None),
    "normalisation": ("objective.normalisation", None), "beta": ("objective.beta", float),
    "prior_noise": ("prior.noise", float), "prior_model": ("prior.model", None),
    "prior_shift": ("prior.shift", float),
    "one_sensor_at_a_time": ("problem.one_sensor_at_a_time", bool), "seed": ("seed", None),
    "dtype": ("dtype", None), "device": ("device", str),
}


def config_value(cfg: dict, path: str):
    """``cfg``'s value at the dotted ``path``."""
    for key in path.split("."):
        cfg = cfg[key]
    return cfg


@dataclass
class Cell:
    """A cell's elements (setups x budgets) and what identifies them in the rows."""

    cfg: dict
    method: str
    setups: Setups
    base: Problem
    expanded: Problem
    element_setup: np.ndarray
    element_budget: np.ndarray
    weights: np.ndarray


def result_rows(cell: Cell, ev, record_terms, *, mode: str = "offline", round_: int = 0,
                rounds: int = 1, final: bool = True, belief=None) -> pd.DataFrame:
    """Tidy rows, one per (element, objective); ``belief``: ``(rmse (E, N), sd (E, N))``."""
    cfg, base, setups = cell.cfg, cell.base, cell.setups
    element_setup, element_budget = cell.element_setup, cell.element_budget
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
    nan = np.full((E, N), np.nan)
    rmse, sd = belief if belief is not None else (nan, nan)
    rows = pd.DataFrame({
        "dataset": cfg["dataset"]["name"], "scenario": cfg["scenario"]["name"],
        "method": cell.method,
        "team_size": np.repeat(sizes, N),
        "budget": np.repeat(element_budget, N),
        "setup": np.repeat(setups.ids[element_setup], N),
        "objective": np.tile(np.array(base.objective_names), E),
        "objective_index": np.tile(np.arange(N), E),
        "metric": ev.metric.reshape(-1),
        "n_samples": ev.n_samples.reshape(-1),
        "total_samples": np.repeat(ev.total_samples, N),
        "budget_samples": np.repeat(cell.expanded.n_samples.cpu().numpy(), N),
        "combined_metric": np.repeat(ev.combined, N),
        "max_excursion": np.repeat(ev.max_excursion, N),
        "final_loss": np.repeat(loss, N),
        "diverged": np.repeat(diverged, N),
        "combine_weights": np.repeat(
            [",".join(f"{x:.4f}" for x in w) for w in cell.weights[element_setup]], N),
        "mode": mode,
        "round": round_,
        "rounds": rounds,
        "final": final,
        "belief_rmse": np.asarray(rmse, dtype=float).reshape(-1),
        "posterior_sd": np.asarray(sd, dtype=float).reshape(-1),
    })
    for column, (path, kind) in CONFIG_COLUMNS.items():
        value = config_value(cfg, path)
        rows[column] = value if kind is None else kind(value)
    applied = applied_strengths(cfg["prior"])  # a strength the prior model does not use: 0
    rows["prior_noise"], rows["prior_shift"] = applied["noise"], applied["shift"]
    rows["budget"] = rows["budget"].round(6)
    return rows


HYPERPARAMETERS = ("length_scale", "kernel_sd", "noise_sd", "trend", "trend_offset",
                   "trend_slope")


def mission_rows(cell: Cell, mission, mode: str, settings: MissionSettings) -> pd.DataFrame:
    """One set of rows per round of a mission (metrics after that round, against the true
    maps): the belief's RMSE beside the prior's (``prior_rmse``), its fitted hyperparameters
    and the trend's learnt offset and slope (NaN where the mission did not learn) and the
    mission's Adam steps (``adam_steps``: the first round's ``iterations`` plus
    ``replan_iterations`` per later round)."""
    R = len(mission.rounds)
    record = mission.plan.per_setup()
    replan = (cell.cfg["iterations"] if settings.replan_iterations is None
              else settings.replan_iterations)
    frames = []
    for rec in mission.rounds:
        ev = Evaluation(metric=rec.metric, n_samples=rec.n_samples, combined=rec.combined,
                        max_excursion=rec.max_excursion, total_samples=rec.n_samples.sum(-1))
        rows = result_rows(cell, ev, record, mode=mode, round_=rec.round, rounds=R,
                           final=rec.round == R - 1, belief=(rec.belief_rmse, rec.posterior_sd))
        rows["prior_rmse"] = np.asarray(mission.prior_rmse, dtype=float).reshape(-1)
        for name in HYPERPARAMETERS:
            value = rec.hyperparameters.get(name)
            rows[name] = (np.nan if value is None
                          else np.asarray(value, dtype=float).reshape(-1))
        rows["adam_steps"] = int(cell.cfg["iterations"]) + (R - 1) * int(replan)
        rows["round_wall_s"], rows["round_plan_s"] = rec.wall_s, rec.plan_s
        frames.append(rows)
    return pd.concat(frames, ignore_index=True)


def plan_arrays(cfg, setups, base, prior_maps, weights, element_setup, element_budget,
                plan) -> dict:
    """Everything needed to recompute every reported number (``plan.npz``)."""
    p = cfg["problem"]
    noisy = not exact_prior(setups, cfg["prior"]) or cfg["closed_loop"]["enabled"]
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
        **({"prior_maps": prior_maps.astype(np.float32)} if noisy else {}),
        **{f"info_{k}": v for k, v in setups.info.items()},
    }
