"""Persisting a compiled solve for later processes: torch's caches and packages, measured.

Run from the repository root::

    python benchmarks/compile_cache.py             # both solve kinds, ~18 minutes (many compiles)
    python benchmarks/compile_cache.py --quick     # the plain kind, fewer candidates, ~5-6 minutes
    python benchmarks/compile_cache.py --out benchmarks/RESULTS-compile-cache.md
    python benchmarks/compile_cache.py --chunk10   # also 10 unrolled steps per call (MO-SS-E's
                                                   # cold compile alone took ~4.5 minutes)

Workload W1 (``engine.py``, ``compile_step.py``): synthetic 64 x 64 maps, N = 3 objectives, one
agent carrying all three sensors, T = 100, K = 10, float32, budget 0.25, batch 25, default
:class:`~ergosense.SolverSettings`; the MO-SS-E step (``mosse``) and the plain ergodic one
(``plain``), each built as ``compile_step.py`` builds it (:class:`~ergosense.core.compiled.
CompiledStep` of the optimiser's solver).

The MO-SS-E kind runs every candidate below, the plain kind the main ones (1, 2b, 4b, 5, 6).
Every measurement is one fresh process (``subprocess``), timed by the wall clock from just before
the parent spawns it to the first result of a 300-iteration solve, split into: python start and
imports (torch, ergosense); setup (the problem, the step, its initial state); compile or load
(``advance(state, 0)``: dynamo, AOT autograd, inductor or their caches; or a package's load); the
300-iteration solve. A second 300-iteration solve from the same initial state in the same process
gives the steady cost per iteration. Each process has its own inductor cache folder
(``TORCHINDUCTOR_CACHE_DIR``) and compiles in-process (``TORCHINDUCTOR_COMPILE_THREADS=1``), one
torch thread. Candidates, per kind:

1. cold compile (empty cache), then a fresh process with that cache warm (torch's defaults);
2. the same with the ``while_loop`` higher-order op marked cacheable
   (``torch._inductor.config.unsafe_marked_cacheable_functions``, a dict name -> cache-key
   string), so that the FX graph cache and the AOTAutograd cache may take the loop graph;
3. ``torch.compiler.save_cache_artifacts()`` after a compile, written to a file, and
   ``load_cache_artifacts`` in a fresh process with an EMPTY cache folder, unmarked and marked;
4. a. ``torch.export.export`` of the engine's loop function (and of one step), strict and not,
   for AOTInductor; a failure is recorded with its error (and with the metric's and boundary's
   autograd.Functions swapped for plain autograd in that child, to see the next blocker);
   b. AOTInductor by another route: the inference graph AOT autograd hands inductor under
   ``torch.compile`` (captured by a backend: the while_loop with the gradient already traced
   into aten ops, no autograd left) exported and packaged (``aoti_compile_and_package``), then
   loaded in a fresh process by ``torch._inductor.aoti_load_package`` and by torch's C++
   loader (``torch._C._aoti.AOTIModelPackageLoader``, which imports no inductor), through
   ``CompiledStep.advance`` (its scoped dynamo config imports ``torch._dynamo``) and called
   directly; the package's inputs are found again from dynamo's input sources, saved beside it;
5. a smaller graph: one step per compiled call, looped in Python
   (``CompileOptions(loop=False)``), cold and warm, with torch's defaults and with 2's marks;
   with ``--chunk10`` also 10 unrolled steps per call (``chunk=10``);
6. dynamo's ahead-of-time compile (``torch.compile(...).aot_compile`` with 2b's marks and the
   portable guards only, saved with ``save_compiled_function`` and loaded by
   ``torch.compiler.load_compiled_function`` in a fresh process, with an empty cache folder and
   with the build's): it skips dynamo's trace as well.

Every result of a loaded graph is compared bitwise with the fresh compile of the same graph (the
final state's leaves after 300 iterations). The cache counters (FX graph cache and AOTAutograd
cache hits / misses / bypasses, from ``torch._dynamo.utils.counters``) and the bypass reasons
torch logs are reported.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import torch
from _bench import REPO, Report, Table, configure_torch, parse_args

configure_torch()

import ergosense.core.artifacts as artifacts  # noqa: E402
import ergosense.core.compiled as cc  # noqa: E402
from ergosense import SolverSettings  # noqa: E402

_IMPORTED = time.time()  # the child's imports are done (torch, ergosense)

S = 25
ITERATIONS = 300
HOP = "torch.ops.higher_order.while_loop"  # f"{op.__module__}.{op.__name__}" of while_loop
warnings.filterwarnings("ignore", category=DeprecationWarning)
warnings.filterwarnings("ignore", message="Dynamo detected a call to a `functools.lru_cache`")


# ================================================================================ the child
class _Reasons(logging.Handler):
    """Collects the cache bypass / save-failure messages torch logs at INFO / WARNING."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.seen: list[str] = []

    def emit(self, record):
        text = record.getMessage()
        if ("Bypass" in text or "unable" in text.lower()) and text not in self.seen:
            self.seen.append(text[:300])


