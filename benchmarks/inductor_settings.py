"""Inductor settings of the compiled step, side by side in one process.

Every variant (a dict of ``torch._inductor.config`` settings on top of the compiled driver's own
options, the kind's :data:`~ergosense.core.compile_options.KIND_INDUCTOR_CONFIGS` left out) is
compiled once for the same objective; then their solves alternate, ``--repeats`` rounds of a
short and a long run each, so that the machine's drift (5-30 % here within minutes) falls on
every variant alike. Per setup-iteration: (long - short) / (extra iterations x batch), median
and minimum over the rounds; the variants' final losses after 300 steps beside.

    python benchmarks/inductor_settings.py [--quick] [--out FILE] [--kinds mosse plain polish]
        [--batches 1 25 200] [--variants '{}' '{"realize_reads_threshold": 1}']

Workload: the standard one (``_bench``), single agent, float32; polish on seeded random samples
(8 % of the agent-steps per sensor).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch  # noqa: E402

import ergosense as es  # noqa: E402
from ergosense.core import compiled as cc  # noqa: E402
from ergosense.core.initial import initial_parameters  # noqa: E402
from ergosense.core.losses import make_objective  # noqa: E402
from ergosense.core.solver import Solver  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

DEFAULT_VARIANTS = ('{}', '{"realize_reads_threshold": 1}')


def _solver(kind: str, S: int):
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    problem = es.make_problem(maps, np.ones((1, N_OBJ), bool), BUDGET, K=K, T=T,
                              dtype=torch.float32)
    settings = es.SolverSettings(iterations=300)
    init = initial_parameters(problem, settings)
    lr = {"v": settings.lr, "z": settings.lr_sensing} if kind == "mosse" else {"v": settings.lr}
    samples = None
    if kind == "polish":
        g = torch.Generator().manual_seed(0)
        samples = (torch.rand(S, 1, T, N_OBJ, generator=g) < 0.08).float()
    objective = make_objective(problem, settings, kind, samples=samples)
    return Solver(objective, settings), {k: init[k] for k in lr}, lr


def _compiled(solver, init: dict, lr: dict, variant: dict):
    """A compiled step with inductor's settings ``variant`` (and the driver's own options)."""
    own = cc._inductor_options
    cc.reset_caches()
    cc._inductor_options = lambda options, kind=None: {**(own(options) or {}), **variant}
    try:
        step = cc.CompiledStep(solver.loss_fn, solver.config(lr))
        t0 = time.perf_counter()
        step.run(step.init(init), 2)
        return step, time.perf_counter() - t0
    finally:
        cc._inductor_options = own


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--kinds", nargs="+", default=["mosse", "plain", "polish"])
    parser.add_argument("--batches", nargs="+", type=int, default=None)
    parser.add_argument("--variants", nargs="+", default=list(DEFAULT_VARIANTS))
    parser.add_argument("--repeats", type=int, default=None)
    args = parser.parse_args()
    configure_torch()
    variants = [json.loads(v) for v in args.variants]
    batches = args.batches or ([25] if args.quick else [1, 25, 200])
    repeats = args.repeats or (2 if args.quick else 8)
    report = Report("ergosense: inductor settings of the compiled step, one process", [
        "per setup-iteration, process CPU time, one thread, float32, single agent, "
        f"N={N_OBJ}, T={T}, K={K}; variants alternate, {repeats} rounds"])
    for kind in args.kinds:
        table = Table(f"{kind}: us per setup-iteration", [
            "batch", "variant", "compile s", "median", "min", "speed-up (first / this, median)",
            "final loss"])
        for S in batches:
            solver, init, lr = _solver(kind, S)
            steps = [_compiled(solver, init, lr, v) for v in variants]
            extra = {1: 200, 25: 80, 200: 40}.get(S, 40) // (4 if args.quick else 1)

            def seconds(step, k, init=init):
                state = step.init(init)
                t0 = time.process_time()
                step.run(state, k)
                return time.process_time() - t0

            times = [[] for _ in variants]
            for _ in range(repeats):
                for i, (step, _) in enumerate(steps):
                    times[i].append((seconds(step, extra + 1) - seconds(step, 1)) / extra / S)
            first = float(np.median(times[0]))
            for v, (step, comp), t in zip(variants, steps, times, strict=True):
                loss = float(step.run(step.init(init), 300).loss.mean())
                table.add(S, json.dumps(v), f"{comp:.1f}", f"{1e6 * np.median(t):.1f}",
                          f"{1e6 * min(t):.1f}", f"{first / np.median(t):.2f}", f"{loss:.8f}")
        report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
