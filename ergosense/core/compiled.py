"""The compiled driver: the engine's one step run inside one ``torch.compile``d graph.

At small batches an eager iteration is mostly fixed work (operator dispatch, autograd
bookkeeping, Python), whatever the batch holds. This driver hands the very step the eager
:class:`~ergosense.core.solver.Solver` takes (:func:`~ergosense.core.step.step`: value and
gradient of the same :class:`~ergosense.core.losses.Objective`, divergence guard, stopping
rules, torch's Adam) to ``torch.compile`` and runs all the iterations of a solve inside one
compiled ``while_loop`` (:mod:`.graphs`): no host work between iterations
(``benchmarks/compile_step.py``, ``benchmarks/README.md``). The objective's tensors
(:class:`~ergosense.core.objective.ObjectiveData`) are graph inputs, so one graph serves every
problem of its shape; what the graph bakes in is the objective's
:class:`~ergosense.core.losses.LossSpec` (less the entropy ramp's length, an input too, so one
graph serves every iteration count), the dynamics model, the learning rates and stopping rules,
and the shapes.

Entry point: :func:`minimise` (what every optimiser calls) solves through the compiled step
when ``settings.compile`` asks for it (:func:`wanted`) and it applies (:func:`unsupported`: one
stated reason otherwise), else eagerly; a failed compile is retried once with one call per
iteration, then the solve runs eagerly (one warning per reason). :class:`CompiledStep` is the
step itself (``init`` / ``advance`` / ``params``), for tests and benchmarks.

Caches: compiled graphs by (spec, dynamics, rules, options, shapes), at most
:data:`CACHE_SIZE` (least recently used dropped); :func:`reset_caches` empties them. Dynamo's
recompile limit is raised only inside each compiled call (a scoped ``config.patch``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import warnings
from collections import OrderedDict

import torch
from torch.utils import _pytree as pytree

from . import artifacts
from .compile_options import (  # noqa: F401 - the driver's settings, importable from here
    AUTO_COMPILE_SECONDS,
    COMPILE_MODES,
    EAGER_FIXED_SECONDS,
    EAGER_POINT_SECONDS,
    CompileOptions,
    bucket_size,
    compile_mode,
    estimated_eager_seconds,
    for_solve,
    from_any_shape_package,
    inductor_configs,
    options_for,
    wanted,
    wanted_for_points,
)
from .graphs import chunk_fn, loop_available, loop_fn
from .losses import KINDS, Objective
from .objective import SHARED, ObjectiveData
from .step import StepConfig, StepState, bias_table, init_state, rules_compile
from .symbolic import shape_key, symbolic_dims
from .validation import check_instance

# with callbacks, the compiled solve hands back to the host every this many iterations (the
# callbacks then see each iteration of the segment, with the state at its end)
CALLBACK_SEGMENT = 10
CACHE_SIZE = 32  # compiled graphs kept per process
RECOMPILE_LIMIT = 64  # dynamo's per-code-object limit inside a compiled call

__all__ = ["AUTO_COMPILE_SECONDS", "CACHE_SIZE", "COMPILE_MODES", "CompileOptions",
           "CompiledStep", "bucket_size", "compile_mode", "estimated_eager_seconds",
           "minimise", "reset_caches", "unsupported", "wanted"]


class _Bounded(OrderedDict):
    """A dict keeping its ``size`` most recently used entries."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def get_recent(self, key):
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def put(self, key, value):
        self[key] = value
        self.move_to_end(key)
        while len(self) > self.size:
            self.popitem(last=False)
        return value


_COMPILED = _Bounded(CACHE_SIZE)  # key -> compiled step function
_FAILED = _Bounded(256)  # key -> why compiling failed (not tried again)
_WARNED = _Bounded(256)  # reasons already warned about


def reset_caches(torch_caches: bool = False) -> None:
    """Forget every compiled graph, failed compile and warning of this process
    (``torch_caches``: also ``torch.compiler.reset()``, dynamo's own caches)."""
    _COMPILED.clear()
    _FAILED.clear()
    _WARNED.clear()
    if torch_caches:
        torch.compiler.reset()


def _dynamics_key(dynamics) -> tuple:
    """What identifies a dynamics model for the graph cache: its class and attributes (the
    instance itself when an attribute is not a plain number or string, e.g. a tensor)."""
    attrs = vars(dynamics)
    if not all(isinstance(v, int | float | str | bool) for v in attrs.values()):
        return ("instance", id(dynamics))
    return (type(dynamics).__module__, type(dynamics).__qualname__, tuple(sorted(attrs.items())))


