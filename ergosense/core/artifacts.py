"""Compiled solves kept on disk: the compiled step built once per machine, loaded by any process.

A ``torch.compile`` of the step's loop (:mod:`ergosense.core.compiled`) costs tens of seconds in
every process, and torch's own caches do not skip most of it (``benchmarks/README.md``,
persisting compiled solves). This module keeps the compiled loop as an AOTInductor package
instead:

1. **build** (once per key): the graph AOT autograd hands inductor when compiling the loop (the
   ``while_loop`` with the step's gradient already traced into aten operations) is exported
   (``torch.export``, non-strict) and compiled into a package
   (``torch._inductor.aoti_compile_and_package``); beside it, the dynamo source of each graph
   input (``L['leaves'][3]``, ``L['data'].xi``...), which maps the loop's arguments to the
   package's inputs. The same numbers as the ``torch.compile``\\ d loop.
2. **load** (every later process): torch's C++ package loader
   (``torch._C._aoti.AOTIModelPackageLoader``), which imports neither dynamo nor inductor:
   milliseconds.

Symbolic sizes (``dims`` of :func:`build`): the batch and agent axes of the inputs marked
dynamic before the capture (``torch._dynamo.mark_dynamic``), the captured graph's size arguments
replaced by ``aten.sym_size`` of the tensors they measure (:func:`_sizes_from_tensors`), and the
graph exported with one ``torch.export.Dim`` per axis name: one package then serves every size
of those axes (one step per call: torch 2.13 cannot lower a ``while_loop`` with dynamic shapes;
:mod:`ergosense.core.symbolic`). A package reads its inputs in the memory layout it was built for
and checks no strides, so each input is given that layout (:func:`_as_laid_out`).

Where: :func:`cache_root` (``$ERGOSENSE_CACHE_DIR``, else ``$XDG_CACHE_HOME/ergosense``, else
``~/.cache/ergosense``), ``compiled/<key>.pt2`` and ``<key>.json``. The key hashes everything
the package depends on (:func:`artifact_key`): this package's source code, torch's version, the
device and the CPU's vector instruction set, and the step's graph key (objective spec, dynamics,
learning rates and stopping rules, compile options, every input's shape and dtype).

Safety: files are written to a temporary name and renamed into place (a reader never sees half
a file; the sources file first, the package last, so a package implies its sources); a build
holds an exclusive ``flock`` on ``<key>.lock``, so concurrent processes build a key once and the
others wait and load it (on file systems without ``flock`` the rename still keeps every reader
safe; two builders then both build); a package that fails to load is deleted and rebuilt once.

The exported graph is reached through torch internals (``aot_module_simplified``'s compiler
hook): :func:`persistable` names what is supported, anything else compiles as before.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import re
import time
import warnings
from pathlib import Path

import torch

PACKAGE_SUFFIX, SOURCES_SUFFIX = ".pt2", ".json"
_SOURCE = re.compile(r"L\['(\w+)'\]((?:\[\d+\]|\.\w+)*)$")
_PART = re.compile(r"\[(\d+)\]|\.(\w+)")
log = logging.getLogger(__name__)


def cache_root() -> Path:
    """``$ERGOSENSE_CACHE_DIR``, else ``$XDG_CACHE_HOME/ergosense``, else
    ``~/.cache/ergosense``."""
    if os.environ.get("ERGOSENSE_CACHE_DIR"):
        return Path(os.environ["ERGOSENSE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ergosense"


def compiled_dir() -> Path:
    """Where the packages live: ``cache_root() / "compiled"``."""
    return cache_root() / "compiled"


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """A hash of this package's Python sources (every ``ergosense/**/*.py``): any change to
    the engine's code makes every key new."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def machine() -> dict:
    """What a package is built for besides the graph: torch's version and the CPU's vector
    instruction set (a package compiled for AVX-512 does not run on an AVX2 machine)."""
    return {"torch": torch.__version__,
            "cpu_capability": torch.backends.cpu.get_cpu_capability()}


