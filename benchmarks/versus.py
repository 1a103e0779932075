"""This engine against another checkout of ergosense (e.g. an older commit in a git worktree),
side by side in one run: the same workloads, timed alternately in two child processes.

Workloads (one thread, float32, synthetic 64 x 64 maps, N = 3, T = 100, K = 10, budget 0.25):
``plain`` (the plain ergodic problem) and ``mosse`` (the full MO-SS-E objective) per
setup-iteration at batch sizes 1, 25 and 200 (single agent), eager and compiled, by the
difference method of ``engine.py`` (``(t(n) - t(1)) / (n - 1)``, :data:`STEPS`); and ``cell``:
the wall time of one Hydra job (``--cell`` overrides) run by each checkout's own app.

Each (workload, batch, mode) starts ``--pairs`` pairs of children, one per checkout; each
builds its problem and compiles once (later pairs find inductor's cache warm), then both are
timed in turn, ``--rounds`` times, the order alternating. The speed-up is the median over all
rounds of the paired ratio (other / this): on a shared machine whose speed drifts by tens of per
cent within seconds, a pair taken seconds apart sees the same machine, where separate runs
minutes apart did not; and fresh pairs cover an engine whose speed differs from one process to
the next (seen here: the same compiled solve 28 and 43 us per setup-iteration in two runs).

    python benchmarks/versus.py --other /path/to/old/checkout [--quick] [--out FILE]
        [--cell "scenario=heterogeneous per_size=true method=mosse_systematic_polish"]
        [--other-compiled]   (the other's compiled step too: compiled vs compiled; without
                              it this engine's compiled step is set against the other's
                              default)
        [--rounds R] [--pairs P]   (alternating rounds per pair of children, default 5;
                                    fresh pairs per cell, default 3)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import Report, Table  # noqa: E402

HERE = Path(__file__).resolve().parents[1]
# iterations of the timed solve by mode and batch: each long enough (~0.2-0.6 s here) that the
# difference t(n) - t(1) is not lost in the fixed cost of a solve
STEPS = {"eager": {1: 150, 25: 60, 200: 25}, "compiled": {1: 3000, 25: 400, 200: 100}}

SERVER = r"""
import json, sys, time, numpy as np, torch
torch.set_num_threads(1); torch.set_flush_denormal(True)
import ergosense as es
try:
    from ergosense import optimise_mosse, optimise_plain
except ImportError:  # older layout
    from ergosense.solver import optimise_mosse, optimise_plain
from ergosense.maps import synthetic_maps
kind, S = sys.argv[1], int(sys.argv[2])
extra = {} if sys.argv[3] == "-" else {"compile": sys.argv[3]}  # older engines: no such field
maps = synthetic_maps(S, seed=0)
p = es.make_problem(maps, np.ones((1, 3), bool), 0.25, K=10, T=100, dtype=torch.float32)
fn = optimise_mosse if kind == "mosse" else optimise_plain
def seconds(k):
    t = time.process_time(); fn(p, es.SolverSettings(iterations=k, **extra))
    return time.process_time() - t
seconds(2)  # the compile (or eager warm-up), before any timing
print("ready", flush=True)
for line in sys.stdin:
    n = int(line)
    one = seconds(1)
    print(json.dumps({"per_iteration": (seconds(n) - one) / (n - 1)}), flush=True)
