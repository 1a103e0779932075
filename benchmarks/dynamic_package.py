"""One compiled step with a symbolic batch size and team size, packaged by AOTInductor: one
package for every batch and team size (a candidate for persisting compiled solves,
``benchmarks/README.md``).

The step's graph is captured as :mod:`ergosense.core.artifacts` captures the loop (the graph
AOT autograd hands inductor), but from one step (``CompileOptions(loop=False, chunk=1)``; a
``while_loop`` with dynamic shapes does not lower in torch 2.13), at a batch of
``CAPTURE_BATCH`` setups of ``CAPTURE_AGENTS`` agents, with those two dimensions of every input
marked dynamic (the sizes are chosen unlike any other dimension of the workload, so the marks
find them). Its size arguments (``SymInt`` placeholders) are replaced by ``sym_size`` of the
tensors they measure, the graph is exported with a symbolic batch and team size
(``torch.export.Dim``) and compiled into a package, which is then loaded by torch's C++ loader
and driven from Python, one call per step, at several (batch, team size) pairs: its state after
``--steps`` steps against the same driver run eagerly, and the time. The horizon ``T`` is not
symbolic: the step's code specialises it (a package serves one ``T``). Reaches into engine
internals (``compiled._chunk_fn``): a measurement, not an API.

    python benchmarks/dynamic_package.py --kind plain --dtype float64 [--steps 20] [--out FILE]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils import _pytree as pytree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BUDGET, GRID, N_OBJ, K, Report, T, Table, configure_torch  # noqa: E402

import ergosense as es  # noqa: E402
from ergosense.core import artifacts  # noqa: E402
from ergosense.core import compiled as cc  # noqa: E402
from ergosense.core.compile_options import inductor_configs  # noqa: E402
from ergosense.core.losses import make_objective  # noqa: E402
from ergosense.core.solver import Solver  # noqa: E402
from ergosense.maps import synthetic_maps  # noqa: E402

# sizes 0 and 1 are specialised by dynamo: capture at larger ones, unlike N + 1 = 4 and K = 10
CAPTURE_BATCH, CAPTURE_AGENTS = 6, 5
SHAPES = ((2, 2), (6, 5), (25, 3), (7, 10), (200, 2))  # (batch, team size) served
_SIZE = re.compile(r"(.*)\.size\(\)\[(\d+)\]$")


def driver(kind: str, S: int, M: int, dtype, steps: int):
    """The one-step driver of the W1 workload with ``S`` setups of ``M`` agents (every agent
    with every sensor): ``(fn, args, spec)``."""
    maps = synthetic_maps(S, N_OBJ, GRID, seed=0)
    p = es.make_problem(maps, np.ones((M, N_OBJ), bool), BUDGET, K=K, T=T, dtype=dtype)
    st = es.SolverSettings(iterations=steps)
    objective = make_objective(p, st, kind)
    lr = {"v": st.lr} if kind == "plain" else {"v": st.lr, "z": st.lr_sensing}
    step = cc.CompiledStep(objective, Solver(objective, st).config(lr), compile=False,
                           options=cc.CompileOptions(loop=False, chunk=1))
    init = cc.initial_parameters(p, st)
    leaves, spec = pytree.tree_flatten(step.init({k: init[k] for k in lr}))
    fn = cc._chunk_fn(step.objective, step.config, spec, 1)
    args = (leaves, step.data, torch.tensor(steps),
            torch.tensor(int(step.objective.ramp_steps)), step.bias)
    return fn, args, spec


def scope_of(args) -> dict:
    return dict(zip(("leaves", "data", "limit", "ramp_steps", "bias"), args, strict=True))


def build(kind: str, dtype, path: Path, steps: int) -> tuple[list, dict]:
    """Capture, export with a symbolic batch and team size and package; ``(tensor sources,
    timings)``."""
    import torch._dynamo
    from torch._functorch.aot_autograd import aot_module_simplified

    fn, args, _ = driver(kind, CAPTURE_BATCH, CAPTURE_AGENTS, dtype, steps)
    marked = (CAPTURE_BATCH, CAPTURE_AGENTS)
    for t in pytree.tree_leaves(args[:2]):
        if isinstance(t, torch.Tensor):
            dims = [i for i, n in enumerate(t.shape) if n in marked]
            if dims:
                torch._dynamo.mark_dynamic(t, dims)
    got = {}

    def backend(gm, example_inputs):
        got["sources"] = [n.meta["grapharg"].source.name for n in gm.graph.nodes
                          if n.op == "placeholder"]

        def keep(graph, inputs):
            got["graph"] = graph
            return graph

        return aot_module_simplified(gm, example_inputs, fw_compiler=keep)

    t0 = time.perf_counter()
    torch.compile(fn, backend=backend, fullgraph=True)(*args)
    graph, sources = got["graph"], got["sources"]
    placeholders = [n for n in graph.graph.nodes if n.op == "placeholder"]
    by_source = dict(zip(sources, placeholders, strict=True))
    kept = []
    for source, node in zip(sources, placeholders, strict=True):
        m = _SIZE.match(source)
        if m is None:
            kept.append(source)
            continue
        tensor = by_source[m.group(1)]
        with graph.graph.inserting_after(tensor):
            size = graph.graph.call_function(torch.ops.aten.sym_size.int,
                                             (tensor, int(m.group(2))))
        node.replace_all_uses_with(size)
        graph.graph.erase_node(node)
    graph.graph.lint()
    graph.recompile()
    scope = scope_of(args)
    inputs = tuple(artifacts.resolve(s, scope) for s in kept)
    t1 = time.perf_counter()

    class Module(torch.nn.Module):
        def __init__(self, g):
            super().__init__()
            self.g = g

        def forward(self, *xs):
            return self.g(*xs)

    dim_of = {CAPTURE_BATCH: torch.export.Dim("batch", min=2, max=4096),
              CAPTURE_AGENTS: torch.export.Dim("agents", min=2, max=64)}
    shapes = tuple({i: dim_of[n] for i, n in enumerate(t.shape) if n in dim_of} or None
                   for t in inputs)
    program = torch.export.export(Module(graph), inputs, dynamic_shapes=(shapes,), strict=False)
    t2 = time.perf_counter()
    from torch._inductor import aoti_compile_and_package

    aoti_compile_and_package(program, package_path=str(path),
                                             inductor_configs=inductor_configs(kind) or None)
    t3 = time.perf_counter()
    return kept, {"capture": t1 - t0, "export": t2 - t1, "compile": t3 - t2}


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
    report = Report("One step with a symbolic batch, one AOTInductor package",
                    [f"kind {args.kind}, {args.dtype}, W1 workload (N={N_OBJ}, T={T}, K={K}, "
                     f"every agent with every sensor), {args.steps} steps per shape, one package "
                     "call per step from Python; reference: the same one-step driver run "
                     "eagerly"])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "step.pt2"
        sources, times = build(args.kind, dtype, path, args.steps)
        t0 = time.perf_counter()
        loader = torch._C._aoti.AOTIModelPackageLoader(str(path), "model", False, 1, -1)
        load = time.perf_counter() - t0
        table = Table("shapes served by the one package",
                      ["setups x agents", "package us per setup-iteration",
                       "eager us per setup-iteration", "max |v - v_eager|", "iterations"])
        for S, M in SHAPES:
            fn, run_args, spec = driver(args.kind, S, M, dtype, args.steps)
            start = [t.clone() for t in run_args[0]]
            eager = [t.clone() for t in run_args[0]]
            t0 = time.perf_counter()
            for _ in range(args.steps):  # eagerly the driver updates the leaves in place
                eager = fn(eager, *run_args[1:])
            eager_seconds = time.perf_counter() - t0
            scope = scope_of(run_args)
            leaves = start
            t0 = time.perf_counter()
            for _ in range(args.steps):
                scope["leaves"] = leaves
                leaves = list(loader.run([artifacts.resolve(s, scope) for s in sources]))
            seconds = time.perf_counter() - t0
            got = pytree.tree_unflatten(leaves, spec)
            want = pytree.tree_unflatten(list(eager), spec)
            err = float((got.params["v"] - want.params["v"]).abs().max())
            per = 1e6 / args.steps / S
            table.add(f"{S} x {M}", f"{seconds * per:.1f}", f"{eager_seconds * per:.1f}",
                      f"{err:.2e}",
                      int(got.iteration))
        table.notes.append(f"build: capture {times['capture']:.1f} s, export "
                           f"{times['export']:.1f} s, AOTInductor {times['compile']:.1f} s; "
                           f"load {load * 1e3:.1f} ms")
        report.add(table)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