def _inductor_options(options: CompileOptions, kind: str | None = None) -> dict | None:
    """``torch.compile(options=...)`` for ``options`` and an objective of ``kind`` (a mode's
    settings, ``cpp_wrapper`` and the kind's :func:`inductor_configs`: torch takes either a
    mode or options, not both)."""
    out = inductor_configs(kind)
    if options.mode not in (None, "default"):
        import torch._inductor

        out.update(torch._inductor.list_mode_options(options.mode))
    if options.cpp_wrapper:
        out["cpp_wrapper"] = True
    return out or None


def _recompile_limit():
    """A scoped dynamo config: each distinct shape / objective is one entry of the step's
    dynamo cache (default limit 8, beyond which dynamo silently runs eagerly)."""
    cfg = torch._dynamo.config
    names = [n for n in ("recompile_limit", "cache_size_limit") if hasattr(cfg, n)]
    return cfg.patch(**{n: max(getattr(cfg, n), RECOMPILE_LIMIT) for n in names[:1]})


def _pad_rows(t, rows: int):
    """``t`` ``(S, ...)`` padded to ``rows`` with copies of its first row."""
    if t is None or t.shape[0] == rows:
        return t
    return torch.cat([t, t[:1].expand(rows - t.shape[0], *t.shape[1:])], 0)