def _listen() -> _Reasons:
    handler = _Reasons()
    for name in ("torch._inductor.codecache", "torch._functorch._aot_autograd.autograd_cache"):
        lg = logging.getLogger(name)
        lg.setLevel(logging.INFO)
        lg.addHandler(handler)
        lg.propagate = False
    return handler


def _counters() -> dict:
    from torch._dynamo.utils import counters

    out = {}
    for group, prefix, short in (("inductor", "fxgraph_cache_", "fx"),
                                 ("aot_autograd", "autograd_cache_", "aot")):
        for what in ("hit", "miss", "bypass"):
            n = int(counters[group].get(prefix + what, 0))
            if n:
                out[f"{short} {what}"] = n
    return out


def _mark(level: str) -> None:
    """``hop``: the while_loop op marked cacheable; ``all``: also torch's switch that lets the
    AOTAutograd cache take graphs holding custom autograd.Functions (the metric's, the
    boundary's: ``autograd_function_apply``)."""
    import torch._functorch.config as fc
    import torch._inductor.config as ic

    assert isinstance(ic.unsafe_marked_cacheable_functions, dict)
    ic.unsafe_marked_cacheable_functions = {HOP: f"torch {torch.__version__}"}
    if level == "all":
        fc.autograd_cache_allow_custom_autograd_functions = True


def _problem():
    from compile_step import problem_of

    return problem_of(S)


def _step(kind: str, options: cc.CompileOptions):
    from compile_step import compiled_step

    return compiled_step(_problem(), SolverSettings(), kind, options)


def _save_leaves(state, path: str) -> None:
    from torch.utils import _pytree as pytree

    torch.save([t.clone() for t in pytree.tree_leaves(state)], path)


def _since(spawn: float) -> float:
    return time.time() - spawn


def _ramp(step) -> torch.Tensor:
    """The decision-entropy ramp's length of ``step``, the loop function's last input."""
    return torch.tensor(int(step.objective.ramp_steps), dtype=torch.long)


def _loop_function(step, state):
    """The engine's loop function of ``step`` (``(leaves, data, limit, ramp_steps, bias) ->
    leaves``)."""
    from torch.utils import _pytree as pytree

    _, spec = pytree.tree_flatten(state)
    return cc.loop_fn(step.objective, step.config, spec)


def _aot_compile(fn, args: tuple, out: dict):
    """``fn.aot_compile`` of ``args``, tried again after a ``TensorifyScalarRestartAnalysis``:
    torch.compile restarts dynamo itself when its float-to-tensor pass asks to specialise a
    float (here ``adam_steps.item()`` inside torch's Adam), ``aot_compile`` raises instead; the
    specialisation it recorded holds for the next try."""
    from torch._dynamo.exc import TensorifyScalarRestartAnalysis

    out["aot_compile_restarts"] = 0
    while True:
        try:
            with cc._recompile_limit():
                return fn.aot_compile((args, {}))
        except TensorifyScalarRestartAnalysis:
            out["aot_compile_restarts"] += 1
            if out["aot_compile_restarts"] > 3:
                raise


