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
4. evaluation into tidy long rows, one per (setup, budget, objective).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..combine import candidate_weights, combine
from ..core.evaluate import Evaluation, evaluate
from ..core.optimise import Trajectory, optimise_mosse
from ..core.problem import Problem, make_problem
from ..core.solver import SolverResult, SolverSettings
from ..core.validation import check_choice
from ..maps.files import derived_layers
from ..methods import MethodSpec, Plan, get_method, method_names, plain_trajectory, solve
from ..methods.solve import joint_settings, sensor_targets
from ..mission import MissionSettings, run_mission
from .cache import cached
from .config import (
    NEUTRAL_KEYS,
    budgets_of,
    cell_key,
    combine_settings,
    problem_options,
    solver_settings,
    without,
)
from .memory import check_memory, estimate_bytes
from .setups import Setups, exact_prior, make_setups, planning_prior, setup_plan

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
        return _trajectory_arrays(plain_trajectory(problem, settings, callbacks=callbacks))

    arr = cached(cache_dir, "trajectory", cell_key(cfg), compute)
    return _trajectory_from(arr, problem)


def shared_joint_solve(problem: Problem, spec: MethodSpec, cfg: dict, settings, polish_iterations,
                       cache_dir, callbacks) -> Trajectory:
    """MO-SS-E's joint optimisation of a cell's elements, cached: methods with the same joint
    problem (the same per-sensor targets and joint iterations; e.g. ``mosse_equal`` and
    ``mosse_systematic``) share one solve. Keyed by the whole config but the method."""
    joint = joint_settings(spec, settings, polish_iterations)

    def compute():
        return _trajectory_arrays(optimise_mosse(
            problem, joint, targets=sensor_targets(problem, spec.targets), callbacks=callbacks))

    key = {**without(cfg, (*NEUTRAL_KEYS, "method", "save_plans")),
           "joint": {"targets": spec.targets, "iterations": joint.iterations}}
    arr = cached(cache_dir, "joint", key, compute)
    return _trajectory_from(arr, problem)


class FirstRound:
    """A mission's round-0 plan through the cache (``first_round`` of
    :func:`ergosense.mission.run_mission`): keyed by the whole config but the keys round 0 does
    not depend on, so jobs that differ only in those plan it once. ``planning``: what round 0
    plans on: ``prior`` or ``truth`` (then no ``closed_loop`` key matters: a sweep's missions,
    whatever their rounds, belief or planning mode, and their offline plans share it) or
    ``belief`` (a planning map derived from the belief before any sample, e.g. ``ucb``: only
    ``closed_loop.rounds`` and ``closed_loop.replan_iterations`` do not matter).
    ``computed``: this job planned round 0 itself rather than read it."""

    def __init__(self, cfg: dict, method: str, polish_iterations, cache_dir, callbacks,
                 planning: str = "prior"):
        ignored = (("closed_loop",) if planning in ("prior", "truth") else
                   ("closed_loop.rounds", "closed_loop.replan_iterations",
                    "closed_loop.controls"))
        self.key = {**without(cfg, (*NEUTRAL_KEYS, "save_plans", *ignored)),
                    "round0": planning}
        self.method, self.polish_iterations = method, polish_iterations
        self.cache_dir, self.callbacks = cache_dir, callbacks
        self.computed = False

    def __call__(self, problem: Problem, settings: SolverSettings) -> Plan:
        def compute():
            self.computed = True
            return _plan_arrays(solve(problem, self.method, settings,
                                      polish_iterations=self.polish_iterations,
                                      callbacks=self.callbacks))

        return _plan_from(cached(self.cache_dir, "round0", self.key, compute), self.method,
                          problem)


def _plan_arrays(plan: Plan) -> dict:
    """The arrays of a :class:`~ergosense.methods.Plan` as cached (inverse: :func:`_plan_from`):
    its tensors where present, ``record_*`` and ``polish_*`` its records."""
    arrays = _tensor_arrays(plan, ("positions", "samples", "relaxed", "parameters", "logits"))
    for prefix, record in (("record", plan.record), ("polish", plan.polish_record)):
        arrays.update(_record_arrays(record, prefix))
    return arrays