class CompiledStep:
    """The compiled step for one objective, configuration and shape (module docstring).

    Args:
        objective: the :class:`~ergosense.core.losses.Objective` (its data become inputs).
        config: the step's learning rates and stopping rules.
        options: :class:`CompileOptions`.
        compile: ``False`` runs the same driver eagerly (the reference for the compiled one).
        rows: pad the batch to this many rows (copies of the first setup; :func:`bucket_size`).

    ``init(params) -> state``, ``advance(state, upto)`` / ``run(state, n)`` and
    ``params(state)`` work on :class:`~ergosense.core.step.StepState`\\ s.
    """

    def __init__(self, objective: Objective, config: StepConfig, *,
                 options: CompileOptions | None = None, compile: bool = True,
                 rows: int | None = None):
        check_instance(objective, Objective, name="objective", what="an ergosense Objective")
        options = options or CompileOptions()
        self.objective, self.config, self.options = objective, config, options
        self.n_setups = int(objective.data.start_states.shape[0])
        self.rows = rows or self.n_setups
        can_persist = compile and options.persist and artifacts.persistable(
            objective.dynamics, objective.data.start_states.device) is None
        # one package for every batch and team size: one step per call, sizes symbolic
        agents = int(objective.data.agent_mask.shape[1])
        self.any_shape = can_persist and bool(options.dynamic)
        if self.any_shape:  # the capture specialises sizes 0 and 1, and equal sizes share a
            self.rows = max(self.rows, 2)  # symbol: pad a batch of 1, or one as large as a team
            self.rows += int(self.rows == agents)
        self.data = ObjectiveData(*(
            v if (k in SHARED or v is None) else _pad_rows(v, self.rows).contiguous()
            for k, v in objective.data._asdict().items()))
        self.bias = bias_table(self.data.start_states.device)
        self.compiled = compile
        # dynamic shapes inside a while_loop body fail to lower in torch 2.13
        self.loop = compile and options.loop and not options.dynamic and loop_available()
        # whether the solve runs from a package (.artifacts): the loop's, or the any-shape step's
        self.persisted = self.any_shape or (can_persist and self.loop)
        self.artifact = None  # the package's build / load record
        self._fn = None

    def _function(self, state: StepState):
        if self._fn is not None:
            return self._fn
        leaves, spec = pytree.tree_flatten(state)
        fn = (loop_fn(self.objective, self.config, spec) if self.loop
              else chunk_fn(self.objective, self.config, spec, self.options.chunk))
        if self.compiled:
            shapes = tuple((tuple(t.shape), t.dtype) for t in leaves)
            key = (self.objective.spec.graph_key, _dynamics_key(self.objective.dynamics),
                   self.config, self.options, shapes, tuple((None if t is None else tuple(t.shape))
                                               for t in pytree.tree_leaves(self.data)))
            fn = _COMPILED.get_recent(key) or _COMPILED.put(key, self._from_package(
                fn, leaves, symbolic_dims(state, self.data) if self.any_shape else None)
                if self.persisted else torch.compile(
                fn, fullgraph=True, dynamic=self.options.dynamic,
                options=_inductor_options(self.options, self.objective.spec.kind)))
        self._fn = fn
        return fn

    def _from_package(self, fn, leaves, dims: dict | None = None):
        """``fn`` (the loop; with ``dims``, one step with those symbolic dimensions) as an
        AOTInductor package (:mod:`.artifacts`): loaded from the cache folder, or built there
        on first use."""
        limit, ramp = torch.tensor(0), torch.tensor(int(self.objective.ramp_steps))
        inductor = inductor_configs(self.objective.spec.kind)
        scope = {"leaves": leaves, "data": self.data, "limit": limit, "ramp_steps": ramp,
                 "bias": self.bias}
        rules = [(type(r).__name__, sorted((k, v) for k, v in vars(r).items()
                                           if isinstance(v, int | float)))
                 for r in self.config.rules]
        graph = {"spec": repr(self.objective.spec.graph_key),
                 "dynamics": _dynamics_key(self.objective.dynamics),
                 "lr": self.config.lr, "rules": rules,
                 "options": repr(dataclasses.replace(self.options, persist=False)),
                 "inductor": sorted(inductor.items()),
                 "leaves": [shape_key(t, dims) for t in leaves],
                 "data": [None if t is None else shape_key(t, dims)
                          for t in pytree.tree_leaves(self.data)]}
        package, self.artifact = artifacts.load_or_build(
            artifacts.artifact_key(graph), fn, (leaves, self.data, limit, ramp, self.bias), scope,
            context=_recompile_limit, inductor=inductor, dims=dims)

        def run(leaves, data, limit, ramp_steps, bias):
            return package({"leaves": leaves, "data": data, "limit": limit,
                            "ramp_steps": ramp_steps, "bias": bias})

        return run

    def init(self, params: dict) -> StepState:
        """The state of a fresh run from ``params`` (``"v"`` ``(S, M, T-1, C)``, and for
        MO-SS-E ``"z"`` the channels-first logits ``(S, N + 1, M, T)``)."""
        params = self.objective.laid_out({k: _pad_rows(p.detach(), self.rows)
                                          for k, p in params.items()})  # padded, then laid out
        return init_state(params, self.config, compiling=self.compiled, tensor_iteration=True)

    def advance(self, state: StepState, upto: int) -> StepState:
        """Step until ``iteration == upto`` or every setup is held (then ``iteration`` is the
        number of steps the eager solver would have taken)."""
        fn = self._function(state)
        leaves, spec = pytree.tree_flatten(state)
        # the iteration counter's place among the leaves: the state is rebuilt once, at the end
        at = next(i for i, t in enumerate(leaves) if t is state.iteration)
        limit = torch.tensor(int(upto), dtype=torch.long)
        ramp_steps = torch.tensor(int(self.objective.ramp_steps), dtype=torch.long)
        while True:
            before = int(leaves[at])
            with contextlib.nullcontext() if self.persisted else _recompile_limit():
                leaves = fn(leaves, self.data, limit, ramp_steps, self.bias)
            after = int(leaves[at])
            if self.loop or after >= upto or after < before + self.options.chunk:
                return pytree.tree_unflatten(list(leaves), spec)

    def run(self, state: StepState, iterations: int) -> StepState:
        """``iterations`` more steps (fewer if every setup is held)."""
        return self.advance(state, int(state.iteration) + int(iterations))

    def trim(self, state: StepState) -> StepState:
        """``state`` without the padding rows."""
        S = self.n_setups
        if S == self.rows:
            return state
        return pytree.tree_map(lambda t: t[:S] if t.dim() and t.shape[0] == self.rows else t,
                               state)

    def params(self, state: StepState) -> dict:
        """The parameters of ``state``, the padding rows dropped."""
        return {k: v[:self.n_setups] for k, v in state.params.items()}


# -------------------------------------------------------------------------------- the rule
def unsupported(solver, params: dict | None = None) -> str | None:
    """Why the compiled step cannot run ``solver``'s solve (``None``: it can)."""
    objective = solver.loss_fn
    if not isinstance(objective, Objective):
        return "the loss is not an ergosense Objective (a user loss_fn runs eagerly)"
    if objective.spec.kind not in KINDS:
        return f"unknown kind {objective.spec.kind!r}"
    # a compile cache loads its packages without dynamo (importing it takes seconds); where
    # dynamo is missing, building one fails and the solve runs eagerly with that reason
    if not solver.settings.compile_cache and not _compile_available():
        return "torch.compile is not available on this platform"
    first = objective.data.start_states
    if first.device.type != "cpu":
        return "the compiled step is measured on the CPU only"
    if first.dtype not in (torch.float32, torch.float64):
        return f"dtype {first.dtype}"
    return rules_compile(solver.rules)