def _capture_aot_graph(fn, args: tuple) -> tuple:
    """``(graph, input sources)`` of ``torch.compile(fn)`` (:func:`ergosense.core.artifacts.
    capture`), with the driver's recompile limit."""
    with cc._recompile_limit():
        return artifacts.capture(fn, args)


def _inputs_of(sources: list[str], leaves, data, limit, ramp_steps, bias) -> list:
    """The captured graph's inputs from its dynamo sources (names of ``leaves``, ``data``,
    ``limit``, ``ramp_steps``, ``bias``, the loop function's arguments;
    :func:`ergosense.core.artifacts.resolve`)."""
    scope = {"leaves": leaves, "data": data, "limit": limit, "ramp_steps": ramp_steps,
             "bias": bias}
    return [artifacts.resolve(name, scope) for name in sources]


def _dynamic_batch_export(graph, inputs: list, rows: int) -> str:
    """Whether the captured graph exports with a symbolic batch dimension."""
    batch = torch.export.Dim("batch", min=2)
    shapes = [{0: batch} if t.dim() and t.shape[0] == rows else None for t in inputs]
    try:
        torch.export.export(graph, tuple(inputs), dynamic_shapes=tuple(shapes), strict=False)
        return "exports"
    except Exception as e:  # noqa: BLE001 - a failure is a result
        return _first_lines(e, 2)


def _aoti(job: dict, step, state0, out: dict):
    """The loop function of ``step`` as AOTInductor's package (``job['aoti']``: ``build`` it
    from the captured AOT graph; ``load_py``: ``torch._inductor.aoti_load_package``;
    ``load_cpp``: torch's C++ package loader, no inductor import), as ``(leaves, data, limit)
    -> leaves`` for :class:`CompiledStep`."""
    from torch.utils import _pytree as pytree

    leaves, _ = pytree.tree_flatten(state0)
    package, sources_file = job["package"], job["package"] + ".json"
    if job["aoti"] == "build":
        t0 = time.time()
        graph, sources = _capture_aot_graph(_loop_function(step, state0),
                                            (leaves, step.data, torch.tensor(0), _ramp(step),
                                             step.bias))
        out["capture_s"] = time.time() - t0
        inputs = _inputs_of(sources, leaves, step.data, torch.tensor(0), _ramp(step), step.bias)
        t0 = time.time()
        program = torch.export.export(graph, tuple(inputs), strict=False)
        out["export_s"] = time.time() - t0
        t0 = time.time()
        torch._inductor.aoti_compile_and_package(program, package_path=package)
        out["aoti_compile_s"] = time.time() - t0
        out["package_bytes"] = os.path.getsize(package)
        Path(sources_file).write_text(json.dumps(sources))
        out["dynamic_batch"] = _dynamic_batch_export(graph, inputs, step.rows)
    sources = json.loads(Path(sources_file).read_text())
    t0 = time.time()
    if job["aoti"] == "load_py":
        runner = torch._inductor.aoti_load_package(package)
    else:
        loader = torch._C._aoti.AOTIModelPackageLoader(package, "model", False, 1, -1)

        def runner(*inputs):
            return loader.run(list(inputs))
    out["load_s"] = time.time() - t0

    def fn(leaves, data, limit, ramp_steps, bias):
        return list(runner(*_inputs_of(sources, leaves, data, limit, ramp_steps, bias)))

    return fn


def _direct(step):
    """``advance(state, upto)`` of a loop ``step`` without :meth:`CompiledStep.advance`'s scoped
    dynamo config (entering it imports ``torch._dynamo``)."""
    from torch.utils import _pytree as pytree

    def advance(state, upto: int):
        leaves, spec = pytree.tree_flatten(state)
        limit = torch.tensor(int(upto), dtype=torch.long)
        return pytree.tree_unflatten(
            list(step._fn(leaves, step.data, limit, _ramp(step), step.bias)), spec)

    return advance


