"""Throughput of the batched MO-SS-E engine on one CPU thread (hand-run; prints tables).

Run from the repository root::

    python benchmarks/engine.py                 # full run, 1-2 minutes
    python benchmarks/engine.py --quick         # smoke run, under 30 s
    python benchmarks/engine.py --out benchmarks/RESULTS.md   # also write markdown
    python benchmarks/engine.py --clock wall    # wall-clock instead of process CPU time

Workloads (synthetic 64 x 64 maps, N = 3 objectives, T = 100 steps, K = 10, float32, budget
0.25, the full MO-SS-E objective; one iteration = forward + backward + Adam step):

- W1: single agent carrying all 3 sensors, batches of 1, 25, 200, 800 setups.
- W2: teams of 3..10 agents mixed in one padded batch (homogeneous and heterogeneous suites),
  against the same setups solved as one batch per team size (no padding); the padded batch as
  the engine runs it (grouped by team size, the default) and raw (``grouped=False``).
- References: (a) the W1 setups solved one at a time (batch of one in a Python loop); (b) a
  floor, the bare tensor work of one iteration (cosine tables + 4-channel coefficient contraction
  + normalisation + metric, forward and backward) at batch 200 and 800.
- Quality: final MO-SS-E loss of 200 setups solved in one batch vs in chunks of 25.

Per-iteration time is the *difference* method: ``optimise_mosse`` is timed at ``1`` and at ``n``
iterations (each count's time the minimum over interleaved repeats, after a warm-up) and the cost
of one iteration is ``(t(n) - t(1)) / (n - 1)``; the fixed cost of a call (initial draws, final
evaluation, the record) is the intercept ``t(1) - per_iteration`` and is reported separately.

The clock is this process's CPU time by default: torch runs on one thread, so on an idle core it
equals wall-clock time, and on a machine whose cores are shared with other jobs it does not count
the time the process was descheduled (cache and memory-bandwidth contention still show). The
footer prints CPU / wall for the whole run; ``--clock wall`` times wall-clock instead.

Only public functions are used (``make_problem``, ``optimise_mosse``, ``SolverSettings``,
``Problem.select``, ``pooled_ergodic_metric``, ``synthetic_maps``), so the benchmark keeps
working while the internals change.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, clock, configure_torch, parse_args

configure_torch()


from ergosense import (  # noqa: E402
    SolverSettings,
    make_problem,
    optimise_mosse,  # noqa: E402
)
from ergosense.core.metric import pooled_ergodic_metric  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

DTYPE = torch.float32

N1 = 1  # the short iteration count of the difference method
# W1: (batch size, long iteration count); repeats of each count; setups in the batch-of-one loop
# and its long count; floor reps at batch 200 / 800; W2 setups per team size, long count, repeats
FULL = dict(
    w1=[(1, 200), (25, 150), (200, 80), (800, 40)], repeats=5,
    loop_setups=50, loop=40, loop_repeats=2, floor_reps=(50, 20), w2_per_size=25, w2=21,
    w2_repeats=3, quality_iterations=300,
)
QUICK = dict(
    w1=[(1, 60), (25, 40), (200, 20), (800, 10)], repeats=2,
    loop_setups=10, loop=15, loop_repeats=1, floor_reps=(20, 5), w2_per_size=10, w2=6,
    w2_repeats=2, quality_iterations=30,
)
TEAM_SIZES = range(3, 11)


def single_agent_problem(n_setups: int):
    maps = synthetic_maps(n_setups, N_OBJ, GRID, seed=0)
    return make_problem(maps, np.ones((1, N_OBJ), dtype=bool), BUDGET, K=K, T=T, dtype=DTYPE)


CLOCK = time.process_time  # set from --clock in main()


def solve_seconds(problem, iterations: int, grouped: bool = True) -> float:
    """Seconds of ``optimise_mosse(problem, SolverSettings(iterations))``; ``grouped=False``
    forces the padded batch to run as one (no per-team-size grouping, no chunking)."""
    t0 = CLOCK()
    optimise_mosse(problem, SolverSettings(iterations=iterations, grouped=grouped))
    return CLOCK() - t0


def per_iteration(solve, n: int, repeats: int) -> tuple[float, float]:
    """``(seconds per iteration, fixed seconds per call)`` of ``solve(iterations)``.

    Difference method between ``N1 = 1`` and ``n`` iterations, each count's time the minimum over
    ``repeats`` interleaved runs (the short count gets twice as many, it is cheap), after a warm-up.
    """
    solve(N1 + 1)  # warm-up
    short, long = [], []
    for _ in range(repeats):
        short += [solve(N1), solve(N1)]
        long.append(solve(n))
    per = (min(long) - min(short)) / (n - N1)
    return per, min(short) - N1 * per


def floor_seconds(problem, reps: int, repeats: int) -> float:
    """Bare tensor work of one iteration: 4-channel coefficients of the positions, fwd + bwd."""
    S = problem.n_setups
    g = torch.Generator().manual_seed(0)
    x = (0.1 + 0.8 * torch.rand(S, 1, T, 2, generator=g, dtype=DTYPE)).requires_grad_()
    w = torch.rand(S, N_OBJ + 1, 1, T, generator=g, dtype=DTYPE).requires_grad_()
    target = torch.cat([problem.xi, problem.xi_combined[:, None]], dim=1)  # (S, 4, K, K)

    def step():
        x.grad = None
        w.grad = None
        # cosine tables on both axes + one contraction + normalisation + metric, fwd and bwd
        pooled_ergodic_metric(problem.basis, x, w, target).sum().backward()

    for _ in range(5):
        step()
    best = float("inf")
    for _ in range(repeats):
        t0 = CLOCK()
        for _ in range(reps):
            step()
        best = min(best, (CLOCK() - t0) / reps)
    return best


def heterogeneous_team(size: int, setup: int, seed: int = 0) -> np.ndarray:
    """Random non-empty sensor subsets per agent, every sensor carried; seeded per setup."""
    rng = np.random.default_rng([seed, 7, setup])
    bits = (np.arange(1, 2**N_OBJ)[:, None] >> np.arange(N_OBJ)) & 1  # the 7 non-empty subsets
    while True:
        team = bits[rng.integers(0, len(bits), size=size)].astype(bool)
        if team.any(axis=0).all():
            return team


def us(seconds: float) -> str:
    return f"{1e6 * seconds:,.1f}"


def main() -> None:
    global CLOCK
    args = parse_args(__doc__.splitlines()[0], with_clock=True)
    CLOCK = clock(args.clock)
    cfg = QUICK if args.quick else FULL
    report = Report(
        "ergosense engine benchmark" + (" (--quick)" if args.quick else ""),
        [f"workload: N={N_OBJ} objectives, T={T}, K={K}, {GRID}x{GRID} synthetic maps, "
         f"{str(DTYPE).replace('torch.', '')}, budget {BUDGET}, full MO-SS-E objective, Adam",
         f"per-iteration time: difference of {N1} and n iterations ({args.clock} clock), each "
         f"the min over {cfg['repeats']} repeat(s) (W2: {cfg['w2_repeats']}), after a warm-up"],
    )
    torch.manual_seed(0)
    solve_seconds(single_agent_problem(2), 3)  # first-call warm-up of torch

    # ---- W1 -------------------------------------------------------------------------------
    w1 = Table("W1: single agent, batch sweep",
               ["batch", "iters", "us/setup-iter", "ms/iter (batch)", "fixed s/call",
                "us/agent-step-iter"])
    engine = {}
    for S, n in cfg["w1"]:
        problem = single_agent_problem(S)
        per, fixed = per_iteration(lambda k, p=problem: solve_seconds(p, k), n, cfg["repeats"])
        engine[S] = per / S
        w1.add(S, f"{N1}->{n}", us(per / S), f"{1e3 * per:.2f}", f"{fixed:.3f}",
               f"{1e6 * per / (S * T):.3f}")
    w1.notes.append("fixed s/call: intercept of the two counts (initial draws, final loss, "
                    "record); not in the per-iteration figures")
    report.add(w1)

    # ---- references -----------------------------------------------------------------------
    big = single_agent_problem(max(S for S, _ in cfg["w1"]))
    singles = [big.select([s]) for s in range(cfg["loop_setups"])]

    def loop_seconds(n):
        t0 = CLOCK()
        for p in singles:
            optimise_mosse(p, SolverSettings(iterations=n))
        return CLOCK() - t0

    loop_per, loop_fixed = per_iteration(loop_seconds, cfg["loop"], cfg["loop_repeats"])
    loop_per /= len(singles)
    floors = {}
    for S, reps in zip((200, 800), cfg["floor_reps"], strict=True):
        floors[S] = floor_seconds(big.select(slice(0, S)), reps, cfg["repeats"]) / S

    ref = Table("References: engine vs batch-of-one loop (a) and tensor floor (b)",
                ["batch", "engine us/setup-iter", "(a) loop us/setup-iter",
                 "(b) floor us/setup-iter", "speedup (a)/engine", "overhead engine/(b)"])
    for S in (200, 800):
        ref.add(S, us(engine[S]), us(loop_per), us(floors[S]), f"{loop_per / engine[S]:.1f}x",
                f"{engine[S] / floors[S]:.2f}x")
    ref.notes += [
        f"(a): the first {len(singles)} W1 setups, each its own batch of one, in a Python loop; "
        f"difference of {N1}->{cfg['loop']} iterations over the whole loop (fixed cost per call "
        f"{loop_fixed / len(singles) * 1e3:.1f} ms, excluded)",
        "(b): ergosense.metric.pooled_ergodic_metric (cosine tables on both axes, the "
        "contraction of 4 channels, normalisation, ergodic metric; the engine's own fused "
        "kernel) forward and backward to positions and weights; no optimiser, no dynamics, "
        "no sensing softmax",
    ]
    report.add(ref)

    # ---- W2 -------------------------------------------------------------------------------
    per_size = cfg["w2_per_size"]
    sizes = np.tile(np.array(TEAM_SIZES), per_size)  # interleaved sizes in the mixed batch
    maps = synthetic_maps(len(sizes), N_OBJ, GRID, seed=1)
    suites = {
        "homogeneous": [np.ones((m, N_OBJ), dtype=bool) for m in sizes],
        "heterogeneous": [heterogeneous_team(int(m), s) for s, m in enumerate(sizes)],
    }
    n2 = cfg["w2"]
    w2 = Table(f"W2: teams of {TEAM_SIZES[0]}..{TEAM_SIZES[-1]}, {len(sizes)} setups "
               f"({per_size} per size), one padded batch vs one batch per size",
               ["suite", "sum team sizes", "padded M", "per-size sum ms/iter",
                "padded batch ms/iter", "padded us/agent-step-iter", "padding overhead",
                "raw padded ms/iter", "raw us/agent-step-iter", "raw overhead",
                f"raw in chunks of {per_size} / per-size"])
    for name, teams in suites.items():
        problem = make_problem(maps, teams, BUDGET, K=K, T=T, dtype=DTYPE)
        agent_steps = int(problem.team_sizes.sum()) * T
        padded, _ = per_iteration(lambda k, p=problem: solve_seconds(p, k), n2, cfg["w2_repeats"])
        raw, _ = per_iteration(lambda k, p=problem: solve_seconds(p, k, grouped=False), n2,
                               cfg["w2_repeats"])
        split = 0.0
        for m in TEAM_SIZES:
            sub = problem.select(np.flatnonzero(sizes == m))
            split += per_iteration(lambda k, p=sub: solve_seconds(p, k), n2,
                                   cfg["w2_repeats"])[0]
        chunked = 0.0
        for i in range(0, len(sizes), per_size):
            sub = problem.select(slice(i, i + per_size))
            chunked += per_iteration(lambda k, p=sub: solve_seconds(p, k, grouped=False), n2,
                                     cfg["w2_repeats"])[0]
        w2.add(name, agent_steps // T, problem.max_agents, f"{1e3 * split:.1f}",
               f"{1e3 * padded:.1f}", f"{1e6 * padded / agent_steps:.3f}",
               f"{padded / split:.2f}", f"{1e3 * raw:.1f}", f"{1e6 * raw / agent_steps:.3f}",
               f"{raw / split:.2f}", f"{chunked / split:.2f}")
    w2.notes += [
        f"iterations {N1}->{n2} (difference method); cost per agent-step-iteration = time / "
        "(sum of real team sizes * T * iterations)",
        "padded batch: optimise_mosse on the mixed batch padded to M = 10, as a user calls it "
        "(the engine solves it one team size at a time, chunked to SolverSettings.chunk_points "
        "agent-steps; ergosense.batching); padding overhead = its time / the sum over sizes of "
        "the time of a batch holding only the setups of that size",
        "raw padded: the same call with grouped=False, every padded agent computed; padded/real "
        f"agent-steps = {len(sizes) * max(TEAM_SIZES) / sizes.sum():.2f}",
        f"raw in chunks of {per_size}: the raw padded batch solved in chunks of {per_size} "
        "consecutive setups (every chunk still padded); raw overhead = (raw / chunked) x "
        "(chunked / per-size), i.e. batch-size (cache) effect x padded agents",
    ]
    report.add(w2)

    # ---- quality --------------------------------------------------------------------------
    its = cfg["quality_iterations"]
    p200 = big.select(slice(0, 200))
    settings = SolverSettings(iterations=its)
    joint = optimise_mosse(p200, settings)
    x_all, rec = joint.positions, joint.record
    loss_all = rec.loss
    chunks = [optimise_mosse(p200.select(slice(i, i + 25)), settings) for i in range(0, 200, 25)]
    loss_chunks = np.concatenate([c.record.loss for c in chunks])
    x_chunks = torch.cat([c.positions for c in chunks])
    diff = np.abs(loss_all - loss_chunks)
    qual = Table("Quality check: batch of 200 vs 8 chunks of 25 (final MO-SS-E loss per setup)",
                 ["iterations", "mean loss", "max abs diff", "max rel diff",
                  "max abs diff positions", "non-finite / diverged setups"])
    diverged = "n/a"  # the record's divergence flag, where the solver reports one
    diverged = str(int(np.count_nonzero(rec.diverged)))
    qual.add(its, f"{loss_all.mean():.5f}", f"{diff.max():.3g}",
             f"{(diff / np.abs(loss_chunks)).max():.3g}",
             f"{(x_all - x_chunks).abs().max().item():.3g}",
             f"{int(np.count_nonzero(~np.isfinite(loss_all)))} / {diverged}")
    qual.notes.append("not a test: float32, so differences up to ~1e-5 relative are rounding "
                      "(a batch-dependent result would show differences of order the loss)")
    report.add(qual)

    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
