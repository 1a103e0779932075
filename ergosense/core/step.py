"""One optimiser step as a function of explicit state (SPEC 5): the step both drivers run.

``step(state, objective, config) -> state`` maps a :class:`StepState` to the next (optax's
style). :class:`~ergosense.core.solver.Solver` calls it eagerly, one iteration at a time;
:mod:`ergosense.core.compiled` runs the same function inside one ``torch.compile``d
``while_loop``. Per setup ``s``, with the objective's loss ``L_s`` and gradient ``g_s``:

1. **value and gradient**: ``objective(params, iteration) -> (loss (S,), terms)``; the gradient
   of ``sum_s L_s`` over the setups whose loss is finite (autograd eagerly,
   ``torch.func.grad_and_value`` when compiling; the same derivatives);
2. **divergence guard**: ``bad_s = !finite(L_s) or !finite(g_s)``; a setup turning bad for the
   first time is restored to its last finite iterate ``h_s`` and held there (``diverged``,
   ``diverged_at``);
3. **stopping rules** (:class:`Plateau`), evaluated on ``L_s`` in order; a stopped setup is held
   at its current iterate (``stopped``, ``stopped_at``);
4. **Adam**: torch's own ``torch.optim.adam.adam`` (fused kernel eagerly where the build has
   it), one learning rate per parameter, on the gradients with held setups' rows zeroed; when
   compiling, torch's capturable single-tensor formula with the bias corrections read from a
   table (:func:`bias_table`); held setups are then put back to ``h_s``.

Every branch is a ``torch.where`` mask, so nothing waits on the host and the step traces into
one graph. Because Adam is element-wise and setups share no parameters, each setup follows
exactly the path it would follow alone.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch.optim.adam import adam

from .validation import check_non_negative, check_positive_int

Objective = Callable[[dict, "int | torch.Tensor"], tuple[torch.Tensor, dict]]
BETA1, BETA2, ADAM_EPS = 0.9, 0.999, 1e-8


class StepState(NamedTuple):
    """The state one :func:`step` maps to the next (every per-setup tensor ``(S,)``).

    Attributes:
        params: the optimised tensors by name, each ``(S, ...)``.
        exp_avg, exp_avg_sq: Adam's moment estimates, like ``params``.
        adam_steps: Adam's step count per parameter (0-d; torch's ``state_steps``).
        held: the last finite iterate of each parameter, like ``params``.
        diverged, stopped: ``(S,)`` bool, setups held by the guard / a stopping rule.
        diverged_at, stopped_at: ``(S,)`` int64, the iteration it happened (-1: never).
        rules: one carry per stopping rule (:meth:`Plateau.init`).
        iteration: steps taken (an ``int`` eagerly, a 0-d int64 tensor when compiled).
        loss: ``(S,)`` loss of the iterate the last step started from (NaN before the first).
    """

    params: dict
    exp_avg: dict
    exp_avg_sq: dict
    adam_steps: dict
    held: dict
    diverged: torch.Tensor
    stopped: torch.Tensor
    diverged_at: torch.Tensor
    stopped_at: torch.Tensor
    rules: tuple
    iteration: int | torch.Tensor
    loss: torch.Tensor

    @property
    def frozen(self) -> torch.Tensor:
        """``(S,)`` setups whose parameters no longer change (diverged or stopped)."""
        return self.diverged | self.stopped


class Plateau:
    """Stop a setup once its best loss has not improved by ``tolerance`` (relative) for
    ``patience`` iterations: ``best - loss_t > tolerance * |best|`` counts as an improvement.

    Functional (:meth:`init` / :meth:`update` on an explicit carry ``(best, since)``, both
    ``(S,)``), so it runs inside the compiled step; calling the rule, ``rule(loss, iteration)``,
    keeps the carry on the object instead.
    """

    compiles = True

    def __init__(self, patience: int, tolerance: float = 1e-4):
        self.patience = check_positive_int(patience, name="patience")
        self.tolerance = check_non_negative(tolerance, name="tolerance")
        self.best = self.since = None

    def init(self, loss_like: torch.Tensor) -> tuple:
        """The carry before the first loss: ``best = inf``, ``since = 0``, each ``(S,)``."""
        return (torch.full_like(loss_like, float("inf")),
                torch.zeros_like(loss_like, dtype=torch.long))

    def update(self, carry: tuple, loss: torch.Tensor, iteration) -> tuple:
        """``(carry, stop (S,) bool)`` after the current iterate's ``loss`` ``(S,)``."""
        best, since = carry
        finite = torch.isfinite(loss)
        improved = finite & (best - loss > self.tolerance * best.abs().nan_to_num(0))
        improved = improved | (finite & ~torch.isfinite(best))
        best = torch.where(improved, loss, best)
        since = torch.where(improved, 0, since + 1)
        return (best, since), since >= self.patience

    def __call__(self, loss: torch.Tensor, iteration: int) -> torch.Tensor:
        """Setups to stop now, ``(S,)`` bool (the carry kept on the rule)."""
        if self.best is None or self.best.shape != loss.shape:
            self.best, self.since = self.init(loss)
        (self.best, self.since), stop = self.update((self.best, self.since), loss, iteration)
        return stop