def child(job: dict) -> dict:
    """One measurement in this (fresh) process; ``job`` from :func:`jobs`."""
    spawn = float(os.environ["CACHE_BENCH_SPAWN"])
    out = {"import_s": _IMPORTED - spawn}
    reasons = _listen()
    t0 = time.time()
    if job.get("aoti") != "load_cpp":
        import torch._functorch.config  # noqa: F401 - inductor's import, timed apart
        import torch._inductor.config  # noqa: F401

    out["inductor_import_s"] = time.time() - t0
    t0 = time.time()
    if job.get("mark"):
        _mark(job["mark"])
    if job.get("load_artifacts"):
        info = torch.compiler.load_cache_artifacts(Path(job["load_artifacts"]).read_bytes())
        out["artifacts_loaded"] = _artifact_summary(info)
    out["prepare_s"] = time.time() - t0
    t0 = time.time()
    options = cc.CompileOptions(loop=job.get("loop", True), chunk=job.get("chunk", 1))
    step, state0 = _step(job["kind"], options)
    out["setup_s"] = time.time() - t0
    t0 = time.time()
    if job.get("precompile") == "save":
        from torch.utils import _pytree as pytree

        leaves, _ = pytree.tree_flatten(state0)
        # the portable guards only (tensor metadata, global state): dynamo's guards on the
        # closure (the objective, the step's configuration) cannot be serialised; the file's
        # key has to stand for them (the engine's own graph key: spec, rules, shapes)
        fn = torch.compile(_loop_function(step, state0), fullgraph=True, dynamic=False,
                           options={**(cc._inductor_options(options, job["kind"]) or {}),
                                    "guard_filter_fn": torch.compiler.keep_portable_guards_unsafe})
        limit = torch.tensor(0, dtype=torch.long)
        compiled = _aot_compile(fn, (leaves, step.data, limit, _ramp(step), step.bias), out)
        out["aot_compile_s"] = time.time() - t0
        t1 = time.time()
        compiled.save_compiled_function(job["package"])
        out["save_s"] = time.time() - t1
        out["package_bytes"] = os.path.getsize(job["package"])
        step._fn = compiled
    elif job.get("precompile") == "load":
        with open(job["package"], "rb") as f:
            step._fn = torch.compiler.load_compiled_function(f)
        out["load_s"] = time.time() - t0
    elif job.get("aoti"):
        step._fn = _aoti(job, step, state0, out)
    advance = _direct(step) if job.get("direct") else step.advance
    advance(state0, 0)  # compiles, loads from the caches, or (a package) first call
    out["compile_s"] = time.time() - t0
    t0 = time.time()
    state = advance(state0, ITERATIONS)
    out["run_s"] = time.time() - t0
    out["first_result_s"] = _since(spawn)
    out["iterations"] = int(state.iteration)
    t0 = time.time()
    advance(state0, ITERATIONS)
    out["steady_s"] = time.time() - t0
    _save_leaves(state, job["result"])
    if job.get("save_artifacts"):
        saved = torch.compiler.save_cache_artifacts()
        if saved is None:
            out["artifacts_saved"] = "nothing (save_cache_artifacts() returned None)"
        else:
            data, info = saved
            Path(job["save_artifacts"]).write_bytes(data)
            out["artifacts_saved"] = f"{len(data):,} bytes; {_artifact_summary(info)}"
    out["counters"] = _counters() if "torch._dynamo.utils" in sys.modules else {}
    out["inductor_imported"] = "torch._inductor.lowering" in sys.modules
    out["dynamo_imported"] = "torch._dynamo.convert_frame" in sys.modules
    out["reasons"] = reasons.seen
    return out


def _artifact_summary(info) -> str:
    if info is None:
        return "none"
    parts = []
    for name in ("inductor_artifacts", "autotune_artifacts", "aot_autograd_artifacts",
                 "pgo_artifacts", "precompile_artifacts"):
        items = getattr(info, name, None)
        if items:
            parts.append(f"{name.replace('_artifacts', '')} {len(items)}")
    return ", ".join(parts) or "empty"


# --------------------------------------------------------------------- export (candidate 4)
def _first_lines(e: BaseException, n: int = 3, width: int = 400) -> str:
    lines = [" ".join(line.split()) for line in str(e).splitlines() if line.strip()]
    return f"{type(e).__name__}: " + " / ".join(lines[:n])[:width]