"""


class Server:
    """One checkout's solve of one workload in a child process that stays up: started (and
    compiled) once, then timed on request, so that two engines' timings can alternate round
    by round while neither child is running."""

    def __init__(self, root: Path, kind: str, S: int, compile_field: str):
        env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen([sys.executable, "-c", SERVER, kind, str(S), compile_field],
                                     env=env, cwd=root, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)

    def ready(self) -> None:
        while (line := self.proc.stdout.readline()) and line.strip() != "ready":
            pass
        if not line:
            raise RuntimeError(f"benchmark child failed to start (exit {self.proc.wait()})")

    def per_iteration(self, n: int) -> float:
        """Seconds per iteration: ``(t(n) - t(1)) / (n - 1)`` over one solve of each."""
        self.proc.stdin.write(f"{n}\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())["per_iteration"]

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def paired(this: tuple, that: tuple, n: int, rounds: int, pairs: int) -> tuple[list, list]:
    """Per-iteration seconds of two workloads ``(root, kind, S, compile_field)``: ``pairs``
    fresh pairs of child processes (an engine's speed can differ from one process to the next),
    each timed in alternating order for ``rounds`` rounds (this first in even rounds)."""
    times = ([], [])
    for _ in range(pairs):
        servers = [Server(*this), Server(*that)]  # both compile at once, then wait
        try:
            for s in servers:
                s.ready()
            for r in range(rounds):
                for i in ((0, 1) if r % 2 == 0 else (1, 0)):
                    times[i].append(servers[i].per_iteration(n))
        finally:
            for s in servers:
                s.close()
    return times


def cell_run(root: Path, overrides: list[str]) -> tuple[float, float]:
    """Wall seconds and peak resident memory (GB, ``/usr/bin/time``) of one Hydra job."""
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = subprocess.run(["/usr/bin/time", "-f", "maxrss_kb=%M", sys.executable, "-m",
                              "ergosense", *overrides, "progress=false",
                              f"hydra.run.dir={tmp}/job"], env=env, cwd=root, check=True,
                             capture_output=True, text=True)
        seconds = time.perf_counter() - t0
    kb = [line for line in out.stderr.splitlines() if line.startswith("maxrss_kb=")][-1]
    return seconds, int(kb.split("=")[1]) / 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", required=True, help="the other checkout (repository root)")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out")
    parser.add_argument("--cell", default="", help="overrides of a job to time in both")
    parser.add_argument("--other-compiled", action="store_true",
                        help="also time the other checkout's compiled step (solver.compile)")
    parser.add_argument("--rounds", type=int, default=None,
                        help="alternating timing rounds per pair of children (default 5, 3 "
                             "with --quick)")
    parser.add_argument("--pairs", type=int, default=None,
                        help="fresh pairs of children per cell (default 3, 1 with --quick)")
    parser.add_argument("--kinds", nargs="+", default=["plain", "mosse"],
                        choices=["plain", "mosse"])
    parser.add_argument("--batches", nargs="+", type=int, default=None,
                        help="batch sizes (default 1 25 200; 1 25 with --quick)")
    parser.add_argument("--modes", nargs="+", default=["eager", "compiled"],
                        choices=["eager", "compiled"])
    args = parser.parse_args()
    other = Path(args.other).resolve()
    rounds = args.rounds or (3 if args.quick else 5)
    pairs = args.pairs or (1 if args.quick else 3)
    report = Report("ergosense: this engine vs " + str(other), [
        "per setup-iteration, process CPU time, one thread, float32, single agent, N=3, T=100, "
        f"K=10; {pairs} pair(s) of child processes per cell (one per engine, each compiled "
        f"once), the two timed alternately in {rounds} rounds per pair; speed-up: median over "
        "all rounds of the paired ratio other / this (range in brackets)"])
    sizes = args.batches or ((1, 25) if args.quick else (1, 25, 200))
    for kind in args.kinds:
        columns = ["batch"]
        if "eager" in args.modes:
            columns += ["this eager", "other eager", "speed-up eager (other / this)"]
        if "compiled" in args.modes:
            columns += ["this compiled",
                        "other compiled" if args.other_compiled else "other (its default)",
                        "speed-up compiled (other / this)"]
        table = Table(f"{kind}: us per setup-iteration, medians (compile excluded: each child "
                      "compiles before its first timing)", columns)
        for S in sizes:
            row = [S]
            for mode in args.modes:
                n = STEPS[mode][S] // (3 if args.quick else 1)
                this_field = "true" if mode == "compiled" else "false"
                # without --other-compiled the other runs its default (eager in older engines)
                that_field = this_field if args.other_compiled else "-"
                mine, theirs = paired((HERE, kind, S, this_field), (other, kind, S, that_field),
                                      n, rounds, pairs)
                ratios = [b / a for a, b in zip(mine, theirs, strict=True)]
                row += [f"{1e6 * float(np.median(mine)) / S:.1f}",
                        f"{1e6 * float(np.median(theirs)) / S:.1f}",
                        f"{np.median(ratios):.2f} [{min(ratios):.2f}, {max(ratios):.2f}]"]
            table.add(*row)
        report.add(table)
    if args.cell:
        overrides = args.cell.split()
        table = Table("one Hydra job (wall seconds, compile included; peak memory): "
                      + " ".join(overrides),
                      ["engine", "seconds", "peak GB", "speed-up (other / this)"])
        that, that_gb = cell_run(other, overrides)
        for label, extra in (("this, solver.compile=auto", ["solver.compile=auto"]),
                             ("this, solver.compile=true", ["solver.compile=true"]),
                             ("this, solver.compile=false", ["solver.compile=false"])):
            this, gb = cell_run(HERE, overrides + extra)
            table.add(label, f"{this:.1f}", f"{gb:.2f}", f"{that / this:.2f}")
        table.add("other", f"{that:.1f}", f"{that_gb:.2f}", "1.00")
        report.add(table)
    report.finish()
    report.write(Path(args.out) if args.out else None)


if __name__ == "__main__":
    main()
