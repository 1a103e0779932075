"""The arithmetic floor of a Hydra cell: its solves at the compiled engine's large-batch rate.

What a cell would cost if nothing but the arithmetic of its solves remained (no compile, no
per-call or per-iteration fixed cost, no padded agents, no evaluation or I/O), as a lower bound
to hold a speed target against. Run from the repository root::

    python benchmarks/floor.py [--quick] [--out benchmarks/RESULTS-floor.md]
        [--setups-per-size 25] [--budgets 4] [--weightings 15] [--target 54.2]

1. **Rates.** Per agent-step-iteration on one large batch of teams (50 setups x 10 agents, each
   carrying all 3 sensors; synthetic 64 x 64 maps, T = 100, K = 10, float32, the default
   settings), for the plain ergodic problem (``optimise_plain``) and the MO-SS-E objective
   (``optimise_mosse``, equal per-sensor targets), eager and compiled (``solver.compile``): each
   solver timed at 30 and 300 iterations after a warm-up solve that compiles the shape, one
   iteration = ``(t(300) - t(30)) / 270``, the minimum over the repeats (process CPU time).
2. **Work.** The agent-step-iterations of a ``per_size=true`` cell of ``mosse_systematic_polish``
   (``setups-per-size`` setups for each team size 3..10, ``budgets`` budgets, MO-ES over
   ``weightings`` weight vectors): MO-ES ``A W T I``, the joint solve ``A B T (I - I_p)``, the
   polish pass ``A B T I_p`` with ``A`` the real agents, ``I`` the iterations and ``I_p`` the
   polish iterations (a third). MO-ES and the polish pass are priced at the plain rate (the
   polish objective does at least the plain work), the joint solve at the MO-SS-E rate.
3. **Floor** = sum of work x compiled rate, against ``--target`` seconds.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _bench import Report, Table, configure_torch

from ergosense import SolverSettings, make_problem, optimise_mosse, optimise_plain
from ergosense.maps import synthetic_maps
from ergosense.methods.solve import polish_split, sensor_targets

TEAM_SIZES = range(3, 11)


def rate(problem, kind: str, compile_mode: str, repeats: int, iterations: int) -> float:
    """Seconds per iteration of one solve of ``problem`` (module docstring, 1.)."""
    targets = sensor_targets(problem, "equal")

    def run(n):
        settings = SolverSettings(iterations=n, compile=compile_mode)
        t = time.process_time()
        if kind == "plain":
            optimise_plain(problem, settings)
        else:
            optimise_mosse(problem, settings, targets=targets)
        return time.process_time() - t

    short = max(2, iterations // 10)
    run(short)  # warm-up: compiles the shape
    best = min(run(iterations) - run(short) for _ in range(repeats))
    return best / (iterations - short)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, 60 iterations")
    parser.add_argument("--out", default=None)
    parser.add_argument("--setups-per-size", type=int, default=25)
    parser.add_argument("--budgets", type=int, default=4)
    parser.add_argument("--weightings", type=int, default=15)
    parser.add_argument("--target", type=float, default=162.7 / 3,
                        help="seconds to compare the floor with (default: 510a2a9's 162.7 s "
                             "for the per_size cell, divided by 3)")
    args = parser.parse_args()
    configure_torch()
    repeats, iterations = (1, 60) if args.quick else (3, 300)
    S, M = 50, 10
    problem = make_problem(synthetic_maps(S, 3, 64, seed=0), [np.ones((M, 3), bool)] * S, 0.25,
                           K=10, T=100, seeds=list(range(S)))
    report = Report("Arithmetic floor of a per_size cell", [
        f"rates: {S} setups x {M} agents, T = 100, K = 10, float32, {iterations} vs "
        f"{max(2, iterations // 10)} iterations, min of {repeats}, process CPU time"])
    rates = Table("Per agent-step-iteration (us)", ["problem", "eager", "compiled",
                                                    "eager / compiled"])
    r = {}
    for kind in ("plain", "mosse"):
        for mode in ("false", "true"):
            r[kind, mode] = rate(problem, kind, mode, repeats, iterations) / (S * M * problem.T)
        rates.add(kind, f"{r[kind, 'false'] * 1e6:.4f}", f"{r[kind, 'true'] * 1e6:.4f}",
                  f"{r[kind, 'false'] / r[kind, 'true']:.2f}")
    report.add(rates)

    settings = SolverSettings()
    joint, polish = polish_split(settings, None)
    agents = args.setups_per_size * sum(TEAM_SIZES)
    T, B, W = problem.T, args.budgets, args.weightings
    work = [("MO-ES", agents * W * T * settings.iterations, "plain"),
            ("joint MO-SS-E", agents * B * T * joint, "mosse"),
            ("polish", agents * B * T * polish, "plain")]
    floor = Table(f"Floor of the cell ({agents} agents, {B} budgets, {W} weightings, "
                  f"{settings.iterations} iterations, {polish} of them polish)",
                  ["solve", "agent-step-iterations", "rate", "eager s", "compiled s"])
    total = {"false": 0.0, "true": 0.0}
    for name, n, kind in work:
        for mode in total:
            total[mode] += n * r[kind, mode]
        floor.add(name, f"{n:.3g}", kind, f"{n * r[kind, 'false']:.1f}",
                  f"{n * r[kind, 'true']:.1f}")
    floor.add("total", "", "", f"{total['false']:.1f}", f"{total['true']:.1f}")
    floor.notes.append(f"target {args.target:.1f} s: the compiled floor is "
                       f"{total['true'] / args.target:.2f}x the target")
    report.add(floor)
    report.finish()
    report.write(None if args.out is None else Path(args.out))


if __name__ == "__main__":
    main()
