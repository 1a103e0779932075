"""One Hydra job: run a cell, write its files atomically, skip it if it already finished.

Files in the job's output directory:

- ``plan.npz``     what was planned (maps, domain, K, starts, sensor suites, dt, u_max,
  trajectories ``(element, agent, time, xy)``, binary samples ``(element, agent, time, sensor)``),
- ``moes.npz``     the MO-ES record (candidates, objective vectors, Pareto mask, TOPSIS closeness,
  chosen weights) when the combined map came from TOPSIS,
- ``job.json``     the resolved config, its hash and provenance,
- ``results.csv``, then ``results.parquet``: tidy rows; ``results.parquet`` is written last and
  marks the job as finished.

A re-run finds ``results.parquet`` with the same config hash and skips the job.
"""

from __future__ import annotations

import logging
import os
import platform
import subprocess
from pathlib import Path

import pandas as pd
import torch

from .. import __version__
from .config import input_fingerprint, job_hash
from .io import write_json, write_npz, write_table
from .runner import run_cell

log = logging.getLogger("ergosense")


def code_version() -> str:
    """Package version plus the git commit of the source tree, when there is one
    (:func:`source_version` of this package's folder)."""
    return source_version(Path(__file__).resolve().parents[1])


def source_version(package: Path, version: str = __version__) -> str:
    """``version+<commit>`` of the git tree holding ``package`` (a folder), ``.dirty`` appended
    when a tracked file anywhere in the tree is modified or an untracked file lies inside
    ``package`` (e.g. a new module not yet committed: the commit alone would not reproduce the
    rows); ``version`` alone outside a git tree. Untracked files elsewhere (notes, outputs),
    ignored ones and the tree's top-level ``results/`` folder (the collected tables and figures:
    outputs, rewritten by ``ergosense-collect`` between two sweeps of one regeneration) do not
    count."""
    def git(*args) -> str:
        return subprocess.run(["git", *args], cwd=package, capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        modified = git("status", "--porcelain", "--untracked-files=no").splitlines()
        dirty = any(not _collected_output(line) for line in modified) or git(
            "status", "--porcelain", "--untracked-files=all", "--", ".")
        return f"{version}+{commit}{'.dirty' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        return version


def _collected_output(status_line: str) -> bool:
    """Whether a ``git status --porcelain`` line (paths relative to the tree's top, ``XY path``
    or ``XY old -> new``, quoted where unusual) names only files under the top-level
    ``results/`` folder."""
    paths = status_line[3:].split(" -> ")
    return all(path.strip('"').startswith("results/") for path in paths)


def finished(output_dir: Path, digest: str) -> bool:
    """True if ``output_dir`` holds the results of a config with hash ``digest``."""
    pq = output_dir / "results.parquet"
    if not pq.exists():
        return False
    try:
        rows = pd.read_parquet(pq, columns=["config_hash"])
    except Exception:  # noqa: BLE001 - an unreadable file is not a finished job
        return False
    return len(rows) > 0 and bool((rows["config_hash"] == digest).all())


def run_job(cfg: dict, output_dir: Path, *, cache_dir: Path | None = None, callbacks=(),
            overrides=None) -> str:
    """Run the cell of ``cfg`` into ``output_dir``; returns ``"done"`` or ``"skipped"``.

    ``callbacks``: solver callbacks (the app's progress bar); ``overrides``: the command-line
    overrides that made ``cfg``, recorded in ``job.json``.
    """
    output_dir = Path(output_dir)
    digest = job_hash(cfg)
    cell = f"{cfg['dataset']['name']}/{cfg['scenario']['name']}/{cfg['method']['name']}"
    if finished(output_dir, digest):
        log.info("cell %s already finished in %s: skipped", cell, output_dir)
        return "skipped"
    output_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(output_dir, os.W_OK):
        raise PermissionError(f"results directory {output_dir} is not writable")
    # files of another config must not survive next to this config's files (an interrupted
    # run, or a config that writes fewer files): remove them before anything else is written
    for stale in ("results.parquet", "results.csv", "plan.npz", "moes.npz"):
        (output_dir / stale).unlink(missing_ok=True)
    for temporary in output_dir.glob(".*.tmp"):  # writes a kill interrupted (never read)
        temporary.unlink(missing_ok=True)
    provenance = {"config_hash": digest, "code_version": code_version(),
                  "torch_version": torch.__version__, "host": platform.node()}
    result = run_cell(cfg, cache_dir=cache_dir, callbacks=callbacks, provenance=provenance)
    if cfg["save_plans"]:
        write_npz(output_dir / "plan.npz", result.plan)
        if result.moes:
            write_npz(output_dir / "moes.npz", result.moes)
    write_json(output_dir / "job.json",
               {"config": cfg, "overrides": list(overrides or []), **provenance,
                **input_fingerprint(cfg)})  # the user files read, by content (sha256)
    write_table(result.rows, output_dir / "results")
    wall = float(result.rows["wall_time_s"].iloc[0])
    log.info("cell %s: %d rows in %.1f s -> %s", cell, len(result.rows), wall, output_dir)
    if "diverged" in result.rows and result.rows["diverged"].any():
        # a solve that diverged is held at its last finite iterate and flagged in the rows;
        # say so where the run is watched, too (e.g. a step size or weight far too large)
        log.warning("cell %s: %d of %d rows come from a diverged solve (column 'diverged'; "
                    "check problem.dt, solver.lr and the objective's weights)", cell,
                    int(result.rows["diverged"].sum()), len(result.rows))
    return "done"
