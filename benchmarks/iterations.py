"""Ergodic metric vs Adam iterations for MO-SS-E (hand-run; decides the default iteration count).

Run from the repository root::

    python benchmarks/iterations.py                 # full run, n in 50..2000, 1-2 minutes
    python benchmarks/iterations.py --quick         # n in 50..300, under 30 s
    python benchmarks/iterations.py --out benchmarks/RESULTS-iterations.md
    python benchmarks/iterations.py --methods mosse_equal mosse_equal_polish   # other methods

25 synthetic single-agent setups (3 objectives, 64 x 64 maps, T = 100, K = 10, float32, one agent
carrying all 3 sensors) at budgets 0.25 and 0.5, solved as one batch of 50 elements (a setup keeps
its seed at both budgets, so it starts from the same draw). For each method and iteration count
``n``: ``ergosense.solve(problem, method, SolverSettings(iterations=n))``, then
``ergosense.evaluate(problem, plan.positions, plan.samples)``; the table gives the mean of the
per-objective metric over setups and objectives (per budget and both), its standard error over
setups, the change from the previous ``n``, the combined-map metric of the whole trajectory, and
the wall / CPU time of the solve (``n`` = 1200 and 2000 go past the 50..800 range to show where
the curve flattens). A ``*_polish`` method spends ``n // 3`` of its ``n`` Adam steps on
the polish pass (the default ``polish_iterations``), so every method runs ``n`` steps in all.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from _bench import GRID, N_OBJ, K, Report, T, Table, configure_torch, parse_args

configure_torch()

import ergosense  # noqa: E402
from ergosense import SolverSettings, make_problem  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

N_SETUPS = 25
BUDGETS = (0.25, 0.5)
METHODS = ("mosse_equal_polish", "mosse_free")
FULL_N = (50, 100, 200, 300, 500, 800, 1200, 2000)
QUICK_N = (50, 100, 200, 300)


def build_problem():
    maps = synthetic_maps(N_SETUPS, N_OBJ, GRID, seed=0)
    reps = len(BUDGETS)
    return make_problem(
        np.concatenate([maps] * reps), np.ones((1, N_OBJ), dtype=bool),
        np.repeat(BUDGETS, N_SETUPS), seeds=np.tile(np.arange(N_SETUPS), reps),
        K=K, T=T, dtype=torch.float32,
    )


def main() -> None:
    args = parse_args(__doc__.splitlines()[0], methods=METHODS)
    ns = QUICK_N if args.quick else FULL_N
    report = Report(
        "ergosense metric vs iterations" + (" (--quick)" if args.quick else ""),
        [f"workload: {N_SETUPS} synthetic setups x budgets {BUDGETS} in one batch, N={N_OBJ}, "
         f"T={T}, K={K}, {GRID}x{GRID} maps, single agent with all sensors, float32",
         "metric: ergosense.evaluate(...).metric (float64), mean over setups and objectives; "
         "+- is the standard error over setups of the per-setup mean over objectives",
         f"current default: SolverSettings().iterations = {SolverSettings().iterations}"],
    )
    problem = build_problem()
    budget = problem.budget.cpu().numpy()
    ergosense.solve(problem.select(slice(0, 2)), "mosse_free", SolverSettings(iterations=2))

    for method in args.methods:
        table = Table(
            f"{method}: mean metric vs iterations",
            ["iterations", *[f"metric b={b}" for b in BUDGETS], "metric both", "change",
             "combined", "wall s", "cpu s"],
        )
        previous = None
        for n in ns:
            w0, c0 = time.perf_counter(), time.process_time()
            plan = ergosense.solve(problem, method, SolverSettings(iterations=n))
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            ev = ergosense.evaluate(problem, plan.positions, plan.samples)
            per_setup = ev.metric.mean(axis=1)  # (S,)
            cells = []
            for b in (*BUDGETS, None):
                x = per_setup if b is None else per_setup[np.isclose(budget, b)]
                cells.append(f"{x.mean():.5f} +- {x.std(ddof=1) / np.sqrt(len(x)):.5f}")
            mean = per_setup.mean()
            change = "" if previous is None else f"{100 * (mean / previous - 1):+.1f}%"
            previous = mean
            table.add(n, *cells, change, f"{ev.combined.mean():.5f}", f"{wall:.1f}",
                      f"{cpu:.1f}")
        table.notes.append("change: relative change of 'metric both' from the previous row")
        if method.endswith("_polish"):
            table.notes.append("times include the polish pass (n // 3 of the n iterations) "
                               "and the projection")
        report.add(table)

    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
