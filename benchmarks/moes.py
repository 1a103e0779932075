"""MO-ES step: all setups x candidate weights in one batch vs one weight vector at a time.

25 synthetic single-agent setups (and 25 homogeneous teams of 3..10 with ``--teams``), the 15
weight vectors of the 0.25 simplex lattice, 300 Adam iterations, float32, one thread. Both paths
use the same engine and give the same objective vectors; prints wall times and the ratio.

    python benchmarks/moes.py [--teams] [--iterations 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _bench import configure_torch

from ergosense import SolverSettings, make_problem
from ergosense.combine import candidate_weights, mo_es
from ergosense.combine.moes import objective_vectors
from ergosense.maps import synthetic_maps
from ergosense.methods import plain_trajectory


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--teams", action="store_true")
    parser.add_argument("--iterations", type=int, default=300)
    args = parser.parse_args()
    configure_torch()
    S = 25
    maps = synthetic_maps(S, seed=0)
    sizes = [3 + s % 8 for s in range(S)] if args.teams else [1] * S
    problem = make_problem(maps, [np.ones((m, 3), bool) for m in sizes], 0.25)
    settings = SolverSettings(iterations=args.iterations)
    cand = candidate_weights(3)
    t0 = time.perf_counter()
    batched = mo_es(problem, cand, settings)
    t_batched = time.perf_counter() - t0
    t0 = time.perf_counter()
    costs = []
    for w in cand:
        traj = plain_trajectory(problem.with_combined(w), settings)
        costs.append(objective_vectors(problem, traj.positions))
    t_loop = time.perf_counter() - t0
    diff = np.abs(np.stack(costs, axis=1) - batched.costs).max()
    print(f"{'teams 3..10' if args.teams else 'single agent'}: {S} setups x {len(cand)} weights, "
          f"{args.iterations} iterations")
    print(f"batched MO-ES: {t_batched:.1f} s; one weight at a time: {t_loop:.1f} s; "
          f"ratio {t_loop / t_batched:.2f}x; max |objective vector difference| {diff:.2e}")


if __name__ == "__main__":
    main()
