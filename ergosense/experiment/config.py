"""From a resolved job config (a plain dict) to library settings, and the config hashes.

The config groups map one to one onto library definitions (:mod:`.schema`): ``solver`` +
``iterations`` + ``seed`` + ``objective`` -> :class:`~ergosense.core.solver.SolverSettings`,
``combine`` -> :class:`~ergosense.combine.CombineSettings`, ``problem`` -> the keywords of
:func:`~ergosense.make_problem`. No key is renamed on the way.

The hash of a job covers *every* key of its config except the short, explicit list
:data:`NEUTRAL_KEYS` of keys that cannot change a result (progress display, threads, how the
batch is cut into chunks, where outputs go); a new key is covered without anyone adding it
anywhere. Cache entries shared by the methods of a cell (the combined map, the baselines'
trajectory, a joint MO-SS-E solve) are keyed the same way, minus the keys that entry does not
depend on (:data:`CELL_KEYS`).
"""

from __future__ import annotations

import copy
import hashlib
import json

import torch

from ..combine import CombineSettings
from ..core.objective import ObjectiveSettings
from ..core.solver import SolverSettings
from ..core.validation import check_budget, check_choice

# keys that cannot change any result row (dotted paths into the job config)
NEUTRAL_KEYS = ("name", "progress", "threads", "cache_dir", "memory_limit_gb",
                "solver.log_every", "solver.chunk_points", "solver.grouped",
                "solver.pack_points", "solver.compile")
# keys a cell-wide cache entry (combined map, shared trajectory) does not depend on (both come
# from the prior alone: a mission's settings do not change them)
CELL_KEYS = ("method", "budget", "save_plans", "closed_loop")
# keys that moved: old dotted key -> new one (the app's error names the new key)
MOVED_KEYS = {
    "solver.dynamics": "problem.dynamics",
    "solver.beta": "objective.beta",
    "solver.budget_weight": "objective.budget_weight",
    "solver.boundary_weight": "objective.boundary_weight",
    "solver.control_weight": "objective.control_weight",
    "solver.binarise": "objective.binarise",
    "solver.bucket_by_team_size": "solver.grouped",
}
DTYPES = {"float32": torch.float32, "float64": torch.float64}


def without(cfg: dict, keys) -> dict:
    """A deep copy of ``cfg`` without the dotted ``keys`` (missing keys are ignored)."""
    out = copy.deepcopy(cfg)
    for key in keys:
        *parents, leaf = key.split(".")
        node = out
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    return out


def config_hash(obj) -> str:
    """Stable short hash of a JSON-serialisable object."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def job_hash(cfg: dict) -> str:
    """The hash a finished job is recognised by (every key but :data:`NEUTRAL_KEYS`)."""
    return config_hash(without(cfg, NEUTRAL_KEYS))


def cell_key(cfg: dict, *also) -> dict:
    """The config fragment a cell-wide cache entry depends on: every key but the neutral ones,
    :data:`CELL_KEYS` and ``also`` (dotted)."""
    return without(cfg, (*NEUTRAL_KEYS, *CELL_KEYS, *also))


def solver_settings(cfg: dict) -> SolverSettings:
    """:class:`SolverSettings` of a job config."""
    return SolverSettings(iterations=int(cfg["iterations"]), seed=int(cfg["seed"]),
                          objective=ObjectiveSettings(**cfg["objective"]), **cfg["solver"])


def combine_settings(cfg: dict) -> CombineSettings:
    return CombineSettings(**cfg["combine"])


def problem_options(cfg: dict) -> dict:
    """Keywords of :func:`ergosense.make_problem` from ``problem``, ``dtype`` and ``device``."""
    p = dict(cfg["problem"])
    p["domain"] = tuple(p["domain"])
    p["dtype"] = DTYPES[check_choice(cfg["dtype"], DTYPES, name="dtype")]
    p["device"] = cfg["device"]
    return p


def budgets_of(cfg: dict) -> list[float]:
    raw = cfg["budget"]
    values = list(raw) if isinstance(raw, list | tuple) else [raw]
    if not values:
        raise ValueError("budget is empty; expected one or more fractions in (0, 1]")
    return [check_budget(b) for b in values]
