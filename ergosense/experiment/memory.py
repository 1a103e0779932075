"""A job's peak memory, estimated before anything is allocated, and a clear refusal when it is far
above what the machine has (instead of the job being killed mid-sweep).

The estimate adds, in bytes:

- the process itself (interpreter, torch, numpy: ``BASE``);
- per agent-step of the whole job (``E = setups x budgets`` elements, padded to the largest
  team): positions, samples, relaxed decisions, logits and parameters with their Adam states
  and gradients, the float64 copies of the evaluation (``PER_AGENT_STEP`` + ``PER_SENSOR_STEP``
  per sensor);
- the maps: the true and prior maps per setup (float64) and each element's densities
  (float32);
- the working set of one batch: every optimisation and evaluation runs in chunks of at most
  ``chunk_points`` agent-steps (``PER_CHUNK_POINT`` per agent-step, float64 evaluation
  included);
- MO-ES's candidates (``setups x candidates`` trajectories, real team sizes);
- a mission's beliefs (``rounds`` posterior means and sds per element and sensor, float32) and
  the belief update's float64 working set (``BELIEF_GRIDS`` grids per element and sensor: the
  prior, the posterior's mean and variance, the trend's two features and their shared shifts);
- the belief's matrices, float64: the exact GP's ``n x n`` kernel and its factor,
  ``BELIEF_MATRICES`` per (element, sensor) pair, ``n`` its observations padded to the count
  ladder (:func:`ergosense.belief.groups.padded_count`): per element the prior samples of each
  sensor plus the element's ``ceil(budget T)`` samples per agent, all on one sensor (the worst
  case) or, with ``problem.one_sensor_at_a_time=false``, on every sensor; summed over the
  elements (the groups are factorised one at a time, so this errs high). The reduced-rank GP
  holds ``REDUCED_RANK_MATRICES`` ``F x F`` matrices per pair, all pairs at once
  (``F = n_basis^2``).

The refusal names the largest of these parts and the settings that size it.

The constants were calibrated on this machine's measured peaks (``ru_maxrss``): 25 and 200
heterogeneous setups x 4 budgets, MO-ES included, measured 543 MB and 735 MB against 615 MB and
950 MB estimated; the estimate errs on the high side.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..belief.groups import padded_count
from ..combine import candidate_weights
from ..core.validation import check_positive
from ..maps.files import derived_layers
from .config import budgets_of
from .setups import setup_plan

BASE = 400e6
PER_AGENT_STEP = 100.0
PER_SENSOR_STEP = 20.0
PER_CHUNK_POINT = 3400.0
PER_CANDIDATE_STEP = 64.0
BELIEF_GRIDS = 8
BELIEF_MATRICES = 3
REDUCED_RANK_MATRICES = 5  # measured: ~4.3 at 25 setups (the identity, factors, precision)

#: What sizes each part of the estimate (named by a refusal).
PART_SETTINGS = {
    "process": "the interpreter and libraries",
    "plans": "setups, budgets, team sizes, problem.T",
    "maps": "setups, dataset.grid",
    "batch": "solver.chunk_points",
    "MO-ES": "combine.candidates / step / count / pop_size",
    "beliefs": "closed_loop.rounds, dataset.grid",
    "exact belief matrices": "closed_loop.prior_samples, budget, team sizes, problem.T",
    "reduced-rank belief matrices": "closed_loop.n_basis, setups, budgets",
}


def estimate_parts(*, setups: int, budgets: int, max_team: int, mean_team: float, T: int,
                   N: int, grid_cells: int, chunk_points: int, candidates: int = 0,
                   rounds: int = 0, exact_belief: float = 0.0,
                   reduced_rank_belief: float = 0.0) -> dict[str, float]:
    """The parts of one job's estimated peak memory (module docstring), in bytes, by name
    (:data:`PART_SETTINGS`); the belief matrices' bytes come computed
    (:func:`belief_matrix_bytes`; 0 without a mission)."""
    E = setups * budgets
    padded = E * max_team * T
    beliefs = rounds * E * N * grid_cells * 4 * 2 * 2
    if rounds:
        beliefs += E * N * grid_cells * 8 * BELIEF_GRIDS
    return {
        "process": BASE,
        "plans": padded * (PER_AGENT_STEP + PER_SENSOR_STEP * N),
        "maps": setups * N * grid_cells * 8 * 3 + E * N * grid_cells * 4 * 2,
        "batch": min(chunk_points or padded, padded) * PER_CHUNK_POINT,
        "MO-ES": setups * candidates * mean_team * T * PER_CANDIDATE_STEP,
        "beliefs": beliefs,
        "exact belief matrices": float(exact_belief),
        "reduced-rank belief matrices": float(reduced_rank_belief),
    }


def belief_matrix_bytes(mission: dict, *, team_sizes, budgets, T: int, N: int,
                        one_sensor_at_a_time: bool) -> dict[str, float]:
    """``{"exact_belief": .., "reduced_rank_belief": ..}`` bytes of a mission's belief matrices
    (module docstring) for setups with ``team_sizes`` and the cell's ``budgets``."""
    if mission.get("belief", "exact") == "reduced_rank":
        F = int(mission["n_basis"]) ** 2
        pairs = len(team_sizes) * len(budgets) * N
        return {"reduced_rank_belief": pairs * F * F * 8.0 * REDUCED_RANK_MATRICES}
    prior = int(mission.get("prior_samples") or 0)
    total = 0.0
    for m in team_sizes:
        for b in budgets:
            n = prior + math.ceil(float(b) * T) * int(m)
            if one_sensor_at_a_time:  # one sensor may hold them all, the others their priors
                total += padded_count(n) ** 2 + (N - 1) * padded_count(prior) ** 2
            else:
                total += N * padded_count(n) ** 2
    return {"exact_belief": total * 8.0 * BELIEF_MATRICES}


