"""``ergosense warmup [overrides...]``: build beforehand the compiled packages a run will load.

With ``solver.compile_cache=true`` every trajectory and MO-SS-E solve runs from an AOTInductor
package in the user cache folder (:mod:`ergosense.core.artifacts`; with the default
``solver.compile_shapes=any`` one package per solve kind, horizon, basis, map grid, number of
maps and dtype, single agents apart, serving every batch and team size). A package is built on
first use, about one to two minutes each; ``ergosense warmup`` builds them all up front, so that
the run itself only loads them (milliseconds).

How: it runs the very run or sweep its overrides describe for two Adam steps per solve (one
for a polish; :data:`WARMUP_OVERRIDES`), into a temporary folder that is removed afterwards:
it builds exactly the packages that run needs (what a package depends on comes from the same
overrides) and writes nothing else. Give it the overrides of the run, then run that with
``solver.compile_cache=true``::

    ergosense warmup experiment=quick
    ergosense experiment=quick solver.compile_cache=true

Warm up on the machine that runs the sweep (a package is built for its CPU's vector
instruction set) and with a local launcher: the temporary folder is not shared with cluster
nodes (on SLURM, run it in a job on a compute node, ``ERGOSENSE_CACHE_DIR`` on a shared file
system).
"""

from __future__ import annotations

from pathlib import Path

# a run reduced to building its packages: two steps per solve, one of them a polish's, in every
# round of a mission too (a step count is an input of a package, not part of its key), no plans
# written, no progress bars
WARMUP_OVERRIDES = ("solver.compile_cache=true", "iterations=2", "method.polish_iterations=1",
                    "closed_loop.replan_iterations=2", "save_plans=false", "progress=false")


def warmup_argv(argv: list[str], folder: Path) -> list[str]:
    """The app's command line for warming up the run of ``argv`` (its overrides) in
    ``folder``: ``argv`` without the keys :data:`WARMUP_OVERRIDES` set (a swept value of one
    of them would only repeat the same builds), then those overrides and the run's folders."""
    folders = {"hydra.run.dir": folder / "run", "hydra.sweep.dir": folder / "multirun",
               "cache_dir": folder / "cache"}
    forced = {o.split("=", 1)[0] for o in WARMUP_OVERRIDES} | set(folders)
    kept = [a for a in argv if a.split("=", 1)[0].lstrip("+~") not in forced]
    return [*kept, *WARMUP_OVERRIDES, *(f"{k}={v}" for k, v in folders.items())]
