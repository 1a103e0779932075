"""One experiment cell: (dataset, scenario, method) over all its setups, team sizes and budgets.

A cell is one batched computation:

1. the setups (maps, teams, starts; :mod:`.setups`) and one padded problem over all of them;
2. the combined map ``xi'`` per setup (MO-ES + TOPSIS, or equal/given weights; :mod:`ergosense.
   combine`), computed once and cached on disk, because every method of the cell needs it;
3. for the baselines, the plain ergodic trajectory on ``xi'`` (also cached and shared by
   ``uniform`` and ``heuristic``) and the samples at every budget; for MO-SS-E methods, one batch
   of ``setups x budgets`` elements solved together;
4. evaluation into tidy long rows, one per (setup, budget, objective).

The cache is a folder of ``.npz`` files named by a hash of exactly the config values that
determine their content, written atomically, so any number of processes or machines sharing the
folder may read and write it (two computing the same entry write identical content).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import time
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..combine import Combination, candidate_weights, mo_es
from ..evaluate import evaluate
from ..maps import perturb_maps
from ..methods import (
    TRAJECTORY_METHODS,
    Trajectory,
    method_names,
    plain_trajectory,
    plain_trajectory_by_team_size,
    solve,
    solve_by_team_size,
)
from ..objective import ObjectiveWeights
from ..problem import Problem, make_problem
from ..solver import SolveRecord, SolverSettings
from ..validation import check_budget, check_choice
from .io import read_npz, write_npz
from .setups import Setups, make_setups

DTYPES = {"float32": torch.float32, "float64": torch.float64}


# solver settings that change how the work is batched or logged, never a result
NEUTRAL_SOLVER_KEYS = ("bucket_by_team_size", "chunk_points", "log_every")


def config_hash(obj) -> str:
    """Stable short hash of a JSON-serialisable config fragment (result-neutral solver settings
    excluded, so changing them does not invalidate finished jobs or cache entries)."""
    if isinstance(obj, dict) and isinstance(obj.get("solver"), dict):
        obj = {**obj, "solver": {k: v for k, v in obj["solver"].items()
                                 if k not in NEUTRAL_SOLVER_KEYS}}
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def solver_settings(cfg: dict) -> SolverSettings:
    s = cfg["solver"]
    return SolverSettings(
        iterations=int(cfg["iterations"]), lr=s["lr"], lr_sensing=s["lr_sensing"],
        init_scale=s["init_scale"], logit_noise=s["logit_noise"], temperature=s["temperature"],
        weights=ObjectiveWeights(beta=s["beta"], budget=s["budget_weight"],
                                 boundary=s["boundary_weight"], control=s["control_weight"]),
        dynamics=s["dynamics"], seed=int(cfg["seed"]), log_every=int(s.get("log_every", 0)),
        chunk_points=int(s.get("chunk_points", 0)),
    )


def budgets_of(cfg: dict) -> list[float]:
    raw = cfg["budget"]
    values = list(raw) if isinstance(raw, list | tuple) else [raw]
    if not values:
        raise ValueError("budget is empty; expected one or more fractions in (0, 1]")
    return [check_budget(b) for b in values]


def build_problem(setups: Setups, cfg: dict, maps=None) -> Problem:
    """The cell's padded problem at budget 1 (budgets are set per element later) on ``maps``
    (default the setups' maps)."""
    p = cfg["problem"]
    return make_problem(
        setups.maps if maps is None else maps, setups.teams, 1.0, starts=setups.starts,
        seeds=setups.ids, K=p["K"], T=p["T"], dt=p["dt"], u_max=p["u_max"],
        domain=tuple(p["domain"]),
        objective_names=setups.objective_names,
        one_sensor_at_a_time=p["one_sensor_at_a_time"],
        dtype=DTYPES[check_choice(cfg["dtype"], DTYPES, name="dtype")], device=cfg["device"],
    )


def _key_fragment(cfg: dict, *parts: str) -> dict:
    keys = ("dataset", "scenario", "setups", "seed", "iterations", "problem", "solver", "prior",
            "dtype", "device") + parts
    return {k: cfg[k] for k in keys}


def cached(cache_dir: Path | None, name: str, key: dict, compute) -> dict:
    """``compute()`` (a dict of arrays) memoised in ``cache_dir/<name>-<hash>.npz``.

    An advisory lock (``fcntl.flock`` on ``<entry>.lock``) makes concurrent jobs of a sweep that
    need the same entry compute it once: the others wait, then read it. Where locking is not
    available the jobs compute it independently (same content, atomic replace).
    """
    if cache_dir is None:
        return compute()
    path = Path(cache_dir) / f"{name}-{config_hash(key)}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path.with_suffix(".lock")):
        if path.exists():
            try:
                return read_npz(path)
            except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
                pass  # unreadable (e.g. a damaged copy): recompute and replace
        arrays = compute()
        write_npz(path, arrays)
    return arrays


@contextlib.contextmanager
def _locked(lock_path: Path):
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    with open(lock_path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:  # file system without locks
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def combination(problem: Problem, cfg: dict, settings: SolverSettings, cache_dir, progress):
    """Combined-map weights ``(S, N)`` and the MO-ES record (dict of arrays, may be empty)."""
    c = cfg["combine"]
    strategy = check_choice(c["strategy"], ("topsis", "equal", "given"), name="combine strategy")
    N = problem.n_objectives
    if strategy == "equal":
        return np.full((problem.n_setups, N), 1.0 / N), {}
    if strategy == "given":
        w = np.asarray(c["weights"], dtype=np.float64)
        return np.broadcast_to(w / w.sum(), (problem.n_setups, N)).copy(), {}

    def compute():
        cand = candidate_weights(N, kind=c["candidates"], step=c["step"], count=c["count"],
                                 seed=cfg["seed"])
        res: Combination = mo_es(problem, cand, settings, criteria_weights=c["criteria_weights"],
                                 progress=progress)
        return {"chosen": res.chosen, "candidates": res.candidates, "costs": res.costs,
                "pareto": res.pareto, "closeness": res.closeness,
                "chosen_index": res.chosen_index}

    record = cached(cache_dir, "moes", _key_fragment(cfg, "combine"), compute)
    return record["chosen"], record


def shared_trajectory(problem: Problem, cfg: dict, settings, cache_dir, progress) -> Trajectory:
    """The plain ergodic trajectory on ``xi'`` that both baselines use (cached)."""

    def compute():
        if cfg["solver"]["bucket_by_team_size"]:
            t = plain_trajectory_by_team_size(problem, settings, progress=progress)
        else:  # one padded batch
            t = plain_trajectory(problem, settings, progress=progress, grouped=False)
        return {"positions": t.positions.cpu().numpy(), "controls": t.controls.cpu().numpy(),
                **{f"term_{k}": v for k, v in t.record.terms.items()}}

    arr = cached(cache_dir, "trajectory", _key_fragment(cfg, "combine"), compute)
    terms = {k[5:]: v for k, v in arr.items() if k.startswith("term_")}
    return Trajectory(
        positions=torch.as_tensor(arr["positions"], dtype=problem.dtype, device=problem.device),
        controls=torch.as_tensor(arr["controls"], dtype=problem.dtype, device=problem.device),
        record=SolveRecord(terms=terms, history=np.zeros((0, problem.n_setups)),
                           iterations=settings.iterations),
    )


@dataclass
class CellResult:
    rows: pd.DataFrame
    plan: dict  # arrays for plan.npz
    moes: dict  # MO-ES record arrays (may be empty)


def run_cell(cfg: dict, *, cache_dir: Path | None = None, progress: bool = False,
             provenance: dict | None = None) -> CellResult:
    """Run one (dataset, scenario, method) cell; ``cfg`` is the resolved job config (a dict)."""
    t0 = time.perf_counter()
    method = check_choice(cfg["method"]["name"], method_names(), name="method")
    budgets = budgets_of(cfg)
    settings = solver_settings(cfg)
    setups = make_setups(cfg["dataset"], cfg["scenario"], setups=cfg["setups"], seed=cfg["seed"],
                         domain=cfg["problem"]["domain"])
    prior = cfg["prior"]
    planning_maps = perturb_maps(setups.maps, float(prior["noise"]), float(prior["length"]),
                                 cfg["seed"], setups.ids)
    base = build_problem(setups, cfg, planning_maps)
    weights, moes = combination(base, cfg, settings, cache_dir, progress)
    base = base.with_combined(weights)
    S, B = base.n_setups, len(budgets)
    element_setup = np.repeat(np.arange(S), B)
    element_budget = np.tile(budgets, S)
    solver_fn = (solve_by_team_size if cfg["solver"]["bucket_by_team_size"]
                 else functools.partial(solve, grouped=False))  # False: one padded batch
    if method in TRAJECTORY_METHODS:
        traj = shared_trajectory(base, cfg, settings, cache_dir, progress)
        expanded = base.select(element_setup).with_budget(element_budget)
        record_terms = {k: np.asarray(v)[element_setup] for k, v in traj.record.terms.items()}
        traj_e = Trajectory(traj.positions[element_setup], traj.controls[element_setup],
                            replace(traj.record, terms=record_terms))
        plan = solver_fn(expanded, method, settings, trajectory=traj_e)
    else:
        expanded = base.select(element_setup).with_budget(element_budget)
        plan = solver_fn(expanded, method, settings, progress=progress,
                     polish_iterations=cfg["method"].get("polish_iterations"))
        record_terms = plan.record.terms
    # an inaccurate prior plans on perturbed maps; the plan is scored against the true maps
    scored = expanded.with_maps(setups.maps[element_setup]) if prior["noise"] > 0 else expanded
    ev = evaluate(scored, plan.positions, plan.samples)
    wall = time.perf_counter() - t0

    N = base.n_objectives
    sizes = setups.team_sizes[element_setup]
    loss = np.asarray(record_terms.get("loss", np.full(len(element_setup), np.nan)))
    diverged = ~np.isfinite(loss) | ~np.isfinite(ev.metric).all(-1)
    for key in ("diverged", "polish_diverged"):  # flagged by the solver's divergence guard
        if key in record_terms:
            diverged |= np.asarray(record_terms[key], dtype=bool)
    base_cols = {
        "dataset": cfg["dataset"]["name"], "scenario": cfg["scenario"]["name"], "method": method,
    }
    rows = pd.DataFrame({
        **base_cols,
        "team_size": np.repeat(sizes, N),
        "budget": np.repeat(element_budget, N),
        "setup": np.repeat(setups.ids[element_setup], N),
        "objective": np.tile(np.array(base.objective_names), len(element_setup)),
        "objective_index": np.tile(np.arange(N), len(element_setup)),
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
    p = cfg["problem"]
    rows["K"], rows["T"], rows["dt"], rows["u_max"] = p["K"], p["T"], p["dt"], p["u_max"]
    rows["iterations"] = cfg["iterations"]
    rows["combine_strategy"] = cfg["combine"]["strategy"]
    rows["prior_noise"] = float(prior["noise"])
    rows["one_sensor_at_a_time"] = bool(p["one_sensor_at_a_time"])
    rows["seed"] = cfg["seed"]
    rows["dtype"], rows["device"] = cfg["dtype"], str(cfg["device"])
    rows["wall_time_s"] = wall
    for k, v in (provenance or {}).items():
        rows[k] = v
    rows["budget"] = rows["budget"].round(6)

    plan_arrays = {
        "maps": setups.maps.astype(np.float32),
        "objective_names": np.array(base.objective_names),
        "domain": np.array(p["domain"], dtype=np.float64),
        "K": np.array(p["K"]), "T": np.array(p["T"]), "dt": np.array(p["dt"]),
        "u_max": np.array(p["u_max"]),
        "setup_ids": setups.ids,
        "team_sizes": setups.team_sizes,
        "starts": base.starts.cpu().numpy(),
        "sensor_mask": base.sensor_mask.cpu().numpy(),
        "agent_mask": base.agent_mask.cpu().numpy(),
        "combine_weights": weights,
        "element_setup": element_setup,
        "element_budget": element_budget,
        "positions": plan.positions.detach().cpu().numpy(),
        "samples": plan.samples.cpu().numpy(),
        **({"planning_maps": planning_maps.astype(np.float32)} if prior["noise"] > 0 else {}),
        **{f"info_{k}": v for k, v in setups.info.items()},
    }
    return CellResult(rows=rows, plan=plan_arrays, moes=moes)
