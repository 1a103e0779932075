"""One solve in a fresh process, from the call to the result: what a one-off user waits for.

Workload: the plain ergodic problem (synthetic 64 x 64 maps, N = 3, one agent, T = 100, K = 10,
budget 0.25, float32, 300 Adam steps) at batches of 1, 25 and 200 setups. Each row is one fresh
process (``subprocess``), one thread (pinned to one core, as ``peers.py`` pins the JAX peer);
the clock is the wall clock from just before the solve is called to its result (``import``
of torch and ergosense, or of jax, before it; reported apart). Engines:

- ``eager``: ``optimise_plain`` with ``solver.compile=false``;
- ``default``: ``optimise_plain`` with the default settings (``solver.compile=auto``);
- ``compiled``: ``solver.compile=true`` (a ``torch.compile`` in the process; torch's own
  caches as the previous rows left them);
- ``package per shape (first)``: ``solver.compile=true, solver.compile_cache=true,
  solver.compile_shapes=each`` with no package of the shape yet (it is built: the time a machine
  pays once per shape);
- ``package per shape``: the same with the package built (loaded by torch's C++ loader);
- ``package any shape (first)``: ``solver.compile_cache=true`` (``compile=auto``,
  ``compile_shapes=any``) with an empty cache folder: the one package of every batch size is
  built (first batch size only: later sizes load it);
- ``package any shape``: the same with the package built;
- ``jax``: the JAX peer (``peers/jax_peer.py``), ``jit`` included (its first call of the shape).

Run from the repository root (needs the ``bench`` extra for the jax rows)::

    python benchmarks/first_solve.py [--sizes 1,25,200] [--out FILE]
    python benchmarks/first_solve.py --method mosse_equal --other ../old   # es.solve, and an
                                                                          # older checkout
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

ENGINE = r"""
import json, os, sys, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
t0 = time.perf_counter()
import numpy as np, torch
torch.set_num_threads(1); torch.set_flush_denormal(True)
import ergosense as es
from ergosense.maps import synthetic_maps
S, settings, method = int(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
maps = synthetic_maps(S, 3, 64, seed=0)
p = es.make_problem(maps, np.ones((1, 3), bool), 0.25, K=10, T=100, dtype=torch.float32)
imported = time.perf_counter() - t0
t1 = time.perf_counter()
if method == "plain":
    record = es.optimise_plain(p, es.SolverSettings(**settings)).record
else:
    record = es.solve(p, method, es.SolverSettings(**settings)).record
solve = time.perf_counter() - t1
loss = record.loss if hasattr(record, "loss") else record.terms["loss"]  # older checkouts
print(json.dumps({"import_s": imported, "solve_s": solve, "final_loss": float(loss.mean())}))
"""

JAX = r"""
import json, os, sys, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                      "intra_op_parallelism_threads=1")
t0 = time.perf_counter()
import numpy as np, torch
torch.set_num_threads(1)
import jax
import ergosense as es
from ergosense.core.initial import initial_controls
from ergosense.maps import synthetic_maps
sys.path.insert(0, sys.argv[2])
import jax_peer as jp
S = int(sys.argv[1])
maps = synthetic_maps(S, 3, 64, seed=0)
p = es.make_problem(maps, np.ones((1, 3), bool), 0.25, K=10, T=100, dtype=torch.float32)
st = es.SolverSettings()
v0 = initial_controls(p, st)
args = jp.plain_args(p.xi_combined.numpy(), p.starts.numpy(), p.agent_mask.numpy(), v0.numpy())
solver = jp.make_plain_solver(iterations=st.iterations, lr=st.lr, dt=float(p.dt),
                              u_max=float(p.dynamics.u_max))
imported = time.perf_counter() - t0
t1 = time.perf_counter()
out = jax.block_until_ready(solver(*args))
solve = time.perf_counter() - t1
print(json.dumps({"import_s": imported, "solve_s": solve,
                  "final_loss": float(np.asarray(out["loss"]).mean())}))
"""


def run(code: str, *args, env=None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", **(env or {})}
    cwd = env["PYTHONPATH"]
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, cwd=cwd,
                         capture_output=True, text=True)
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1][:200]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="1,25,200")
    parser.add_argument("--method", default="plain",
                        help="plain (optimise_plain; with the JAX peer) or a method of es.solve")
    parser.add_argument("--other", type=Path, default=None,
                        help="an older checkout: its default settings as one more row")
    parser.add_argument("--skip", default="",
                        help="comma-separated engine names to leave out (e.g. the builds)")
    parser.add_argument("--cache", default=None,
                        help="the package folder (default: a new empty one)")
    parser.add_argument("--out")
    a = parser.parse_args()
    cache = a.cache or tempfile.mkdtemp(prefix="ergosense-first-solve-")
    each = {"compile": "true", "compile_cache": True, "compile_shapes": "each"}
    engines = [("eager", {"compile": "false"}), ("default", {}),
               ("compiled", {"compile": "true"}),
               ("package per shape (first)", each), ("package per shape", each),
               ("package any shape (first)", {"compile_cache": True}),
               ("package any shape", {"compile_cache": True})]
    lines = ["| batch | engine | import (s) | call to result (s) | mean final loss |",
             "|---:|---|---:|---:|---:|"]
    for i, S in enumerate(map(int, a.sizes.split(","))):
        rows = [(name, run(ENGINE, S, json.dumps(s), a.method,
                           env={"ERGOSENSE_CACHE_DIR": cache}))
                for name, s in engines if name not in a.skip.split(",")
                and (i == 0 or name != "package any shape (first)")]
        if a.other:
            rows.append((f"{a.other.name} default", run(ENGINE, S, "{}", a.method,
                                                         env={"PYTHONPATH": str(a.other)})))
        if a.method == "plain":
            rows.append(("jax", run(JAX, S, HERE / "peers")))
        for name, r in rows:
            line = (f"| {S} | {name} | {r['import_s']:.2f} | {r['solve_s']:.2f} | "
                    f"{r['final_loss']:.6f} |" if "error" not in r
                    else f"| {S} | {name} | - | - | failed: {r['error']} |")
            lines.append(line)
            print(line, flush=True)
    if a.out:
        Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
