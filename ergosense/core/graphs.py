"""The graphs the compiled driver (:mod:`ergosense.core.compiled`) hands to ``torch.compile``:
the engine's one :func:`~ergosense.core.step.step` repeated, as one ``while_loop``
(:func:`loop_fn`, every iteration of a solve in one call) or ``chunk`` steps unrolled
(:func:`chunk_fn`, the fallback where the loop does not lower, and the any-shape package's one
step per call). Both are functions ``(leaves, data, limit, ramp_steps, bias) -> leaves`` of the
flattened :class:`~ergosense.core.step.StepState`, the objective's tensors
(:class:`~ergosense.core.objective.ObjectiveData`), the step limit, the entropy ramp's length
and Adam's bias-correction table (:func:`~ergosense.core.step.bias_table`), and they stop where
the eager solver stops: at ``iteration == limit`` or once every setup is held.
"""

from __future__ import annotations

import torch
from torch.utils import _pytree as pytree

from .losses import Objective
from .objective import ObjectiveData
from .step import StepConfig, StepState, step


def carried(state: StepState) -> tuple:
    """What the compiled loop carries of ``state``: all but what follows from the rest (see
    :func:`restored`)."""
    return (state.params, state.exp_avg, state.exp_avg_sq, state.held, state.diverged_at,
            state.stopped_at, state.rules, state.iteration, state.loss)


def restored(carry: tuple, steps0: dict, iteration0: torch.Tensor) -> StepState:
    """The :class:`StepState` of a :func:`carried` tuple: every step updates every parameter,
    so Adam's step counts are ``steps0 + (iteration - iteration0)``; a setup is held by the
    guard (a stopping rule) exactly when ``diverged_at >= 0`` (``stopped_at >= 0``)."""
    params, exp_avg, exp_avg_sq, held, diverged_at, stopped_at, rules, iteration, loss = carry
    steps = {k: t + (iteration - iteration0).to(t.dtype) for k, t in steps0.items()}
    return StepState(params, exp_avg, exp_avg_sq, steps, held, diverged_at >= 0,
                     stopped_at >= 0, diverged_at, stopped_at, rules, iteration, loss)


def loop_fn(objective: Objective, config: StepConfig, spec):
    """``(leaves, data, limit, ramp_steps, bias) -> leaves``: steps until ``iteration ==
    limit`` or every setup is held, as one ``while_loop`` whose body is one :func:`step`
    (``bias``: Adam's bias-correction table, :func:`~ergosense.core.step.bias_table`).

    The loop carries the state less what follows from the rest (:func:`carried`): Adam's step
    counts and the held flags (MO-SS-E's body allocates 45 buffers per iteration instead of 48;
    at batch 1 a compiled iteration is mostly allocation: ``benchmarks/README.md``)."""
    from torch._higher_order_ops.while_loop import while_loop

    def run(leaves, data: ObjectiveData, limit, ramp_steps, bias):
        obj = objective.with_data(data, ramp_steps)
        start = pytree.tree_unflatten(list(leaves), spec)
        # copies: a loop's inputs may not alias what it carries
        steps0 = {k: t.clone() for k, t in start.adam_steps.items()}
        iteration0 = start.iteration.clone()
        carry, carry_spec = pytree.tree_flatten(carried(start))

        def state_of(carry) -> StepState:
            return restored(pytree.tree_unflatten(list(carry), carry_spec), steps0, iteration0)

        def cond(*carry):
            st = state_of(carry)
            return (st.iteration < limit) & ~st.frozen.all()

        def body(*carry):
            out = pytree.tree_leaves(carried(step(state_of(carry), obj, config, bias)))
            # a loop body may not return its inputs unchanged: copy those (e.g. unused rules)
            return tuple(o.clone() if o is c else o for o, c in zip(out, carry, strict=True))

        return pytree.tree_leaves(state_of(while_loop(cond, body, tuple(carry))))

    return run


def chunk_fn(objective: Objective, config: StepConfig, spec, chunk: int):
    """``(leaves, data, limit, ramp_steps, bias) -> leaves``: ``chunk`` steps unrolled, each
    masked out once ``iteration >= limit`` or every setup is held (where the eager solver
    stops)."""

    def run(leaves, data: ObjectiveData, limit, ramp_steps, bias):
        obj = objective.with_data(data, ramp_steps)
        for _ in range(chunk):
            st = pytree.tree_unflatten(list(leaves), spec)
            active = (st.iteration < limit) & ~st.frozen.all()
            if not torch.compiler.is_compiling():  # eagerly the step updates in place: stop
                if not bool(active):
                    break
                leaves = pytree.tree_leaves(step(st, obj, config, bias))
                continue
            out = pytree.tree_leaves(step(st, obj, config, bias))
            leaves = [torch.where(active, a, b) for a, b in zip(out, leaves, strict=True)]
        return leaves

    return run


def loop_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("torch._higher_order_ops.while_loop") is not None
