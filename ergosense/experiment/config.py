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
depend on (:data:`CELL_KEYS`). The user's files a config names (``dataset.paths``,
``dataset.prior_paths``, ``dataset.elevation_path``) count by their contents too
(:func:`input_fingerprint`): a map file edited in place is new input, so a re-run recomputes
the jobs and cache entries that read it instead of serving results of the old file.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import os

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


#: The dataset keys that name user files, whose contents :func:`input_fingerprint` covers.
FILE_KEYS = ("paths", "prior_paths", "elevation_path")


@functools.lru_cache(maxsize=256)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    """sha256 of a file's bytes (memoised per size and modification time)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


def input_fingerprint(cfg: dict) -> dict:
    """``{"_input_files": {path: sha256 of its contents}}`` for the user files the config's
    dataset names (:data:`FILE_KEYS`), or ``{}`` when it names none: configs without files
    hash as before. A path that cannot be read is left out (reading the maps then fails with
    the loader's error naming it)."""
    data = cfg.get("dataset") or {}
    paths = []
    for key in FILE_KEYS:
        value = data.get(key)
        if value:  # a list of paths, or one (of any type: the loader names a bad one)
            paths.extend(value if isinstance(value, list | tuple) else [value])
    digests = {}
    for path in map(str, paths):
        try:
            st = os.stat(path)
            digests[path] = _file_digest(os.path.abspath(path), st.st_size, st.st_mtime_ns)
        except OSError:
            continue
    return {"_input_files": digests} if digests else {}


def job_hash(cfg: dict) -> str:
    """The hash a finished job is recognised by (every key but :data:`NEUTRAL_KEYS`, and the
    contents of the user files it reads: :func:`input_fingerprint`)."""
    return config_hash({**without(cfg, NEUTRAL_KEYS), **input_fingerprint(cfg)})


def cache_key(cfg: dict, keys) -> dict:
    """A cache entry's key: ``cfg`` without the dotted ``keys``, plus the contents of the
    user files it reads (:func:`input_fingerprint`)."""
    return {**without(cfg, keys), **input_fingerprint(cfg)}


def cell_key(cfg: dict, *also) -> dict:
    """The config fragment a cell-wide cache entry depends on: every key but the neutral ones,
    :data:`CELL_KEYS` and ``also`` (dotted), plus the user files' contents."""
    return cache_key(cfg, (*NEUTRAL_KEYS, *CELL_KEYS, *also))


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