def estimate_bytes(**sizes) -> float:
    """The estimated peak memory of one job (module docstring), in bytes: the sum of
    :func:`estimate_parts` (same keywords)."""
    return sum(estimate_parts(**sizes).values())


def available_bytes() -> float | None:
    """Memory available to a new allocation on this machine (``MemAvailable``), or ``None``."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(parts: dict[str, float], limit_gb: float | None) -> None:
    """``ValueError`` naming the largest part if the estimate's ``parts`` (bytes by name,
    :func:`memory_parts`) sum to more than ``limit_gb`` (default: the available memory)."""
    estimate = sum(parts.values())
    if limit_gb is not None:
        check_positive(limit_gb, name="memory_limit_gb",
                       what="a positive number of GB (or null: the available memory)")
    limit = available_bytes() if limit_gb is None else float(limit_gb) * 1e9
    if limit is None or estimate <= limit:
        return
    source = "memory_limit_gb" if limit_gb is not None else "available on this machine"
    name = max(parts, key=parts.get)
    raise ValueError(
        f"this job needs about {estimate / 1e9:.1f} GB (estimate), more than the "
        f"{limit / 1e9:.1f} GB {source}; the largest part is {name} ({parts[name] / 1e9:.1f} "
        f"GB: {PART_SETTINGS[name]}); reduce those, or split the sweep (set memory_limit_gb to "
        "override)")


def memory_estimate(cfg: dict) -> float:
    """The job's estimated peak memory in bytes (:func:`estimate_bytes`), from its config alone."""
    return sum(memory_parts(cfg).values())


def memory_parts(cfg: dict) -> dict[str, float]:
    """The parts of :func:`memory_estimate` (:func:`estimate_parts`), from the config alone."""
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
    budgets = budgets_of(cfg)
    rounds = int(mission["rounds"]) if mission["enabled"] else 0
    beliefs = belief_matrix_bytes(
        mission, team_sizes=[int(m) for m in sizes], budgets=budgets, T=int(p["T"]),
        N=max(N, 1), one_sensor_at_a_time=bool(p.get("one_sensor_at_a_time", True))
    ) if rounds else {}
    return estimate_parts(
        setups=len(ids), budgets=len(budgets), max_team=int(max(sizes)),
        mean_team=float(np.mean(sizes)), T=int(p["T"]), N=max(N, 1),
        grid_cells=int(data["grid"]) ** 2, chunk_points=int(cfg["solver"]["chunk_points"]),
        candidates=candidates, rounds=rounds, **beliefs)
