"""One compiled step for every batch and team size: the AOTInductor package of
``CompileOptions(persist=True, dynamic=True)`` (``ergosense.core.symbolic``,
``benchmarks/README.md``), built once, then used at several (batch, team size) pairs.

Per shape: the state after ``--steps`` steps against the same driver run eagerly
(``CompiledStep(compile=False)``), and both times. The package is built at the first shape in
a fresh cache folder and loaded (not rebuilt) for every other one; the horizon ``T`` is fixed
(a package serves one ``T``), and every agent carries every sensor.

    python benchmarks/dynamic_package.py --kind plain --dtype float64 [--steps 20] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch  # noqa: E402

import ergosense as es  # noqa: E402
from ergosense.core import compiled as cc  # noqa: E402
from ergosense.core.initial import initial_parameters  # noqa: E402
from ergosense.core.losses import make_objective  # noqa: E402
from ergosense.core.solver import Solver  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

# (batch, team size): the first is built, the others load its package
SHAPES = ((6, 5), (2, 2), (25, 3), (7, 10), (200, 2))


def run(kind: str, S: int, M: int, dtype, steps: int, compile: bool):
    """``steps`` steps of the W1 workload with ``S`` setups of ``M`` agents through the
    any-shape package (``compile``) or the same driver eagerly: ``(step, state, seconds)``."""
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    p = es.make_problem(maps, np.ones((M, N_OBJ), bool), BUDGET, K=K, T=T, dtype=dtype)
    st = es.SolverSettings(iterations=steps)
    objective = make_objective(p, st, kind)
    lr = {"v": st.lr} if kind == "plain" else {"v": st.lr, "z": st.lr_sensing}
    step = cc.CompiledStep(objective, Solver(objective, st).config(lr), compile=compile,
                           options=cc.CompileOptions(persist=True, dynamic=True, loop=False))
    init = initial_parameters(p, st)
    state = step.init({k: init[k] for k in lr})
    if compile:
        step.advance(state, 0)  # builds or loads the package
    t0 = time.perf_counter()
    state = step.run(state, steps)
    return step, state, time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", choices=("plain", "mosse"), default="plain")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    parser.add_argument("--steps", type=int, default=20,
                        help="steps per shape (float64 parity: rounding differences of a team's "
                             "plain objective grow chaotically over hundreds of steps)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    configure_torch()
    dtype = getattr(torch, args.dtype)
    report = Report("One compiled step for every batch and team size",
                    [f"kind {args.kind}, {args.dtype}, W1 workload (N={N_OBJ}, T={T}, K={K}, "
                     f"every agent with every sensor), {args.steps} steps per shape, one package "
                     "call per step; reference: the same driver run eagerly"])
    table = Table("shapes served by one package",
                  ["setups x agents", "package", "package us per setup-iteration",
                   "eager us per setup-iteration", "max |v - v_eager|", "iterations"])
    with tempfile.TemporaryDirectory() as folder:
        os.environ["ERGOSENSE_CACHE_DIR"] = folder
        records = []
        for S, M in SHAPES:
            _, eager, eager_s = run(args.kind, S, M, dtype, args.steps, False)
            step, got, package_s = run(args.kind, S, M, dtype, args.steps, True)
            records.append(step.artifact)
            err = float((step.params(got)["v"] - eager.params["v"]).abs().max())
            per = 1e6 / args.steps / S
            table.add(f"{S} x {M}", "built" if step.artifact["built"] else "loaded",
                      f"{package_s * per:.1f}", f"{eager_s * per:.1f}", f"{err:.2e}",
                      int(got.iteration))
    build = records[0]
    table.notes.append(f"build: capture {build['capture_s']:.1f} s, export "
                       f"{build['export_s']:.1f} s, AOTInductor {build['compile_s']:.1f} s; "
                       "load " + ", ".join(f"{r['load_s'] * 1e3:.1f}" for r in records) + " ms; "
                       f"{len({r['path'] for r in records})} package file(s)")
    report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