class _Flat(torch.nn.Module):
    """``fn(leaves, data, limit, ramp_steps, bias)`` of flat tensor arguments (what export and
    AOTInductor take): the state leaves, the ObjectiveData tensors, the limit, the ramp, Adam's
    bias-correction table."""

    def __init__(self, fn, n_leaves: int, data_spec):
        super().__init__()
        self.fn, self.n, self.data_spec = fn, n_leaves, data_spec

    def forward(self, *flat):
        from torch.utils import _pytree as pytree

        data = pytree.tree_unflatten(list(flat[self.n:-3]), self.data_spec)
        return tuple(self.fn(list(flat[:self.n]), data, flat[-3], flat[-2], flat[-1]))


def _plain_autograd():
    """Swap the metric's and the boundary's ``setup_context`` autograd.Functions for their
    forward formulas under plain autograd (a patch of this process only; another graph)."""
    import ergosense.core.boundary as bnd
    import ergosense.core.metric as met

    class Metric:
        @staticmethod
        def apply(x1, x2, w, xi, weights_k, pool, past_raw, past_totals, *tables):
            return (met._metric_forward(x1, x2, w, xi, weights_k, pool, past_raw, past_totals,
                                        tables)[0],)

    class Boundary:
        @staticmethod
        def apply(positions, upper, agent_mask):
            return bnd._penalty(positions, upper, bnd._scale(agent_mask, positions))

    met._TraceablePooledMetric = Metric
    bnd._TraceableBoundaryPenalty = Boundary


def _is_compiling_probe() -> dict:
    """What ``torch.compiler.is_compiling()`` returns under export, at top level and inside a
    ``while_loop`` body (baked into the exported graph as +1 / -1)."""
    from torch._higher_order_ops.while_loop import while_loop

    class Top(torch.nn.Module):
        def forward(self, x):
            return x + (1.0 if torch.compiler.is_compiling() else -1.0)

    class Loop(torch.nn.Module):
        def forward(self, i, x):
            def cond(i, x):
                return i < 1

            def body(i, x):
                return i + 1, x + (1.0 if torch.compiler.is_compiling() else -1.0)

            return while_loop(cond, body, (i, x))

    out = {}
    x = torch.zeros(())
    for strict in (False, True):
        for name, mod, args in (("top level", Top(), (x,)),
                                ("while_loop body", Loop(), (torch.tensor(0), x))):
            try:
                ep = torch.export.export(mod, args, strict=strict)
                value = float(ep.module()(*args)[-1] if name != "top level"
                              else ep.module()(*args))
                out[f"strict={strict}, {name}"] = value > 0
            except Exception as e:  # noqa: BLE001 - a failure is a result
                out[f"strict={strict}, {name}"] = _first_lines(e, 1)
    return out


def child_export(job: dict) -> dict:
    """torch.export of the loop function and of one step (``job['kind']``); on success,
    AOTInductor's package, its load and run in this process."""
    from torch.utils import _pytree as pytree

    out = {"is_compiling": _is_compiling_probe(), "attempts": []}
    if job.get("plain_autograd"):
        _plain_autograd()
    step, state0 = _step(job["kind"], cc.CompileOptions())
    leaves, spec = pytree.tree_flatten(state0)
    dleaves, dspec = pytree.tree_flatten(step.data)
    graphs = [("while_loop of the step", cc.loop_fn(step.objective, step.config, spec))]
    if not job.get("plain_autograd"):
        graphs.append(("one step", cc.chunk_fn(step.objective, step.config, spec, 1)))
    args = (*leaves, *dleaves, torch.tensor(ITERATIONS, dtype=torch.long), _ramp(step),
            step.bias)
    for name, fn in graphs:
        for strict in (False, True):
            row = {"graph": name, "strict": strict}
            t0 = time.time()
            try:
                ep = torch.export.export(_Flat(fn, len(leaves), dspec), args, strict=strict)
                row["export"] = f"ok ({time.time() - t0:.1f} s)"
            except Exception as e:  # noqa: BLE001 - a failure is a result
                row["export"] = f"failed after {time.time() - t0:.1f} s: {_first_lines(e)}"
                out["attempts"].append(row)
                continue
            t0 = time.time()
            try:
                path = torch._inductor.aoti_compile_and_package(
                    ep, package_path=str(Path(job["package"]).with_suffix(f".{strict}.pt2")))
                row["aoti"] = (f"ok ({time.time() - t0:.1f} s, "
                               f"{os.path.getsize(path):,} bytes)")
            except Exception as e:  # noqa: BLE001
                row["aoti"] = f"failed after {time.time() - t0:.1f} s: {_first_lines(e)}"
            out["attempts"].append(row)
            break  # one successful export per graph is enough
    return out