def artifact_key(graph: dict) -> str:
    """The key of a package: a hash of ``graph`` (a JSON-able description of what the compiled
    loop bakes in), :func:`source_hash` and :func:`machine`."""
    text = json.dumps({"graph": graph, "code": source_hash(), "machine": machine()},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def persistable(dynamics, device: torch.device) -> str | None:
    """Why a loop with ``dynamics`` on ``device`` cannot be persisted (``None``: it can): the
    key must name the dynamics by code this package holds, and packages are built for the CPU
    here."""
    if device.type != "cpu":
        return f"packages are built for the CPU only, not {device.type}"
    if not type(dynamics).__module__.startswith("ergosense."):
        return (f"dynamics {type(dynamics).__qualname__} is defined outside ergosense (its "
                "code is not part of the key)")
    return None


def resolve(source: str, scope: dict):
    """The object a dynamo ``source`` names in ``scope`` (``L['data'].tables[2]`` ->
    ``scope['data'].tables[2]``)."""
    return _follow(scope, _parsed(source))


def _parsed(source: str) -> tuple:
    """``source`` as the path :func:`_follow` walks: ``("data", "tables", 2)``."""
    m = _SOURCE.match(source)
    if m is None:
        raise ValueError(f"unexpected graph input source {source!r}")
    return (m.group(1), *(int(index) if index else attr
                          for index, attr in _PART.findall(m.group(2))))


def _follow(scope: dict, path: tuple):
    obj = scope[path[0]]
    for part in path[1:]:
        obj = obj[part] if isinstance(part, int) else getattr(obj, part)
    return obj


def capture(fn, args: tuple, marks: tuple = ()) -> tuple:
    """``(graph, sources)``: the graph AOT autograd hands inductor for ``torch.compile(fn)``
    on ``args`` and dynamo's source of each of its inputs (see the module docstring).

    ``marks``: ``(tensor, dims)`` pairs, dimensions of input tensors made symbolic
    (``torch._dynamo.mark_dynamic``); the graph then also takes their sizes as arguments, which
    are replaced by ``aten.sym_size`` of the tensors they measure (:func:`_sizes_from_tensors`),
    so that every input of the returned graph is a tensor."""
    import torch._dynamo
    from torch._functorch.aot_autograd import aot_module_simplified

    for tensor, dims in marks:
        torch._dynamo.mark_dynamic(tensor, list(dims))
    got = {}

    def backend(gm, example_inputs):
        got["sources"] = [n.meta["grapharg"].source.name for n in gm.graph.nodes
                          if n.op == "placeholder"]

        def keep(graph, inputs):
            got["graph"] = graph
            return graph

        return aot_module_simplified(gm, example_inputs, fw_compiler=keep)

    torch.compile(fn, backend=backend, fullgraph=True, dynamic=None if marks else False)(*args)
    if marks:
        return _sizes_from_tensors(got["graph"], got["sources"])
    return got["graph"], got["sources"]


_SIZE_SOURCE = re.compile(r"(.*)\.size\(\)\[(\d+)\]$")


def _sizes_from_tensors(graph, sources: list) -> tuple:
    """``graph`` with each size argument (source ``<tensor>.size()[d]``) replaced by
    ``aten.sym_size(<tensor>, d)`` of its tensor argument, and the remaining sources."""
    placeholders = [n for n in graph.graph.nodes if n.op == "placeholder"]
    by_source = dict(zip(sources, placeholders, strict=True))
    kept = []
    for source, node in zip(sources, placeholders, strict=True):
        m = _SIZE_SOURCE.match(source)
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
    return graph, kept


class _Exported(torch.nn.Module):
    """A captured graph as a module of tensor arguments (what ``torch.export`` takes)."""

    def __init__(self, graph):
        super().__init__()
        self.graph_module = graph

    def forward(self, *tensors):
        return self.graph_module(*tensors)


def _write_atomic(path: Path, write) -> None:
    """``write(tmp_path)`` then rename ``tmp_path`` to ``path`` (same folder: atomic)."""
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")  # the same suffix (.pt2 / .json)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive ``flock`` on ``path`` (created), where the file system has one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        try:
            import fcntl

            fcntl.flock(f, fcntl.LOCK_EX)
        except (ImportError, OSError):  # no flock here: the atomic renames still hold
            pass
        yield


def build(fn, args: tuple, scope: dict, package: Path, inductor: dict | None = None,
          dims: dict | None = None) -> dict:
    """Build the package of ``fn`` on ``args`` at ``package`` (and its sources file);
    ``scope`` names the arguments for :func:`resolve`; ``inductor``: inductor's settings for the
    build; ``dims``: symbolic dimensions, ``{id(tensor): (tensor, {dim: name})}`` for input
    tensors of ``args`` (the package then serves every size of each named dimension, one
    symbol per name, sizes 2 and up). Returns the build's timings."""
    from torch._inductor import aoti_compile_and_package

    t0 = time.perf_counter()
    marks = tuple((t, tuple(d)) for t, d in (dims or {}).values())
    graph, sources = capture(fn, args, marks)
    # dense in their own layout: the package is built for these strides, and called with them
    inputs = tuple(_as_laid_out(t, _order(t)) for t in (resolve(s, scope) for s in sources))
    t1 = time.perf_counter()
    if dims:
        symbols = {name: torch.export.Dim(name, min=2) for _, d in dims.values()
                   for name in d.values()}
        shapes = tuple({i: symbols[n] for i, n in dims[id(t)][1].items()} if id(t) in dims
                       else None for t in inputs)
        program = torch.export.export(_Exported(graph), inputs, dynamic_shapes=(shapes,),
                                      strict=False)
    else:
        program = torch.export.export(graph, inputs, strict=False)
    t2 = time.perf_counter()
    orders = [_order(t) for t in inputs]
    _write_atomic(package.with_suffix(SOURCES_SUFFIX),
                  lambda p: p.write_text(json.dumps({"sources": sources, "orders": orders})))
    with warnings.catch_warnings():  # torch's own pickling of the program's tree specs
        warnings.filterwarnings("ignore", r".*LeafSpec.* is deprecated", FutureWarning)
        _write_atomic(package, lambda p: aoti_compile_and_package(
            program, package_path=str(p), inductor_configs=inductor or None))
    t3 = time.perf_counter()
    return {"capture_s": t1 - t0, "export_s": t2 - t1, "compile_s": t3 - t2}


def _order(t: torch.Tensor) -> list:
    """The axes of ``t`` from the largest stride to the smallest (its memory layout)."""
    return sorted(range(t.dim()), key=lambda i: (-t.stride(i), i))


def _as_laid_out(t: torch.Tensor, order: list | None) -> torch.Tensor:
    """``t`` stored densely with its axes in ``order`` (``None``: row-major; a copy only where
    its strides differ: a package reads its inputs in the layout it was built for and checks no
    strides)."""
    if order is None or order == sorted(order):  # row-major
        return t if t.is_contiguous() else t.contiguous()
    view = t.permute(order)
    if view.is_contiguous():
        return t
    inverse = sorted(range(len(order)), key=order.__getitem__)
    return view.contiguous().permute(inverse)


class Package:
    """A loaded package: ``package(scope) -> outputs`` runs it on the inputs its sources name
    in ``scope`` (the loop's arguments by name), each in the memory layout it was built for."""

    def __init__(self, path: Path):
        self.path = path
        saved = json.loads(path.with_suffix(SOURCES_SUFFIX).read_text())
        self.sources, self.orders = saved["sources"], saved.get("orders")
        self._paths = [_parsed(s) for s in self.sources]  # parsed once, walked every call
        if self.orders is not None:  # row-major as None: no comparison of orders per call
            self.orders = [None if o == sorted(o) else o for o in self.orders]
        self.loader = torch._C._aoti.AOTIModelPackageLoader(str(path), "model", False, 1, -1)

    def __call__(self, scope: dict) -> list:
        inputs = [_follow(scope, p) for p in self._paths]
        if self.orders is not None:
            inputs = [_as_laid_out(t, o) for t, o in zip(inputs, self.orders, strict=True)]
        return list(self.loader.run(inputs))


def load_or_build(key: str, fn, args: tuple, scope: dict, context=contextlib.nullcontext,
                  inductor: dict | None = None, dims: dict | None = None
                  ) -> tuple[Package, dict]:
    """The package of ``key``: loaded if it exists (a broken one is deleted and rebuilt), else
    built from ``fn`` on ``args`` under the key's lock and inside ``context()`` (another
    process's build is waited for and loaded). Returns ``(package, info)``; ``info["built"]``
    says whether this call built it, with the build's and the load's timings. Loading imports
    neither dynamo nor inductor. ``dims``: symbolic dimensions of the build (:func:`build`)."""
    folder = compiled_dir()
    package = folder / f"{key}{PACKAGE_SUFFIX}"
    info = {"built": False, "path": str(package)}
    if package.exists():
        loaded = _try_load(package, info)
        if loaded is not None:
            return loaded, info
    with _locked(folder / f"{key}.lock"):
        if package.exists():  # built by another process meanwhile (or broken: rebuilt below)
            loaded = _try_load(package, info)
            if loaded is not None:
                return loaded, info
        log.info("building compiled package %s (once per machine, about a minute or two)",
                 package.name)
        with context():
            info.update(build(fn, args, scope, package, inductor, dims), built=True)
        log.info("built %s in %.0f s", package.name,
                 info["capture_s"] + info["export_s"] + info["compile_s"])
    t0 = time.perf_counter()
    loaded = Package(package)
    info["load_s"] = time.perf_counter() - t0
    return loaded, info


def _try_load(package: Path, info: dict) -> Package | None:
    """``Package(package)``, or ``None`` after deleting a package that does not load."""
    t0 = time.perf_counter()
    try:
        loaded = Package(package)
    except Exception as e:  # noqa: BLE001 - a corrupt or stale file is rebuilt
        info["rebuilt_because"] = f"{type(e).__name__}: {str(e)[:200]}"
        for p in (package, package.with_suffix(SOURCES_SUFFIX)):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        return None
    info["load_s"] = time.perf_counter() - t0
    return loaded