class CallableRule:
    """Any ``rule(loss (S,), iteration) -> stop (S,) bool`` as a stopping rule of the step
    (its state, if any, lives on the object: eager only)."""

    compiles = False

    def __init__(self, rule: Callable):
        self.rule = rule

    def init(self, loss_like):
        return ()

    def update(self, carry, loss, iteration):
        return (), self.rule(loss, iteration)

    def __repr__(self) -> str:
        return repr(self.rule)


def as_rule(rule):
    """``rule`` as a stopping rule of the step (:class:`Plateau` or :class:`CallableRule`)."""
    return rule if hasattr(rule, "update") and hasattr(rule, "init") else CallableRule(rule)


@dataclass(frozen=True)
class StepConfig:
    """What a step bakes in: one learning rate per parameter and the stopping rules."""

    lr: tuple[tuple[str, float], ...]
    rules: tuple = ()

    @property
    def learning_rates(self) -> dict:
        return dict(self.lr)


@functools.lru_cache(maxsize=8)
def _fused_supported(dtype: torch.dtype, device: torch.device) -> bool:
    """Whether this torch build has the fused Adam kernel for ``dtype`` on ``device``: one
    update of a one-element tensor through the kernel itself. (Constructing
    ``torch.optim.Adam(fused=True)`` would answer the same, but its first call imports
    ``torch._dynamo``, ~1.2 s of a fresh process's first solve.)"""
    try:
        p = torch.zeros(1, dtype=dtype, device=device)
        _fused_adam(p, torch.ones_like(p), torch.zeros_like(p), torch.zeros_like(p),
                    torch.zeros((), dtype=torch.float32, device=device), 1e-3)
        return True
    except (RuntimeError, TypeError):  # NotImplementedError too: no kernel for dtype / device
        return False


#: Elements of zeros after every tensor the fused Adam kernel updates (:func:`_fused_adam`).
ADAM_TAIL = 64


def _padded(like: torch.Tensor) -> torch.Tensor:
    """Zeros with ``like``'s shape and strides (dense) at the start of a buffer
    :data:`ADAM_TAIL` elements longer, the buffer kept as the tensor's ``adam_buffer``."""
    flat = torch.zeros(like.numel() + ADAM_TAIL, dtype=like.dtype, device=like.device)
    out = flat.as_strided(like.shape, like.stride())
    out.adam_buffer = flat
    return out