def _plan_from(arr: dict, method: str, problem: Problem) -> Plan:
    return Plan(method=method, positions=_tensor_from(arr, "positions", problem),
                samples=_tensor_from(arr, "samples", problem, torch.bool),
                relaxed=_tensor_from(arr, "relaxed", problem),
                parameters=_tensor_from(arr, "parameters", problem),
                logits=_tensor_from(arr, "logits", problem),
                record=_record_from(arr, "record"), polish_record=_record_from(arr, "polish"))


def _trajectory_arrays(t: Trajectory) -> dict:
    """The arrays of a :class:`Trajectory` as cached (the inverse of :func:`_trajectory_from`):
    positions, parameters, decisions and logits where present, ``record_*`` the per-setup
    record."""
    return {**_tensor_arrays(t, ("positions", "parameters", "decisions", "logits")),
            **_record_arrays(t.record, "record")}


def _trajectory_from(arr: dict, problem: Problem) -> Trajectory:
    """A :class:`Trajectory` from cached arrays (``record_*`` the per-setup record)."""
    return Trajectory(positions=_tensor_from(arr, "positions", problem),
                      parameters=_tensor_from(arr, "parameters", problem),
                      record=_record_from(arr, "record"),
                      decisions=_tensor_from(arr, "decisions", problem),
                      logits=_tensor_from(arr, "logits", problem))


def _tensor_arrays(result, names) -> dict:
    """``result``'s tensors ``names`` that are present, as contiguous numpy arrays (as a cache
    file gives them back, so a computed and a read entry are the same arrays)."""
    return {name: np.ascontiguousarray(getattr(result, name).detach().cpu().numpy())
            for name in names if getattr(result, name) is not None}


def _tensor_from(arr: dict, name: str, problem: Problem, dtype=None):
    """Cached array ``name`` as a tensor of ``problem``'s dtype (or ``dtype``) and device, or
    ``None`` where absent."""
    return (None if name not in arr else torch.as_tensor(
        arr[name], dtype=problem.dtype if dtype is None else dtype, device=problem.device))


def _record_arrays(record: SolverResult | None, prefix: str) -> dict:
    """A solver record's per-setup arrays as ``<prefix>_<key>``, its iteration count as
    ``<prefix>_iterations`` (nothing for ``None``)."""
    if record is None:
        return {}
    return {**{f"{prefix}_{k}": v for k, v in record.per_setup().items()},
            f"{prefix}_iterations": np.array(record.iterations)}


def _record_from(arr: dict, prefix: str) -> SolverResult | None:
    """The inverse of :func:`_record_arrays` (``None`` where the record is absent)."""
    count = f"{prefix}_iterations"
    if count not in arr:
        return None
    fields = {k[len(prefix) + 1:]: v for k, v in arr.items()
              if k.startswith(f"{prefix}_") and k != count}
    return SolverResult.from_setup_arrays(fields, int(arr[count]))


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
    mission = MissionSettings(**cfg["closed_loop"])
    check_memory(memory_estimate(cfg), cfg.get("memory_limit_gb"))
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


def memory_estimate(cfg: dict) -> float:
    """The job's estimated peak memory in bytes (:mod:`.memory`), from its config alone."""
    data, p = cfg["dataset"], cfg["problem"]
    ids, sizes = setup_plan(cfg["setups"], cfg["scenario"]["team_sizes"],
                            bool(cfg["scenario"].get("per_size", False)))
    if data["name"] == "files":  # the user maps and the derived layers (the datasets' rule)
        N = len(data.get("paths") or []) + len(derived_layers(
            data.get("derived"), elevation=bool(data.get("elevation_path"))))
    else:
        N = int(data.get("n_maps", 3)) if data["name"] == "synthetic" else 3
    c = cfg["combine"]
    candidates = 0
    if c["strategy"] == "topsis":
        candidates = (c["pop_size"] * (c["generations"] + 1) if c["candidates"] == "nsga2"
                      else c["count"] if c["candidates"] == "dirichlet"
                      else len(candidate_weights(max(N, 1), step=c["step"])))
    mission = cfg["closed_loop"]
    return estimate_bytes(
        setups=len(ids), budgets=len(budgets_of(cfg)), max_team=int(max(sizes)),
        mean_team=float(np.mean(sizes)), T=int(p["T"]), N=max(N, 1),
        grid_cells=int(data["grid"]) ** 2, chunk_points=int(cfg["solver"]["chunk_points"]),
        candidates=candidates, rounds=int(mission["rounds"]) if mission["enabled"] else 0)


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
    p = cfg["problem"]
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
    rows["K"], rows["T"], rows["dt"], rows["u_max"] = p["K"], p["T"], p["dt"], p["u_max"]
    rows["dynamics"] = str(p["dynamics"])
    rows["iterations"] = cfg["iterations"]
    rows["combine_strategy"] = cfg["combine"]["strategy"]
    rows["combine_candidates"] = cfg["combine"]["candidates"]
    rows["normalisation"] = cfg["objective"]["normalisation"]
    rows["beta"] = float(cfg["objective"]["beta"])
    rows["prior_noise"] = float(cfg["prior"]["noise"])
    rows["prior_model"], rows["prior_shift"] = cfg["prior"]["model"], float(cfg["prior"]["shift"])
    rows["one_sensor_at_a_time"] = bool(p["one_sensor_at_a_time"])
    rows["seed"] = cfg["seed"]
    rows["dtype"], rows["device"] = cfg["dtype"], str(cfg["device"])
    rows["budget"] = rows["budget"].round(6)
    return rows


