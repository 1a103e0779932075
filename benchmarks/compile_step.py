"""``torch.compile`` of one whole optimiser step vs the eager engine (hand-run; prints tables).

Run from the repository root::

    python benchmarks/compile_step.py               # full run, ~10-15 minutes (many compiles)
    python benchmarks/compile_step.py --quick       # smoke run, ~3 minutes
    python benchmarks/compile_step.py --out benchmarks/RESULTS-compile-step.md
    python benchmarks/compile_step.py --peer        # also the JAX peer's plain solver, batch 1

Workload (``engine.py``'s W1): synthetic 64 x 64 maps, N = 3 objectives, one agent carrying all
three sensors, T = 100, K = 10, float32, budget 0.25, default :class:`~ergosense.SolverSettings`;
the MO-SS-E objective (``optimise_mosse``) and the plain ergodic one (``optimise_plain``).

The compiled step is :mod:`ergosense.core.compiled`: the engine's one step
(:func:`ergosense.core.step.step`: the objective's value and gradient by ``torch.func.grad``
through the hand-made metric and boundary backwards, the divergence guard, torch's Adam) in one
graph, the iteration count a 0-d tensor. Tables:

1. per setup-iteration at batch 1, 25, 200: the eager engine and the compiled step through the
   same solver (``optimise_*`` vs ``compiled.minimise``), by ``engine.py``'s difference
   method (``k = 1`` and ``k = n`` iterations, each the minimum over interleaved repeats);
2. compile options of the MO-SS-E step (``CompiledStep.run``): several iterations per call
   (``chunk``), ``dynamic=True``, ``max-autotune-no-cudagraphs``;
3. cold start: the first call of a new shape in this process, and in fresh processes with an
   empty inductor cache (``TORCHINDUCTOR_CACHE_DIR``) and then with that cache warm;
4. recompiles: graphs compiled across iterations, batch sizes (static / bucketed / dynamic) and
   team sizes, counted with ``torch._dynamo.utils.counters``;
5. break-even: the saving per iteration against the batch size and the iterations that repay a
   compile (cold and cached), which set ``compile="auto"``;
6. agreement with the eager engine after 300 steps (float32) and 60 steps (float64).

The clock is the process CPU time by default (``engine.py``); cold starts are wall time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import warnings

if "--peer" in sys.argv:  # one core for torch and XLA alike, before jax starts (peers.py)
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
    os.environ.setdefault("XLA_FLAGS",
                          "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from _bench import (  # noqa: E402
    BUDGET,
    GRID,
    N_OBJ,
    REPO,
    K,
    Report,
    T,
    Table,
    clock,
    configure_torch,
    parse_args,
)

configure_torch()

import ergosense.core.compiled as cc  # noqa: E402
from ergosense import SolverSettings, make_problem, optimise_mosse, optimise_plain  # noqa: E402
from ergosense.core.initial import initial_parameters  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

DTYPE = torch.float32
FULL = dict(batches=[(1, 200), (25, 150), (200, 80)], repeats=5, option_batches=[1, 25, 200],
            breakeven=[(4, 150), (100, 100), (400, 40)], recompiles=True)
QUICK = dict(batches=[(1, 60), (25, 40)], repeats=2, option_batches=[25], breakeven=[],
             recompiles=False)
CLOCK = time.process_time
warnings.filterwarnings("ignore", category=DeprecationWarning)
warnings.filterwarnings("ignore", message="Dynamo detected a call to a `functools.lru_cache`")


def problem_of(S: int, M: int = 1, dtype=DTYPE):
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    return make_problem(maps, np.ones((M, N_OBJ), dtype=bool), BUDGET, K=K, T=T, dtype=dtype)


def graphs() -> int:
    import torch._dynamo.utils

    return int(torch._dynamo.utils.counters["stats"]["unique_graphs"])


# ----------------------------------------------------------------------- the two solve paths
def eager_seconds(kind: str, problem, k: int) -> float:
    t0 = CLOCK()
    (optimise_mosse if kind == "mosse" else optimise_plain)(problem, SolverSettings(iterations=k))
    return CLOCK() - t0


def engine_solver(problem, settings, kind: str):
    """The optimiser's Solver and its initial parameters and learning rates (one team size)."""
    from ergosense.core.losses import make_objective
    from ergosense.core.solver import Solver

    init = initial_parameters(problem, settings)
    lr = {"v": settings.lr, "z": settings.lr_sensing}
    if kind == "plain":
        init, lr = {"v": init["v"]}, {"v": settings.lr}
    return Solver(make_objective(problem, settings, kind), settings), init, lr