def _padded_state(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``p`` copied into a padded buffer, with its two moments (zeros) and a gradient buffer
    (``adam_grad``) padded alike (:func:`_fused_adam`)."""
    q = _padded(p).copy_(p.detach())
    q.adam_grad = _padded(q)
    return q, _padded(q), _padded(q)


def _fused_adam(p, grad, exp_avg, exp_avg_sq, step, lr: float) -> None:
    """One in-place update of ``p`` and its moments by torch's fused Adam kernel, called as
    ``torch.optim.Adam(fused=True)`` calls it (``step``: the count after this update).

    The kernel updates a tensor's elements in vectors and its last ``numel mod`` (vector width)
    elements in a scalar loop whose rounding differs now and then (~0.15 % of updates): so
    that an element's update does not depend on how many setups follow it in the batch, the
    kernel runs on buffers :data:`ADAM_TAIL` zeros longer than the tensors, whose tail holds no
    element (zeros stay zeros): the state's own (:func:`init_state`), else padded copies. One
    thread: threads would cut the buffer into chunks, each with its own tail."""
    tensors = (p, exp_avg, exp_avg_sq)
    own = all(hasattr(t, "adam_buffer") for t in tensors) and hasattr(p, "adam_grad")
    if own:
        g = p.adam_grad
        g.copy_(grad)
        work = tensors
    else:  # not the state's own buffers: padded copies
        work = [_padded(t).copy_(t) for t in tensors]
        g = _padded(p).copy_(grad)
    torch._fused_adam_([work[0].adam_buffer], [g.adam_buffer], [work[1].adam_buffer],
                       [work[2].adam_buffer], [], [step], amsgrad=False, lr=lr, beta1=BETA1,
                       beta2=BETA2, weight_decay=0.0, eps=ADAM_EPS, maximize=False,
                       grad_scale=None, found_inf=None)
    if not own:
        for t, c in zip(tensors, work, strict=True):
            t.copy_(c)


def init_state(params: dict, config: StepConfig, compiling: bool = False,
               tensor_iteration: bool | None = None) -> StepState:
    """A fresh state from ``params`` (tensors ``(S, ...)``, copied).

    ``compiling``: the Adam step counts as float64 0-d tensors (the compiled driver's); eagerly
    as torch's ``Adam`` keeps them (float32 for the fused kernel). ``tensor_iteration``
    (default ``compiling``): the iteration count a 0-d int64 tensor rather than an ``int``.
    """
    tensor_iteration = compiling if tensor_iteration is None else tensor_iteration
    if not params:
        raise ValueError("params is empty; expected at least one tensor")
    missing = sorted(set(params) - set(config.learning_rates))
    if missing:
        raise ValueError(f"no learning rate for parameter(s) {missing}")
    first = next(iter(params.values()))
    S = first.shape[0]
    for k, p in params.items():
        if p.shape[0] != S:
            raise ValueError(f"parameter {k!r} has {p.shape[0]} setups, expected {S}")
    device = first.device
    fused = not compiling and _fused_supported(first.dtype, device)
    step_dtype = torch.float32 if fused else (torch.float64 if compiling
                                              else torch.get_default_dtype())
    if fused:  # in buffers one tail longer (:func:`_fused_adam`)
        padded = {k: _padded_state(p) for k, p in params.items()}
        params = {k: t[0] for k, t in padded.items()}
        moments = [{k: t[1] for k, t in padded.items()}, {k: t[2] for k, t in padded.items()}]
    else:
        params = {k: p.detach().clone() for k, p in params.items()}
        moments = [{k: torch.zeros_like(p, memory_format=torch.preserve_format)
                    for k, p in params.items()} for _ in range(2)]
    loss = torch.full((S,), float("nan"), dtype=first.dtype, device=device)
    return StepState(
        params=params,
        exp_avg=moments[0],
        exp_avg_sq=moments[1],
        adam_steps={k: torch.zeros((), dtype=step_dtype, device=device) for k in params},
        held={k: p.clone() for k, p in params.items()},
        diverged=torch.zeros(S, dtype=torch.bool, device=device),
        stopped=torch.zeros(S, dtype=torch.bool, device=device),
        diverged_at=torch.full((S,), -1, dtype=torch.long, device=device),
        stopped_at=torch.full((S,), -1, dtype=torch.long, device=device),
        rules=tuple(r.init(loss) for r in config.rules),
        iteration=torch.zeros((), dtype=torch.long, device=device) if tensor_iteration else 0,
        loss=loss)


def value_and_grad(objective: Objective, params: dict, iteration) -> tuple:
    """``(loss (S,), gradients by name)`` of ``sum_s loss_s`` over the finite losses."""
    names = list(params)

    def total(*values):
        loss, _ = objective(dict(zip(names, values, strict=True)), iteration)
        if not torch.compiler.is_compiling():
            value = loss.sum()  # finite exactly when every loss is (or an overflow: below)
            if math.isfinite(value.item()):
                return value, loss
        finite = torch.isfinite(loss)
        return (torch.where(finite, loss, 0.0) if _any(~finite) else loss).sum(), loss

    if torch.compiler.is_compiling():
        grads, loss = torch.func.grad(total, argnums=tuple(range(len(names))), has_aux=True)(
            *params.values())
        return loss, dict(zip(names, grads, strict=True))
    with torch.enable_grad():
        leaves = [p.detach().requires_grad_() for p in params.values()]
        value, loss = total(*leaves)
        grads = torch.autograd.grad(value, leaves, allow_unused=True)
    # laid out like the parameters (autograd.grad may return other strides; Adam's fused
    # kernel reads parameters and gradients element by element in memory order)
    grads = [torch.zeros_like(p) if g is None else g if g.stride() == p.stride()
             else torch.empty_like(p).copy_(g) for p, g in zip(leaves, grads, strict=True)]
    return loss.detach(), dict(zip(names, grads, strict=True))


def _all_finite(loss: torch.Tensor, grads) -> bool:
    """Whether ``loss.sum() + sum_j g_j.sum()`` is finite (one host read): then every loss and
    gradient entry is finite; ``False`` also when finite values overflow the sum."""
    total = loss.sum()
    for g in grads:
        total = total + g.sum()
    return math.isfinite(total.item())


def _any(mask: torch.Tensor) -> bool:
    """Whether a masked update can select anything: always when compiling (the update is a
    ``torch.where`` in the graph), else ``mask.any()`` (an eager step skips empty masks: the
    same numbers)."""
    return torch.compiler.is_compiling() or bool(mask.any())


def _rows(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``(S,)`` mask broadcast over a parameter ``(S, ...)``."""
    return mask.view(-1, *([1] * (like.dim() - 1)))


def step(state: StepState, objective: Objective, config: StepConfig,
         bias: torch.Tensor | None = None) -> StepState:
    """One iteration (module docstring, items 1-4): the next :class:`StepState`; ``bias``:
    Adam's bias-correction table when compiling (:func:`adam_update`).

    Eagerly the parameters, the moment estimates and the last finite iterate ``held`` are
    updated in place (the state is the driver's own; ``held`` must not alias ``params``, as
    :func:`init_state` makes them); when compiling every output is a new tensor.
    """
    it = state.iteration
    loss, grads = value_and_grad(objective, state.params, it)
    # divergence guard: first non-finite loss or gradient -> back to the last finite iterate
    # (sum_j 0 * g_j is NaN exactly when some g_j is not finite). Eagerly one sum over the
    # loss and every gradient first: finite, nothing is bad (else, or on an overflow of finite
    # values, the per-setup test decides)
    diverged, diverged_at, params = state.diverged, state.diverged_at, state.params
    if torch.compiler.is_compiling() or not _all_finite(loss, grads.values()):
        bad = ~torch.isfinite(loss)
        for g in grads.values():
            if _any(~torch.isfinite(g.sum())):
                bad = bad | ~torch.isfinite((g * 0.0).flatten(1).sum(1))
        newly = bad & ~state.frozen
        if _any(newly):
            diverged = diverged | newly
            diverged_at = torch.where(newly, it, diverged_at)
            params = {k: torch.where(_rows(newly, p), state.held[k], p)
                      for k, p in params.items()}
    stopped, stopped_at, carries = state.stopped, state.stopped_at, []
    for rule, carry in zip(config.rules, state.rules, strict=True):
        carry, stop = rule.update(carry, loss, it)
        stop = stop & ~(diverged | stopped)
        stopped = stopped | stop
        stopped_at = torch.where(stop, it, stopped_at)
        carries.append(carry)
    frozen = diverged | stopped
    any_frozen = _any(frozen)
    if any_frozen:
        grads = {k: torch.where(_rows(frozen, g), 0.0, g) for k, g in grads.items()}
        held = {k: torch.where(_rows(diverged, p), state.held[k], p) for k, p in params.items()}
    else:  # every iterate finite: it is the last finite one, copied into the state's own
        # buffers (Adam updates params in place). Eager only: when compiling, _any is always
        # True, so the compiled step takes the branch above and returns new tensors
        held = {k: state.held[k] for k in params}
        torch._foreach_copy_(list(held.values()), list(params.values()))
    params, exp_avg, exp_avg_sq, adam_steps = adam_update(
        params, grads, state.exp_avg, state.exp_avg_sq, state.adam_steps, config.learning_rates,
        bias)
    if any_frozen:
        params = {k: torch.where(_rows(frozen, p), held[k], p) for k, p in params.items()}
    return StepState(params, exp_avg, exp_avg_sq, adam_steps, held, diverged, stopped,
                     diverged_at, stopped_at, tuple(carries), it + 1, loss)


def adam_update(params: dict, grads: dict, exp_avg: dict, exp_avg_sq: dict, steps: dict,
                lr: dict, bias: torch.Tensor | None = None) -> tuple:
    """Torch's Adam (``betas = (0.9, 0.999)``, ``eps = 1e-8``, no weight decay), one learning
    rate per parameter: ``(params, exp_avg, exp_avg_sq, steps)`` after one update.

    Eagerly: torch's fused kernel where this build has it, exactly as
    ``torch.optim.Adam(fused=True)`` calls it (else torch's foreach Adam), updating ``params``,
    the moments and the step counts in place. When compiling: torch's single-tensor Adam
    (``capturable``, tensor step counts) on copies; its formula with the bias corrections read
    from ``bias`` (:func:`bias_table`, ``(2, BIAS_STEPS)``) where given (the compiled driver's).
    """
    compiling = torch.compiler.is_compiling()
    out = ({}, {}, {}, {})
    with torch.no_grad():
        for k, p in params.items():
            m, v, t = exp_avg[k], exp_avg_sq[k], steps[k]
            if compiling:
                p, m, v, t = p.clone(), m.clone(), v.clone(), t.clone()
            if not compiling and t.dtype == torch.float32 and _fused_supported(p.dtype, p.device):
                torch._foreach_add_([t], 1)
                _fused_adam(p, grads[k], m, v, t, lr[k])
            elif compiling and bias is not None:
                t = t + 1
                _adam_looked_up(p, grads[k], m, v, t, lr[k], bias)
            else:
                adam([p], [grads[k]], [m], [v], [], [t], foreach=not compiling,
                     capturable=compiling, differentiable=False, amsgrad=False, beta1=BETA1,
                     beta2=BETA2, lr=lr[k], weight_decay=0.0, eps=ADAM_EPS, maximize=False)
            for d, x in zip(out, (p, m, v, t), strict=True):
                d[k] = x
    return out


# Adam's bias corrections ``1 - beta^t`` for ``t = 1 .. BIAS_STEPS``; from ``t = BIAS_STEPS`` on
# both are exactly 1.0 in float64 (``0.999^37412 < 2^-54``), so a lookup with the index clamped
# there is exact for every ``t``
BIAS_STEPS = 37412


@functools.lru_cache(maxsize=4)
def bias_table(device: torch.device) -> torch.Tensor:
    """``(2, BIAS_STEPS)`` float64 on ``device``: ``1 - BETA1^t`` and ``sqrt(1 - BETA2^t)`` at
    ``t = 1 .. BIAS_STEPS``, as torch's Adam computes its step scalars (in double)."""
    t = torch.arange(1, BIAS_STEPS + 1, dtype=torch.float64)
    table = 1.0 - torch.tensor([[BETA1], [BETA2]], dtype=torch.float64) ** t
    table[1] = table[1].sqrt()
    return table.to(device)


def _adam_looked_up(p, g, m, v, t, lr: float, bias: torch.Tensor) -> None:
    """Torch's capturable single-tensor Adam update, in place on ``p, m, v`` (copies), at the
    already incremented step count ``t`` (0-d), with the bias corrections read from ``bias``
    (:func:`bias_table`) instead of computed as ``beta ** t``: inductor inlines that scalar
    into every loop that reads it and evaluates the ``pow`` once per vector of each parameter
    (``benchmarks/README.md``)."""
    at = (t.to(torch.long) - 1).clamp(max=BIAS_STEPS - 1).reshape(1)
    bias1, bias2_sqrt = bias.index_select(1, at).reshape(2).unbind()
    m.lerp_(g, 1 - BETA1)
    v.mul_(BETA2).addcmul_(g, g, value=1 - BETA2)
    step_size_neg = -(lr / bias1)
    p.addcdiv_(m, (v.sqrt() / (bias2_sqrt * step_size_neg)).add_(ADAM_EPS / step_size_neg))


def rules_compile(rules: Sequence) -> str | None:
    """Why ``rules`` cannot run inside the compiled step (``None``: they can)."""
    for rule in rules:
        if not getattr(rule, "compiles", False):
            return f"stopping rule {rule!r} (only Plateau rules compile)"
    return None