HYPERPARAMETERS = ("length_scale", "kernel_sd", "noise_sd")


class _Fixed:
    """A ``first_round`` that returns a plan already made (the offline plans of a mission's
    round 0)."""

    def __init__(self, plan: Plan):
        self.plan = plan

    def __call__(self, problem, settings) -> Plan:
        return self.plan


def mission_cell(cell: Cell, mission: MissionSettings, settings: SolverSettings,
                 polish_iterations, prior_maps, cache_dir, callbacks):
    """A cell's missions and their rows (SPEC 10): the mission of ``closed_loop`` (``mode``
    ``closed_loop``, or ``offline`` with ``R = 1``); with ``R > 1`` also the offline plan on the
    prior (round 0 executed whole, ``offline``) and the controls of ``closed_loop.controls``:
    ``replan_prior`` (R rounds on the prior), ``oracle`` (R rounds on the true maps) and the
    latter's round 0 executed whole (``offline_truth``, the floor). All share the elements, the
    measurement noise and, where they plan on the same maps, round 0. Returns the rows and the
    closed-loop mission."""
    cfg, method = cell.cfg, cell.method
    truth, prior = cell.setups.maps[cell.element_setup], prior_maps[cell.element_setup]
    on_prior = mission.map == "mean" and not mission.prior_samples

    def run(m, plan_on="belief", learn=True, first_round=None):
        return run_mission(cell.expanded, truth, prior, method, settings, m,
                           seed=int(cfg["seed"]), setup_ids=cell.setups.ids,
                           element_setup=cell.element_setup, polish_iterations=polish_iterations,
                           callbacks=callbacks, first_round=first_round, plan_on=plan_on,
                           learn=learn)

    round0 = FirstRound(cfg, method, polish_iterations, cache_dir, callbacks,
                        "prior" if on_prior else "belief")
    result = run(mission, first_round=round0)
    R = mission.rounds
    frames = [mission_rows(cell, result, "offline" if R == 1 else "closed_loop", mission)]
    if R > 1:
        one = replace(mission, rounds=1, map="mean")
        offline = run(one, first_round=_Fixed(result.first_plan) if on_prior else FirstRound(
            cfg, method, polish_iterations, cache_dir, callbacks, "prior"))
        frames.append(mission_rows(cell, offline, "offline", one))
        if "replan_prior" in mission.controls:
            frames.append(mission_rows(cell, run(mission, "prior", False, _Fixed(
                offline.first_plan)), "replan_prior", mission))
        if "oracle" in mission.controls:
            oracle = run(mission, "truth", False, FirstRound(
                cfg, method, polish_iterations, cache_dir, callbacks, "truth"))
            frames.append(mission_rows(cell, oracle, "oracle", mission))
            frames.append(mission_rows(cell, run(one, "truth", False, _Fixed(
                oracle.first_plan)), "offline_truth", one))
    rows = pd.concat(frames, ignore_index=True)
    rows["round0_cached"] = not round0.computed
    return rows, result


def mission_rows(cell: Cell, mission, mode: str, settings: MissionSettings) -> pd.DataFrame:
    """One set of rows per round of a mission (metrics after that round, against the true
    maps): the belief's RMSE beside the prior's (``prior_rmse``), its fitted hyperparameters
    (NaN where the mission did not learn) and the mission's Adam steps (``adam_steps``: the
    first round's ``iterations`` plus ``replan_iterations`` per later round)."""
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