def compiled_solve(problem, settings, kind: str, options=None):
    """The optimiser's solve through the compiled driver (its SolverResult)."""
    solver, init, lr = engine_solver(problem, settings, kind)
    return cc.minimise(solver, init, lr, mode="true", options=options)


def compiled_step(problem, settings, kind: str, options=None, rows=None):
    """``(CompiledStep, its initial state)`` of the optimiser's solve."""
    solver, init, lr = engine_solver(problem, settings, kind)
    step = cc.CompiledStep(solver.loss_fn, solver.config(lr), options=options, rows=rows)
    return step, step.init(init)


def compiled_seconds(kind: str, problem, k: int, options=None) -> float:
    t0 = CLOCK()
    compiled_solve(problem, SolverSettings(iterations=k), kind, options)
    return CLOCK() - t0


def per_iteration(solves: dict, n: int, repeats: int) -> dict:
    """Seconds per iteration of each ``solve(k)``: difference of ``k = 1`` and ``k = n``, each
    the minimum over ``repeats`` interleaved runs (two short ones per long one)."""
    short = {name: [] for name in solves}
    long = {name: [] for name in solves}
    for _ in range(repeats):
        for name, solve in solves.items():
            short[name] += [solve(1), solve(1)]
            long[name].append(solve(n))
    return {name: (min(long[name]) - min(short[name])) / (n - 1) for name in solves}


def first_call(fn) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of ``fn()``."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def variant_step(problem, settings, *, options=None):
    """A compiled MO-SS-E step: ``(advance(state, k) -> state, initial state)``."""
    step, state = compiled_step(problem, settings, "mosse", options or cc.CompileOptions())
    return (lambda st, k: step.run(st, k)), state


def time_iterations(advance, state, n: int, repeats: int) -> tuple[float, object]:
    """Seconds per iteration of ``advance(state, n)`` (min over ``repeats``)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = CLOCK()
        state = advance(state, n)
        best = min(best, (CLOCK() - t0) / n)
    return best, state


# --------------------------------------------------------------------------- cold start (3)
def child_cold_start(kind: str, S: int, loop: bool) -> None:
    """Run in a fresh process: print the seconds to the first compiled call as JSON."""
    t0 = time.perf_counter()
    problem = problem_of(S)
    settings = SolverSettings()
    ready = time.perf_counter()
    step, state = compiled_step(problem, settings, kind, cc.CompileOptions(loop=loop))
    wall, cpu = first_call(lambda: step.advance(state, 1))
    print(json.dumps({"setup_s": ready - t0, "first_call_s": wall, "first_call_cpu_s": cpu}))


def fresh_process(kind: str, S: int, cache: str, loop: bool) -> dict:
    env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=cache)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, __file__, "--child-cold", kind, str(S), str(int(loop))],
                         cwd=REPO,
                         env=env, capture_output=True, text=True, timeout=1800)
    total = time.perf_counter() - t0
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode or not lines:
        raise RuntimeError(f"child failed: {out.stderr[-2000:]}")
    return {**json.loads(lines[-1]), "process_s": total}


# --------------------------------------------------------------------------------- the peer
def peer_plain_seconds(problem, n: int, repeats: int) -> tuple[float, float]:
    """The JAX peer's plain solver (``benchmarks/peers``): ``(s per iteration, compile s)``."""
    from peers import jax_peer as jp

    from ergosense.core.optimise import initial_controls

    settings = SolverSettings()
    v0 = initial_controls(problem, settings).numpy()
    args = jp.plain_args(problem.xi_combined.numpy(), problem.starts.numpy(),
                         problem.agent_mask.numpy(), v0)
    exes, compile_s = {}, 0.0
    for k in (1, n):
        solver = jp.make_plain_solver(iterations=k, lr=settings.lr, dt=problem.dt,
                                      u_max=problem.u_max)
        t0 = CLOCK()
        exes[k] = solver.lower(*args).compile()
        compile_s = CLOCK() - t0
    runs = {k: [] for k in exes}
    for _ in range(repeats):
        for k, exe in exes.items():
            t0 = CLOCK()
            for _ in range(2 if k == 1 else 1):
                import jax

                jax.block_until_ready(exe(*args))
            runs[k].append((CLOCK() - t0) / (2 if k == 1 else 1))
    return (min(runs[n]) - min(runs[1])) / (n - 1), compile_s


