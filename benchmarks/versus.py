"""This engine against another checkout of ergosense (e.g. an older commit in a git worktree),
side by side in one run: the same workloads, measured in alternating child processes.

Workloads (one thread, float32, synthetic 64 x 64 maps, N = 3, T = 100, K = 10, budget 0.25):
``plain`` (the plain ergodic problem) and ``mosse`` (the full MO-SS-E objective) per
setup-iteration at batch sizes 1, 25 and 200 (single agent), by the difference method of
``engine.py`` (k = 1 and k = n iterations, minimum over repeats); and ``cell``: the wall time of
one Hydra job (``--cell`` overrides) run by each checkout's own app.

    python benchmarks/versus.py --other /path/to/old/checkout [--quick] [--out FILE]
        [--cell "scenario=heterogeneous per_size=true method=mosse_systematic_polish"]
        [--other-compiled]   (the other's eager and compiled steps too: eager vs eager,
                              compiled vs compiled)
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import Report, Table  # noqa: E402

HERE = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, sys, time, numpy as np, torch
torch.set_num_threads(1); torch.set_flush_denormal(True)
import ergosense as es
try:
    from ergosense import optimise_mosse, optimise_plain
except ImportError:  # older layout
    from ergosense.solver import optimise_mosse, optimise_plain
from ergosense.maps import synthetic_maps
kind, S, n, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
extra = {} if sys.argv[5] == "-" else {"compile": sys.argv[5]}  # older engines: no such field
maps = synthetic_maps(S, seed=0)
p = es.make_problem(maps, np.ones((1, 3), bool), 0.25, K=10, T=100, dtype=torch.float32)
fn = optimise_mosse if kind == "mosse" else optimise_plain
def seconds(k):
    t = time.process_time(); fn(p, es.SolverSettings(iterations=k, **extra))
    return time.process_time() - t
seconds(2)
best = {1: 1e9, n: 1e9}
for _ in range(repeats):
    for k in (1, n):
        best[k] = min(best[k], seconds(k))
print(json.dumps({"per_iteration": (best[n] - best[1]) / (n - 1), "fixed": best[1]}))
'''


def child(root: Path, *args) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, *map(str, args)], env=env, cwd=root,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def best(root: Path, *args) -> float:
    """The smaller per-iteration time of two child processes."""
    return min(child(root, *args)["per_iteration"] for _ in range(2))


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
    args = parser.parse_args()
    other = Path(args.other).resolve()
    report = Report("ergosense: this engine vs " + str(other), [
        "per setup-iteration, process CPU time, one thread, float32, single agent, N=3, T=100, "
        "K=10; alternating child processes (this, other, this, other)"])
    sizes = (1, 25) if args.quick else (1, 25, 200)
    steps = {1: 40, 25: 30, 200: 20} if args.quick else {1: 120, 25: 80, 200: 40}
    repeats = 2 if args.quick else 3
    for kind in ("plain", "mosse"):
        columns = ["batch", "this eager", "this compiled", "other"]
        if args.other_compiled:
            columns += ["other compiled"]
        columns += ["speed-up eager (other / this)", "speed-up compiled (other / this)"]
        table = Table(f"{kind}: us per setup-iteration (compile excluded: a warm-up solve first)",
                      columns)
        for S in sizes:
            args_ = (kind, S, steps[S], repeats)
            eager = best(HERE, *args_, "false")
            that = best(other, *args_, "false" if args.other_compiled else "-")
            comp = best(HERE, *args_, "true")
            row = [S, f"{1e6 * eager / S:.1f}", f"{1e6 * comp / S:.1f}", f"{1e6 * that / S:.1f}"]
            that_comp = that
            if args.other_compiled:
                that_comp = best(other, *args_, "true")
                row.append(f"{1e6 * that_comp / S:.1f}")
            table.add(*row, f"{that / eager:.2f}", f"{that_comp / comp:.2f}")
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
