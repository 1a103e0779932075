"""Single agent, 25 seeded synthetic setups, 3 objectives, budgets 10/25/50/85 %: every method.

Uses the Python API only (no Hydra). Writes ``results/single_agent_synthetic.{md,csv}``: the mean
ergodic metric per objective and budget for each method, and the mean over objectives (the rows
carry the seed, the iterations and the code version; run from a committed tree).

    python experiments/single_agent_synthetic.py [--iterations 300] [--out results]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

import ergosense as es
from ergosense.combine import combine
from ergosense.experiment.job import code_version
from ergosense.maps import synthetic_maps
from ergosense.methods import MethodSpec, get_method

METHODS = ["uniform", "heuristic", "greedy", "mosse_free", "mosse_equal", "mosse_systematic",
           "mosse_free_polish", "mosse_equal_polish", "mosse_systematic_polish"]
BUDGETS = [0.10, 0.25, 0.50, 0.85]


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--setups", type=int, default=25)
    parser.add_argument("--out", default="results")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)

    maps = synthetic_maps(args.setups, seed=0)                 # (S, 3, 64, 64)
    team = np.ones((1, 3), dtype=bool)                         # one agent, all three sensors
    base = es.make_problem(maps, team, 1.0, seeds=np.arange(args.setups))
    settings = es.SolverSettings(iterations=args.iterations)
    t0 = time.perf_counter()
    base, moes = combine(base, "topsis", solver=settings)      # MO-ES + TOPSIS weights per setup
    print(f"MO-ES ({len(moes.candidates)} candidates x {args.setups} setups): "
          f"{time.perf_counter() - t0:.1f} s")
    rows = []
    for budget in BUDGETS:
        problem = base.with_budget(budget)
        trajectory = es.plain_trajectory(problem, settings)    # shared by the plain methods
        for method in METHODS:
            t = time.perf_counter()
            spec = get_method(method)
            plain = isinstance(spec, MethodSpec) and spec.trajectory == "plain"
            plan = es.solve(problem, method, settings, trajectory=trajectory if plain else None)
            ev = es.evaluate(problem, plan.positions, plan.samples)
            for s in range(args.setups):
                for i in range(problem.n_objectives):
                    rows.append({"method": method, "budget": budget, "setup": s,
                                 "objective": f"objective {i + 1}", "metric": ev.metric[s, i],
                                 "n_samples": ev.n_samples[s, i]})
            print(f"budget {budget:.0%} {method:20s} mean metric {ev.metric.mean():.4f} "
                  f"({time.perf_counter() - t:.1f} s)")
    df = pd.DataFrame(rows)
    # what produced the rows: the maps' and solver's seed, the iterations, the code
    df["seed"], df["iterations"], df["code_version"] = 0, args.iterations, code_version()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "single_agent_synthetic.csv", index=False)
    table = df.pivot_table(index="method", columns=["objective", "budget"], values="metric")
    per_setup = df.groupby(["method", "budget", "setup"])["metric"].mean()
    mean = per_setup.groupby(["method", "budget"]).mean().unstack("budget")
    mean.columns = pd.MultiIndex.from_tuples([("mean", b) for b in mean.columns])
    table = table.join(mean).loc[METHODS]
    lines = ["| method | " + " | ".join(f"{o} {b:.0%}" for o, b in table.columns) + " |",
             "|---" * (len(table.columns) + 1) + "|"]
    best = table.eq(table.min(axis=0), axis=1)
    for m in table.index:
        cells = [f"**{v:.4f}**" if best.loc[m, c] else f"{v:.4f}" for c, v in table.loc[m].items()]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    text = ("Single agent, synthetic maps, 25 setups, 3 objectives; mean ergodic metric "
            f"(lower is better), {args.iterations} Adam iterations, seed 0.\n\n" + "\n".join(lines))
    (out / "single_agent_synthetic.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