def us(seconds: float) -> str:
    return f"{1e6 * seconds:,.1f}"


def main() -> None:
    global CLOCK
    if "--child-cold" in sys.argv:
        i = sys.argv.index("--child-cold")
        child_cold_start(sys.argv[i + 1], int(sys.argv[i + 2]), sys.argv[i + 3] == "1")
        return
    peer = "--peer" in sys.argv
    argv = [a for a in sys.argv if a != "--peer"]
    sys.argv = argv
    args = parse_args(__doc__.splitlines()[0], with_clock=True)
    CLOCK = clock(args.clock)
    cfg = QUICK if args.quick else FULL
    report = Report(
        "ergosense compiled step vs eager engine" + (" (--quick)" if args.quick else ""),
        [f"workload: single agent with all N={N_OBJ} sensors, T={T}, K={K}, {GRID}x{GRID} "
         f"synthetic maps, float32, budget {BUDGET}, default SolverSettings",
         f"per-iteration time: difference of 1 and n iterations ({args.clock} clock), each the "
         f"min over {cfg['repeats']} interleaved repeat(s), after a warm-up; cold starts: wall",
         "compiled step: ergosense.core.compiled, default CompileOptions (static shapes, "
         "cpp_wrapper, all iterations of a solve in one while_loop call)"])
    eager_seconds("mosse", problem_of(2), 3)  # first-call warm-up of torch

    # ---- 1. eager vs compiled -------------------------------------------------------------
    main_table = Table("1. eager engine vs compiled step, per setup-iteration",
                       ["objective", "batch", "iters", "eager us/setup-iter",
                        "compiled us/setup-iter", "speedup", "eager ms/iter",
                        "compiled ms/iter", "first call s (wall / cpu)"])
    measured = {}
    for kind in ("mosse", "plain"):
        for S, n in cfg["batches"]:
            problem = problem_of(S)
            cold = first_call(lambda k=kind, p=problem: compiled_seconds(k, p, 1))
            per = per_iteration({"eager": lambda k, p=problem, kd=kind: eager_seconds(kd, p, k),
                                 "compiled": lambda k, p=problem, kd=kind: compiled_seconds(
                                     kd, p, k)}, n, cfg["repeats"])
            measured[kind, S] = (per["eager"], per["compiled"], cold[0])
            main_table.add("MO-SS-E" if kind == "mosse" else "plain", S, f"1->{n}",
                           us(per["eager"] / S), us(per["compiled"] / S),
                           f"{per['eager'] / per['compiled']:.2f}x", f"{1e3 * per['eager']:.2f}",
                           f"{1e3 * per['compiled']:.2f}", f"{cold[0]:.1f} / {cold[1]:.1f}")
    main_table.notes += [
        "both through the same entry point: optimise_mosse / optimise_plain (the eager Solver) "
        "and compiled.minimise (the compiled step, record by the engine's loss)",
        "first call s: the first compiled solve of the shape in this process (trace, compile, "
        "or load from the inductor cache of earlier runs on this machine)",
    ]
    if peer:
        problem = problem_of(1)
        per, compile_s = peer_plain_seconds(problem, 200, cfg["repeats"])
        main_table.notes.append(
            f"JAX peer (benchmarks/peers, trig=xla), plain, batch 1: {us(per)} us/setup-iter "
            f"(compile {compile_s:.1f} s); compiled step / peer = "
            f"{measured['plain', 1][1] / per:.2f}")
    report.add(main_table)

    # ---- 2. formulations and options --------------------------------------------------------
    options_table = Table("2. MO-SS-E step: compile options (CompiledStep.run)",
                          ["batch", "variant", "us/setup-iter", "vs default", "vs eager",
                           "compile s (wall)", "graphs"])
    settings = SolverSettings()
    for S in cfg["option_batches"]:
        problem = problem_of(S)
        n = {1: 300, 25: 100, 200: 20}.get(S, 20)
        eager = measured.get(("mosse", S), (None,))[0]
        per_call = cc.CompileOptions(loop=False)
        variants = [("while_loop, one call per solve (default)", {}),
                    ("one call per iteration (loop=False)", {"options": per_call}),
                    ("loop=False, chunk=4 (4 unrolled iterations per call)",
                     {"options": cc.CompileOptions(loop=False, chunk=4)})]
        if S > 1:
            variants.append(("dynamic=True (implies loop=False)",
                             {"options": cc.CompileOptions(dynamic=True, loop=False)}))
        if S == max(cfg["option_batches"]):
            variants.append(("mode=max-autotune-no-cudagraphs", {"options": cc.CompileOptions(
                mode="max-autotune-no-cudagraphs")}))
        if args.quick:
            variants = [variants[0], variants[1], variants[-1]]
        base = None
        for name, kw in variants:
            g0 = graphs()
            advance, state = variant_step(problem, settings, **kw)
            holder = {}
            wall, _ = first_call(lambda a=advance, s=state, h=holder: h.update(s=a(s, 1)))
            t, _ = time_iterations(advance, holder["s"], n, cfg["repeats"])
            base = t if base is None else base
            options_table.add(S, name, us(t / S), f"{t / base:.2f}",
                              "-" if eager is None else f"{eager / t:.2f}x", f"{wall:.1f}",
                              graphs() - g0)
    options_table.notes += [
        "raw calls of the compiled function for n iterations (no record); vs default > 1: "
        "slower than the default step; vs eager: the engine's time from table 1; compile s: "
        "the first call (a compile, or a load from the inductor cache of earlier runs)",
    ]
    report.add(options_table)

    # ---- 3. cold start in fresh processes -----------------------------------------------------
    cold = Table("3. cold start of the MO-SS-E step, batch 25 (fresh processes)",
                 ["step", "process", "inductor cache", "to first compiled call s", "cpu s",
                  "whole process s"])
    for loop in (True, False):
        with tempfile.TemporaryDirectory() as cache:
            for label in ("first", "second"):
                r = fresh_process("mosse", 25, cache, loop)
                cold.add("while_loop (default)" if loop else "loop=False", label,
                         "empty" if label == "first" else "warm (the first's)",
                         f"{r['first_call_s']:.1f}", f"{r['first_call_cpu_s']:.1f}",
                         f"{r['process_s']:.1f}")
    cold.notes += ["to first compiled call: building the step and its first call (dynamo trace,"
                   " AOT, inductor: C++ compile or cache load); whole process: python start, "
                   "imports, problem, first call",
                   "the on-disk caches are torch's own under TORCHINDUCTOR_CACHE_DIR (default "
                   "/tmp/torchinductor_<user>): the FX graph and AOTAutograd caches take the "
                   "loop=False graph whole, but bypass a while_loop graph ('Can't cache "
                   "HigherOrderOperator: while_loop', torch 2.13), whose second process still "
                   "traces and lowers it and only finds its generated C++ compiled",
                   "cpu s: this process only (inductor compiles C++ in worker processes)"]
    report.add(cold)

    # ---- 4. recompiles ----------------------------------------------------------------------
    if cfg["recompiles"]:
        rec = Table("4. recompiles of the MO-SS-E step", ["sequence", "graphs compiled"])

        def count(seq):
            g0 = graphs()
            for S, M, options, iters in seq:
                problem = problem_of(S, M)
                step, state = compiled_step(problem, settings, "mosse", options,
                                            rows=cc.bucket_size(S) if options.bucket else None)
                step.run(state, iters)
            return graphs() - g0

        static, bucket = cc.CompileOptions(), cc.CompileOptions(bucket=True)
        dynamic = cc.CompileOptions(dynamic=True, loop=False)
        rec.add("batch 30: first call + 300 iterations", count([(30, 1, static, 300)]))
        rec.add("batches 10, 12, 14: static shapes",
                count([(10, 1, static, 3), (12, 1, static, 3), (14, 1, static, 3)]))
        rec.add("batches 10, 12, 14: bucketed (all padded to 16)",
                count([(10, 1, bucket, 3), (12, 1, bucket, 3), (14, 1, bucket, 3)]))
        rec.add("batches 10, 12, 14, 30: dynamic=True",
                count([(10, 1, dynamic, 3), (12, 1, dynamic, 3), (14, 1, dynamic, 3),
                       (30, 1, dynamic, 3)]))
        rec.add("teams of 2, 3, 4 (batch 8): static shapes",
                count([(8, 2, static, 3), (8, 3, static, 3), (8, 4, static, 3)]))
        rec.add("teams of 2, 3, 4 (batch 8): dynamic=True",
                count([(8, 2, dynamic, 3), (8, 3, dynamic, 3), (8, 4, dynamic, 3)]))
        rec.notes += ["graphs: torch._dynamo.utils.counters['stats']['unique_graphs'] before "
                      "and after (a graph compiled earlier in this process is reused, not "
                      "counted)",
                      "dynamic=True (one call per iteration: a dynamic while_loop does not "
                      "lower in torch 2.13) treats the spec's ints (agents, T) as symbols too; "
                      "sizes 0 and 1 are always specialised; 0 graphs: table 2's dynamic graph "
                      "serves them"]
        report.add(rec)

    # ---- 5. break-even ----------------------------------------------------------------------
    cached_s = float(cold.rows[1][3])
    first_s = float(cold.rows[0][3])
    be = Table("5. break-even of the compiled MO-SS-E step",
               ["batch", "eager ms/iter", "compiled ms/iter", "saving ms/iter", "speedup",
                f"iterations to repay a cold compile ({first_s:.0f} s)",
                f"iterations to repay a cached compile ({cached_s:.1f} s)"])
    rows = [(S, *measured["mosse", S][:2]) for S, _ in cfg["batches"]]
    for S, n in cfg["breakeven"]:
        problem = problem_of(S)
        compiled_seconds("mosse", problem, 1)
        per = per_iteration({"eager": lambda k, p=problem: eager_seconds("mosse", p, k),
                             "compiled": lambda k, p=problem: compiled_seconds("mosse", p, k)},
                            n, max(2, cfg["repeats"] - 2))
        rows.append((S, per["eager"], per["compiled"]))
    for S, e, c in sorted(rows):
        save = e - c
        be.add(S, f"{1e3 * e:.2f}", f"{1e3 * c:.2f}", f"{1e3 * save:.2f}", f"{e / c:.2f}x",
               f"{first_s / save:,.0f}" if save > 0 else "never",
               f"{cached_s / save:,.0f}" if save > 0 else "never")
    be.notes += ["a run of n iterations pays for its compile when n x saving > compile time; "
                 "compile='auto' (ergosense.core.compiled) compiles a shape once this "
                 "process's eager solves of it would have cost AUTO_COMPILE_SECONDS = "
                 f"{cc.AUTO_COMPILE_SECONDS:.0f} s (estimated from "
                 f"{1e3 * cc.EAGER_FIXED_SECONDS:.1f} ms + "
                 f"{1e6 * cc.EAGER_POINT_SECONDS:.2f} us per agent-step per iteration)"]
    report.add(be)

    # ---- 6. agreement -------------------------------------------------------------------------
    agree = Table("6. agreement with the eager engine",
                  ["objective", "dtype", "batch", "iterations", "max abs d params",
                   "max abs d positions", "max rel d loss", "engine f32 vs f64: max abs d "
                   "positions"])
    for dtype, iters in ((torch.float32, 300), (torch.float64, 60)):
        for kind in ("mosse", "plain"):
            S = 25
            problem = problem_of(S, dtype=dtype)
            st = SolverSettings(iterations=iters)
            got = compiled_solve(problem, st, kind)
            if kind == "mosse":
                eng = optimise_mosse(problem, st)
                d_par = max(float((got.params["v"] - eng.parameters).abs().max()),
                            float((got.params["z"].permute(0, 2, 3, 1) - eng.logits)
                                  .abs().max()))
            else:
                eng = optimise_plain(problem, st)
                d_par = float((got.params["v"] - eng.parameters).abs().max())
            x = problem.dynamics.rollout(problem.start_states, got.params["v"],
                                         problem.dt)[..., :2]
            rel = np.abs(got.loss - eng.record.loss) / np.abs(eng.record.loss)
            yard = "-"
            if dtype == torch.float32:
                p64 = problem_of(S, dtype=torch.float64)
                e64 = (optimise_mosse if kind == "mosse" else optimise_plain)(p64, st)
                yard = f"{float((eng.positions.double() - e64.positions).abs().max()):.1e}"
            agree.add("MO-SS-E" if kind == "mosse" else "plain",
                      str(dtype).replace("torch.", ""), S, iters, f"{d_par:.1e}",
                      f"{float((x - eng.positions).abs().max()):.1e}", f"{rel.max():.1e}", yard)
    agree.notes.append("the last column is the yardstick: how far the eager engine's own "
                       "float32 run is from its float64 run (rounding amplified by the "
                       "iterations)")
    report.add(agree)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