# =============================================================================== the parent
def jobs(kind: str, root: Path, quick: bool, chunk10: bool) -> list[tuple[str, dict]]:
    """``(label, job)`` in running order (a warm job reads what an earlier one left)."""
    c = {name: str(root / f"cache-{kind}-{name}") for name in
         ("base", "hop", "all", "art", "art-all", "pc", "pc-load", "aoti", "aoti-py",
          "aoti-cpp", "c1", "c10")}
    f = {name: str(root / f"{kind}-{name}") for name in ("art", "art-all", "pc", "aoti.pt2")}

    def job(cache, **kw):
        return {"kind": kind, "cache": cache, **kw}

    out = [
        ("1. cold compile (empty cache)", job(c["base"], save_artifacts=f["art"])),
        ("1. warm cache (torch defaults)", job(c["base"])),
        ("2a. cold, while_loop marked", job(c["hop"], mark="hop")),
        ("2a. warm, while_loop marked", job(c["hop"], mark="hop")),
        ("2b. cold, marked + custom autograd.Functions allowed",
         job(c["all"], mark="all", save_artifacts=f["art-all"])),
        ("2b. warm, marked + custom autograd.Functions allowed", job(c["all"], mark="all")),
        ("3. artifacts of 1 into an empty cache", job(c["art"], load_artifacts=f["art"])),
        ("3. artifacts of 2b into an empty cache", job(c["art-all"], mark="all",
                                                       load_artifacts=f["art-all"])),
        ("6. aot_compile + save_compiled_function (2b's marks, empty cache)",
         job(c["pc"], mark="all", precompile="save", package=f["pc"])),
        ("6. load_compiled_function, empty cache", job(c["pc-load"], mark="all",
                                                       precompile="load", package=f["pc"])),
        ("6. load_compiled_function, the build's cache", job(c["pc"], mark="all",
                                                             precompile="load", package=f["pc"])),
        ("4b. AOT graph exported, AOTInductor package: build (empty cache)",
         job(c["aoti"], aoti="build", package=f["aoti.pt2"])),
        ("4b. aoti_load_package (empty cache)", job(c["aoti-py"], aoti="load_py",
                                                    package=f["aoti.pt2"])),
        ("4b. C++ AOTIModelPackageLoader, through CompiledStep.advance (empty cache)",
         job(c["aoti-cpp"], aoti="load_cpp", package=f["aoti.pt2"])),
        ("4b. C++ AOTIModelPackageLoader, called directly (empty cache)",
         job(c["aoti-cpp"], aoti="load_cpp", direct=True, package=f["aoti.pt2"])),
        ("5. loop=False, chunk=1: cold", job(c["c1"], loop=False)),
        ("5. loop=False, chunk=1: warm", job(c["c1"], loop=False)),
    ]
    if chunk10:
        out += [("5. loop=False, chunk=10: cold", job(c["c10"], loop=False, chunk=10)),
                ("5. loop=False, chunk=10: warm", job(c["c10"], loop=False, chunk=10))]
    if quick or kind != "mosse":  # the plain kind: the main candidates only
        keep = ("1. ", "2b. ", "6. aot", "6. load_compiled_function, the", "4b. AOT",
                "4b. C++") + (() if quick else ("5. ",))
        out = [(label, j) for label, j in out if label.startswith(keep)]
    return out


def spawn(job: dict, mode: str = "--child") -> tuple[dict, float]:
    env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=job.get("cache", ""),
               TORCHINDUCTOR_COMPILE_THREADS="1", OMP_NUM_THREADS="1",
               CACHE_BENCH_SPAWN=repr(time.time()))
    if not job.get("cache"):
        env.pop("TORCHINDUCTOR_CACHE_DIR")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, __file__, mode, json.dumps(job)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode or not lines:
        tail = [line for line in proc.stderr.splitlines() if line.strip()][-6:]
        return {"error": " / ".join(tail)[-900:]}, wall
    return json.loads(lines[-1]), wall


