"""What per-setup early stopping would save (hand-run; measures the lever, prints a table).

Run from the repository root::

    python benchmarks/early_stopping.py            # 200 setups, 300 and 1000 iterations, ~30 s
    python benchmarks/early_stopping.py --quick    # 25 setups, 300 iterations
    python benchmarks/early_stopping.py --out benchmarks/RESULTS-early-stopping.md

W1's workload (200 synthetic single-agent setups, N = 3, T = 100, K = 10, budget 0.25,
float32) is solved with ``optimise_mosse(problem, SolverSettings(iterations=n, log_every=1))``
and the per-setup loss history is replayed against stopping rules "stop a setup once its best loss
so far fell by less than ``tol`` (relative) over the last ``window`` iterations" (the best so far,
because Adam's loss is not monotone). For each rule: how many
setups would stop before ``n``, the mean stopping iteration, the setup-iterations saved (the best
case, a batch compacted as setups stop, assuming cost proportional to the active setups), the
iterations saved by the whole batch without compaction (it runs until its last setup stops), and
the loss given up (mean relative excess of the best loss at the stop over the best loss of the
full run).
"""

from __future__ import annotations

import numpy as np
import torch
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch, parse_args

configure_torch()

from ergosense import (  # noqa: E402
    SolverSettings,
    make_problem,
    optimise_mosse,  # noqa: E402
)
from ergosense.maps import synthetic_maps  # noqa: E402

RULES = [(25, 1e-2), (25, 1e-3), (50, 1e-3), (50, 1e-4)]


def stop_iterations(history: np.ndarray, window: int, tol: float) -> np.ndarray:
    """First iteration ``t >= window`` with ``(B[t - window] - B[t]) / |B[t - window]| < tol``
    for the best loss so far ``B``, per setup; ``n`` (no stop) where none. ``history``
    ``(n, S)``."""
    n = history.shape[0]
    best = np.minimum.accumulate(history, axis=0)
    past, now = best[:-window], best[window:]
    flat = (past - now) / np.abs(past) < tol  # (n - window, S)
    first = np.where(flat.any(axis=0), flat.argmax(axis=0) + window, n)
    return first


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n_setups, counts = (25, (300,)) if args.quick else (200, (300, 1000))
    report = Report(
        "ergosense early-stopping lever" + (" (--quick)" if args.quick else ""),
        [f"workload: {n_setups} synthetic single-agent setups, N={N_OBJ}, T={T}, K={K}, "
         f"{GRID}x{GRID} maps, budget {BUDGET}, float32, full MO-SS-E objective",
         "loss: the per-setup MO-SS-E loss recorded every iteration (log_every=1)"],
    )
    maps = synthetic_maps(n_setups, N_OBJ, GRID, seed=0)
    problem = make_problem(maps, np.ones((1, N_OBJ), dtype=bool), BUDGET, K=K, T=T,
                           dtype=torch.float32)
    for n in counts:
        record = optimise_mosse(problem, SolverSettings(iterations=n, log_every=1)).record
        history = record.history  # (n, S)
        best = np.minimum.accumulate(history, axis=0)
        final = best[-1]
        table = Table(f"{n} iterations: stopping rules replayed on the loss history",
                      ["window", "tol", "setups stopped early", "mean stop iteration",
                       "setup-iterations saved (compacted)", "batch iterations saved",
                       "loss given up (mean rel.)"])
        for window, tol in RULES:
            stop = stop_iterations(history, window, tol)
            at_stop = best[np.minimum(stop, n - 1), np.arange(history.shape[1])]
            table.add(window, f"{tol:g}", f"{int((stop < n).sum())} / {len(stop)}",
                      f"{stop.mean():.0f}", f"{100 * (1 - stop.mean() / n):.1f} %",
                      f"{100 * (1 - stop.max() / n):.1f} %",
                      f"{100 * np.mean((at_stop - final) / np.abs(final)):.2f} %")
        table.notes.append("compacted: the upper bound of what dropping stopped setups from the "
                           "batch could save; without compaction a stopped setup still costs its "
                           "share of every batched operation until the batch ends")
        report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
