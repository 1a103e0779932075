"""When and how a solve is compiled: ``solver.compile``, the ``auto`` rule, compile options.

Settings of the compiled driver (:mod:`ergosense.core.compiled`), kept apart from it so that
:class:`~ergosense.core.solver.SolverSettings` can check ``solver.compile`` without importing the
driver.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .artifacts import persistable

# ``auto``: compile a solve whose estimated eager time would pay for the compile within it. With
# a compile of ``C`` seconds and a compiled step ``s`` times faster, a solve of ``E`` eager seconds
# gains once ``E > C s / (s - 1)``. The threshold was set when the compiled step was ~1.75x the
# eager one at large batches for plain solves and ~1.25x for MO-SS-E (a cold compile ~15-30 s per
# graph): MO-SS-E broke even near ``30 * 1.25 / 0.25 = 150`` s (plain near 60 s). Since then the
# compiled step got faster (``benchmarks/RESULTS-versus-806d594-2026-12-21.md``, batch 200:
# plain 2.5x eager, MO-SS-E 1.7x; batch 25: 9.6x and 5.6x), which moves the break-even to
# ~50-75 s; the threshold stays at 150 s (conservative: lowering it would change which solves of
# the committed results compile, and so their numbers at float32 rounding).
# Eager cost per iteration = fixed + per agent-step (``benchmarks/engine.py``).
AUTO_COMPILE_SECONDS = 150.0
EAGER_FIXED_SECONDS = 1.2e-3
EAGER_POINT_SECONDS = 0.3e-6
# ``solver.compile``: whether a solve runs through this driver (:func:`wanted`)
COMPILE_MODES = ("auto", "true", "false")
# ``solver.compile_shapes``: the package ``solver.compile_cache`` keeps (:func:`options_for`)
COMPILE_SHAPES = ("any", "each")
# Inductor settings by objective kind, measured side by side (``benchmarks/README.md``, "Two
# compile-only changes"; ``benchmarks/inductor_settings.py``): with
# ``realize_reads_threshold = 1`` inductor stores every intermediate that more than one loop
# reads instead of recomputing it in each reader (MO-SS-E's per-axis cosine tables, otherwise
# recomputed inside the metric's backward loops): MO-SS-E 1.2-1.3x faster at batch 25 and 200,
# no change at batch 1; the plain objective gains nothing and polish is 1.4-1.6x slower with
# it, so they keep inductor's defaults.
KIND_INDUCTOR_CONFIGS = {"mosse": (("realize_reads_threshold", 1),)}


def compile_mode(value) -> str:
    """``value`` as one of :data:`COMPILE_MODES` (``on``/``off``, ``1``/``0`` and booleans are
    accepted); a clear error otherwise."""
    text = str(value).strip().lower()
    text = {"on": "true", "off": "false", "1": "true", "0": "false"}.get(text, text)
    if text not in COMPILE_MODES:
        raise ValueError(f"solver.compile must be one of {list(COMPILE_MODES)}, got {value!r}")
    return text


def compile_shapes(value) -> str:
    """``value`` as one of :data:`COMPILE_SHAPES`; a clear error otherwise."""
    text = str(value).strip().lower()
    if text not in COMPILE_SHAPES:
        raise ValueError(f"solver.compile_shapes must be one of {list(COMPILE_SHAPES)}, "
                         f"got {value!r}")
    return text


@dataclass(frozen=True)
class CompileOptions:
    """How the step is compiled.

    Attributes:
        loop: run all the iterations of a solve in one compiled call, a
            ``torch._higher_order_ops.while_loop`` whose body is one step (default; no
            per-iteration host work; the solve is cut into segments only where callbacks or
            ``log_every`` need per-iteration records).
        chunk: without ``loop``: steps per compiled call (an unrolled loop; the compile grows
            with it). A run of ``n`` iterations makes ``ceil(n / chunk)`` calls; the last call's
            surplus steps are masked out (no recompile).
        mode: ``torch.compile`` mode (``None``: default; ``"max-autotune-no-cudagraphs"``).
        dynamic: ``torch.compile(dynamic=...)``; ``False`` (static shapes, the fastest code);
            ``True`` implies ``loop=False`` (torch 2.13 cannot lower a dynamic ``while_loop``);
            with ``persist``: one package for every batch and team size (one step per call,
            the batch and agent axes symbolic: :mod:`ergosense.core.symbolic`; a horizon ``T``
            per package; single-agent problems get their own).
        cpp_wrapper: generate the graph's host code in C++ instead of Python (less per-kernel
            overhead; slower first compile).
        bucket: pad the batch up to :func:`bucket_size` so that nearby batch sizes share one
            compiled graph (padded rows are copies of the first setup, dropped at the end).
        persist: keep the compiled loop on disk as an AOTInductor package and load it in any
            later process (:mod:`ergosense.core.artifacts`; with ``loop``, or with ``dynamic``
            one step, on the CPU, for the built-in dynamics; otherwise ``torch.compile`` as
            without it).
    """

    loop: bool = True
    chunk: int = 1
    mode: str | None = None
    dynamic: bool | None = False
    cpp_wrapper: bool = True
    bucket: bool = False
    persist: bool = False

    def __post_init__(self):
        if not isinstance(self.chunk, int) or self.chunk < 1:
            raise ValueError(f"chunk must be an int >= 1, got {self.chunk!r}")


def inductor_configs(kind: str) -> dict:
    """Inductor's settings for an objective of ``kind`` (:data:`KIND_INDUCTOR_CONFIGS`; both
    ``torch.compile`` and a package build take them)."""
    return dict(KIND_INDUCTOR_CONFIGS.get(kind, ()))


def bucket_size(n: int) -> int:
    """The padded batch size of ``n`` setups: ``n`` itself up to 4, then the next of
    ``4, 8, 16, 25, 32, 50, 64, 100, 128, 200, 256`` and multiples of 100."""
    for b in (1, 2, 3, 4, 8, 16, 25, 32, 50, 64, 100, 128, 200, 256):
        if n <= b:
            return b
    return int(math.ceil(n / 100) * 100)


def estimated_eager_seconds(problem, settings) -> float:
    """The eager engine's time for this solve: ``iterations * (fixed + per_point * S M T)``
    (:data:`EAGER_FIXED_SECONDS`, :data:`EAGER_POINT_SECONDS`; ``benchmarks/engine.py``)."""
    return _estimate(problem.n_setups * problem.max_agents * problem.T, settings.iterations)


def _estimate(points: int, iterations: int) -> float:
    return iterations * (EAGER_FIXED_SECONDS + EAGER_POINT_SECONDS * points)


def options_for(settings) -> CompileOptions:
    """The compile options ``settings`` (:class:`~ergosense.core.solver.SolverSettings`) ask
    for. Without ``compile_cache``: a ``torch.compile`` of the whole loop in the process. With
    it, an AOTInductor package on disk: ``compile_shapes="any"`` (default), one package of one
    step whose batch and team sizes are symbolic, built once per machine for each solve kind,
    horizon, map grid and dtype (and apart for single agents), serving every batch and team
    size (one call per step); ``"each"``: a package of the whole loop per shape (one call per
    solve, the fastest per iteration, one build per batch and team size)."""
    if not settings.compile_cache:
        return CompileOptions()
    if settings.compile_shapes == "any":
        return CompileOptions(loop=False, dynamic=True, persist=True)
    return CompileOptions(persist=True)


def from_any_shape_package(settings) -> bool:
    """Whether ``settings`` keep the solve in a package that serves every batch and team size
    (``compile_cache`` with ``compile_shapes="any"``)."""
    return bool(settings.compile_cache) and settings.compile_shapes == "any"


def wanted(problem, settings, mode: str | None = None) -> bool:
    """Whether ``mode`` (default ``settings.compile``) asks for the compiled step on this
    problem: ``"true"``; ``"false"``; ``"auto"``: when the solve runs from a package that
    serves every batch and team size (:func:`from_any_shape_package`, for the built-in dynamics
    on the CPU: built once per machine, by ``ergosense warmup`` or on first use), or when
    this solve's estimated eager time (:func:`estimated_eager_seconds`) is at least
    :data:`AUTO_COMPILE_SECONDS`, i.e. when a compile pays for itself within the solve. The
    choice depends on the settings and the solve alone, never on what the process solved
    before or on which packages exist on disk, so the same config always gives the same
    numbers."""
    points = problem.n_setups * problem.max_agents * problem.T
    if from_any_shape_package(settings):
        settings = for_solve(settings, problem.dynamics, problem.start_states.device)
    return wanted_for_points(points, settings, mode)


def for_solve(settings, dynamics, device):
    """``settings`` as ``auto`` reads them for a solve with ``dynamics`` on ``device``: without
    the any-shape package where none can be built (:func:`.artifacts.persistable`: user
    dynamics, another device), so that such a solve keeps the time rule."""
    if from_any_shape_package(settings) and persistable(dynamics, device) is not None:
        return dataclasses.replace(settings, compile_cache=False)
    return settings


def wanted_for_points(points: int, settings, mode) -> bool:
    """:func:`wanted` for a solve of ``points`` agent-steps (setups x agents x horizon)."""
    mode = compile_mode(mode or settings.compile)
    if mode != "auto":
        return mode == "true"
    return (from_any_shape_package(settings)
            or _estimate(points, settings.iterations) >= AUTO_COMPILE_SECONDS)