def compare(a: str, b: str) -> str:
    x, y = torch.load(a), torch.load(b)
    if len(x) != len(y):
        return "different leaves"
    if all(torch.equal(p, q) for p, q in zip(x, y, strict=True)):
        return "bitwise equal"
    worst = max(float((p.double() - q.double()).abs().max()) for p, q in zip(x, y, strict=True)
                if p.is_floating_point())
    return f"differs (max abs {worst:.1e})"


def main() -> None:
    for mode, fn in (("--child", child), ("--child-export", child_export)):
        if mode in sys.argv:
            print(json.dumps(fn(json.loads(sys.argv[sys.argv.index(mode) + 1]))))
            return
    chunk10 = "--chunk10" in sys.argv
    sys.argv = [a for a in sys.argv if a != "--chunk10"]
    args = parse_args(__doc__.splitlines()[0])
    kinds = ("plain",) if args.quick else ("mosse", "plain")
    report = Report(
        "ergosense compiled solve across processes" + (" (--quick)" if args.quick else ""),
        [f"workload: W1 at batch {S} (64x64 synthetic maps, N=3, one agent with all three "
         f"sensors, T=100, K=10, float32, budget 0.25), a {ITERATIONS}-iteration solve through "
         "CompiledStep (default CompileOptions: static shapes, cpp_wrapper, one while_loop)",
         "each row one fresh process, wall clock from spawn to the first result; its own "
         "TORCHINDUCTOR_CACHE_DIR; TORCHINDUCTOR_COMPILE_THREADS=1 (compiles in-process); one "
         "torch thread; one process at a time",
         "the parent only spawns the children: its process CPU in the footer is ~0 by design"])
    with tempfile.TemporaryDirectory(prefix="ergosense-cache-bench-") as tmp:
        root = Path(tmp)
        for kind in kinds:
            table = Table(f"{'MO-SS-E' if kind == 'mosse' else 'plain'} step, batch {S}: "
                          "fresh processes",
                          ["candidate", "to first result s", "import s", "inductor import s",
                           "setup s", "compile / load s", f"{ITERATIONS} its s",
                           "steady ms/it", "process s", "result", "caches"])
            fresh: dict[tuple, str] = {}
            details = []
            for label, job in jobs(kind, root, args.quick, chunk10):
                job["result"] = str(root / f"{kind}-{len(details)}.pt")
                loads = job.get("precompile") == "load" or job.get("aoti", "").startswith("load")
                needs = job.get("load_artifacts") or (loads and job["package"])
                if needs and not Path(needs).exists():
                    table.add(label, "not run", *["-"] * 7,
                              "nothing to load (the build saved no file)", "-")
                    continue
                r, wall = spawn(job)
                details.append((label, r))
                if "error" in r:
                    table.add(label, "failed", *["-"] * 6, f"{wall:.1f}", "-",
                              r["error"][:300])
                    continue
                graph = (job.get("loop", True), job.get("chunk", 1))
                ref = fresh.setdefault(graph, job["result"])
                if ref == job["result"]:
                    agree = "fresh compile"
                    if graph != (True, 1) and (True, 1) in fresh:
                        agree += f"; vs while_loop: {compare(fresh[True, 1], ref)}"
                else:
                    agree = compare(ref, job["result"])
                caches = ", ".join(f"{k} {v}" for k, v in r["counters"].items()) or "-"
                table.add(label, f"{r['first_result_s']:.2f}", f"{r['import_s']:.2f}",
                          f"{r['inductor_import_s']:.2f}", f"{r['setup_s']:.2f}",
                          f"{r['compile_s'] + r['prepare_s']:.2f}", f"{r['run_s']:.2f}",
                          f"{1e3 * r['steady_s'] / ITERATIONS:.2f}", f"{wall:.1f}", agree,
                          caches)
                print(f"  {label}: {json.dumps(r)}", flush=True)
            table.notes += [
                "to first result: spawn to the end of the first 300-iteration solve; import: "
                "python start, torch, ergosense; inductor import: torch._inductor.config (and "
                "what it pulls in); compile / load: advance(state, 0) (dynamo trace, AOT "
                "autograd, inductor or its caches, the cpp_wrapper module's build or load; for "
                "6, the aot_compile or load_compiled_function before it), plus "
                "load_cache_artifacts where used; steady: a second 300-iteration solve in the "
                "same process; process s: the whole child as the parent saw it, exit included",
                "result: the state after 300 iterations (every leaf) against the first fresh "
                "compile of the same graph (loop, chunk) in this table; caches: counters of "
                "the FX graph cache (fx) and the AOTAutograd cache (aot); marks: 2a sets "
                f"torch._inductor.config.unsafe_marked_cacheable_functions = {{'{HOP}': "
                "'torch <version>'}} (a dict: name -> cache-key string), 2b also "
                "torch._functorch.config.autograd_cache_allow_custom_autograd_functions"]
            for label, r in details:
                for key in ("artifacts_saved", "artifacts_loaded"):
                    if key in r:
                        table.notes.append(f"{label}: {key.replace('_', ' ')}: {r[key]}")
                if r.get("aot_compile_s") is not None:
                    table.notes.append(f"{label}: package {r['package_bytes']:,} bytes "
                                       f"(aot_compile {r['aot_compile_s']:.1f} s with "
                                       f"{r['aot_compile_restarts']} restart(s), save "
                                       f"{r['save_s']:.2f} s)")
                if r.get("aoti_compile_s") is not None:
                    table.notes.append(
                        f"{label}: capture (dynamo + AOT autograd, the graph run once "
                        f"uncompiled) {r['capture_s']:.1f} s, torch.export of the captured "
                        f"graph {r['export_s']:.1f} s, aoti_compile_and_package "
                        f"{r['aoti_compile_s']:.1f} s, package {r['package_bytes']:,} bytes; "
                        f"the same export with a symbolic batch (torch.export.Dim): "
                        f"{r['dynamic_batch']}")
                if "load_s" in r and r.get("aoti_compile_s") is None:
                    what = ("load_compiled_function" if "aoti" not in label.lower()
                            else "the package load")
                    table.notes.append(
                        f"{label}: {what} {r['load_s']:.3f} s, its first call (advance(state, "
                        f"0)) {r['compile_s'] - r['load_s']:.3f} s; imported by the end: "
                        f"inductor's lowering {'yes' if r['inductor_imported'] else 'no'}, "
                        f"dynamo {'yes' if r['dynamo_imported'] else 'no'}")
                for reason in r.get("reasons", [])[:3]:
                    table.notes.append(f"{label}: torch logged: " + " ".join(reason.split()))
            report.add(table)

        exp = Table("4a. torch.export of the engine's loop function (and of one step)",
                    ["kind", "graph", "export strict", "export", "AOTInductor package"])
        probe = None
        variants = [(k, {}) for k in kinds] + [(kinds[0], {"plain_autograd": True})]
        for kind, extra in variants:
            r, _ = spawn({"kind": kind, "package": str(root / f"{kind}-export"), **extra},
                         "--child-export")
            if "error" in r:
                exp.add(kind, "-", "-", f"child failed: {r['error'][:400]}", "-")
                continue
            probe = probe or r["is_compiling"]
            for a in r["attempts"]:
                graph = a["graph"] + (" (metric and boundary autograd.Functions swapped for "
                                      "plain autograd)" if extra else "")
                exp.add(kind, graph, a["strict"], a["export"], a.get("aoti", "-"))
        exp.notes += [
            "export arguments: the flattened StepState leaves, the ObjectiveData tensors, the "
            "limit (one flat tuple); the swapped row patches this child only, to see what "
            "blocks export once the autograd.Functions are gone"]
        if probe:
            exp.notes.append("torch.compiler.is_compiling() under export: " + "; ".join(
                f"{k}: {v}" for k, v in probe.items()))
        report.add(exp)
    report.finish()
    report.write(args.out)


if __name__ == "__main__":
    main()