def _compile_available() -> bool:
    try:
        import torch._dynamo

        return bool(torch._dynamo.is_dynamo_supported())
    except Exception:  # noqa: BLE001 - any import or platform failure means: not available
        return False


def _segments(total: int, every: int, callback_every: int) -> list[int]:
    """Where a compiled solve returns to the host: after iteration ``k every`` (its loss goes
    into the history: segment ends ``k every + 1``), every ``callback_every`` iterations, and at
    ``total``."""
    ends = {total}
    if every:
        ends |= {k + 1 for k in range(0, total, every)}
    if callback_every:
        ends |= set(range(callback_every, total, callback_every))
    return sorted(e for e in ends if 0 < e <= total)


def minimise(solver, params: dict, lr: dict, *, mode: str | None = None,
             options: CompileOptions | None = None):
    """``solver.solve(params, lr)``, through the compiled step where it applies.

    ``solver`` is the :class:`~ergosense.core.solver.Solver` an optimiser built: its objective
    (an :class:`~ergosense.core.losses.Objective`) is compiled, its callbacks and stopping rules
    are honoured, and its ``result`` gives the final record (the eager objective's terms).

    Args:
        mode: ``"true"``, ``"false"``, ``"auto"`` (:func:`wanted`); default
            ``settings.compile``.
        options: :class:`CompileOptions`.
    """
    settings = solver.settings
    v = params["v"]
    points = int(v.shape[0]) * int(v.shape[1]) * (int(v.shape[2]) + 1)
    objective = solver.loss_fn
    if isinstance(objective, Objective):  # no package for it: the time rule, an in-process compile
        settings = for_solve(settings, objective.dynamics, objective.data.start_states.device)
    elif from_any_shape_package(settings):  # a user loss: eager unless asked otherwise
        settings = dataclasses.replace(settings, compile_cache=False)
    if not wanted_for_points(points, settings, mode):
        return solver.solve(params, lr)
    reason = unsupported(solver, params)
    options = options or options_for(settings)
    tries = [options] + ([dataclasses.replace(options, loop=False)] if options.loop else [])
    for opts in tries if reason is None else ():
        key = (solver.loss_fn.spec.graph_key, tuple(tuple(p.shape) for p in params.values()),
               v.dtype, opts)
        if key in _FAILED:
            reason = _FAILED[key]
            continue
        try:
            return _run_compiled(solver, params, lr, opts)
        except Exception as e:  # noqa: BLE001 - any compile failure: next try, then eager
            reason = _FAILED.put(key, f"compiling failed ({type(e).__name__}: {str(e)[:200]})")
    if reason not in _WARNED:
        _WARNED.put(reason, True)
        warnings.warn(f"compiled step not used: {reason}; solving eagerly", stacklevel=2)
    return solver.solve(params, lr)


def _run_compiled(solver, params: dict, lr: dict, options: CompileOptions):
    settings = solver.settings
    config = solver.config(lr)
    S = int(params["v"].shape[0])
    compiled = CompiledStep(solver.loss_fn, config, options=options,
                            rows=bucket_size(S) if options.bucket else S)
    state = compiled.init(params)
    total = settings.iterations
    leaves = {k: p for k, p in params.items() if p.requires_grad and p.is_leaf}
    solver_state = solver.wrap(compiled.trim(state), config, leaves=leaves)
    every, callbacks = settings.log_every, solver.callbacks
    it = 0
    for upto in _segments(total, every, CALLBACK_SEGMENT if callbacks else 0):
        state = compiled.advance(state, upto)  # the first call compiles (and may fail)
        if it == 0:  # callbacks hear of the run once the compiled step has run
            for cb in callbacks:
                if hasattr(cb, "on_start"):
                    cb.on_start(solver_state, total)
        done = int(state.iteration)
        if every and (done - 1) % every == 0 and done > it:
            solver_state.history.append((done - 1, state.loss[:S].cpu().numpy()))
        if callbacks:
            trimmed = compiled.trim(state)
            for j in range(it, done):
                solver_state.step = trimmed._replace(iteration=j + 1)
                for cb in callbacks:
                    if hasattr(cb, "on_step"):
                        cb.on_step(solver_state)
        stopped_early = done < upto
        it = done
        if stopped_early or solver_state.halt:
            break
    solver_state.step = compiled.trim(state)._replace(iteration=it)
    for cb in callbacks:
        if hasattr(cb, "on_end"):
            cb.on_end(solver_state)
    return solver.result(solver_state)
