"""A batched optimiser with an explicit state: ``init`` / ``update`` / ``run`` (SPEC 5).

:class:`Solver` minimises a per-setup loss ``loss_fn(params, iteration) -> (loss (S,), terms)``
over named parameter tensors whose first axis is the setup. One ``torch.optim.Adam`` updates
every setup at once; the loss that is back-propagated is the sum of the per-setup losses, and
since Adam is element-wise and setups share no parameters, each setup follows exactly the path it
would follow alone.

The caller owns the loop if it wants to (jaxopt / optax style)::

    solver = Solver(loss_fn, settings, callbacks=[...], stopping=[Plateau(50)])
    state = solver.init({"v": v0}, lr={"v": 0.05})
    while not solver.done(state):
        state = solver.update(state)      # or: state = solver.run(state)
    result = solver.result(state)

Per setup, inside every update:

- **divergence guard**: a setup whose loss or gradient turns non-finite is restored to its last
  finite iterate and frozen there (its gradients are zeroed and its parameters held), flagged
  ``diverged`` with the iteration in ``diverged_at``; the rest of the batch is unaffected;
- **stopping rules** (optional, none by default): a rule may stop a setup at its current iterate
  (``stopped_at``); a stopped setup is held like a diverged one but is not flagged diverged;
- **callbacks** (``on_start`` / ``on_step`` / ``on_end``, each optional) see the state after each
  step: progress bars, logging, early exits (set ``state.halt = True``).

Nothing here prints; the app adds a progress callback.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from .objective import ObjectiveSettings
from .validation import check_non_negative, check_positive, check_positive_int

LossFn = Callable[[dict, int], tuple[torch.Tensor, dict]]

# ``solver.compile``: the compiled whole step (:mod:`ergosense.core.compiled`)
COMPILE_MODES = ("auto", "true", "false")


def compile_mode(value) -> str:
    """``value`` as one of :data:`COMPILE_MODES` (``on``/``off``, ``1``/``0`` and booleans are
    accepted); a clear error otherwise."""
    text = str(value).strip().lower()
    text = {"on": "true", "off": "false", "1": "true", "0": "false"}.get(text, text)
    if text not in COMPILE_MODES:
        raise ValueError(f"solver.compile must be one of {list(COMPILE_MODES)}, got {value!r}")
    return text


@dataclass(frozen=True)
class SolverSettings:
    """Optimiser settings shared by every method (same iterations for baselines and MO-SS-E).

    Attributes:
        iterations: Adam steps.
        lr: learning rate of the control parameters ``v``.
        lr_sensing: learning rate of the sensing logits.
        init_scale: std of the initial control parameters.
        logit_noise: std of the noise on the initial sensing logits.
        temperature: softmax temperature of the relaxed decisions.
        seed: mixed with each setup's seed for the initial draws.
        log_every: record the per-setup loss every this many iterations (0: never).
        chunk_points: batches solved per team size are cut into near-equal chunks of at most
            this many agent-steps (0: no cut); see :mod:`ergosense.core.batching`.
        grouped: solve a batch of mixed team sizes one team size (and chunk) at a time: the
            same numbers as one padded batch without the cost of padded agents.
        pack_points: grouped batches pack consecutive small team sizes into one padded batch
            while that adds at most this many padded agent-steps (0: one batch per size); the
            default is the measured per-iteration fixed cost of a batch in agent-steps.
        stop_patience: per-setup early stopping (:class:`Plateau`): stop a setup once its best
            loss has not improved by ``stop_tolerance`` (relative) for this many iterations;
            0 (default) never stops early.
        stop_tolerance: the relative improvement that counts for ``stop_patience``.
        compile: the compiled whole step (:mod:`ergosense.core.compiled`) for the trajectory
            and MO-SS-E solves: ``"true"``, ``"false"`` or ``"auto"`` (default: compile a solve
            whose estimated eager time, from the batch size, team, horizon and iterations, is
            long enough to pay for the compile; short solves stay eager). Compiled and eager
            agree to float32 rounding; where compiling is unavailable or fails, eager runs.
        objective: the weights of the objective's terms.
    """

    iterations: int = 300
    lr: float = 0.05
    lr_sensing: float = 0.1
    init_scale: float = 0.5
    logit_noise: float = 0.1
    temperature: float = 1.0
    seed: int = 0
    log_every: int = 0
    chunk_points: int = 50000
    grouped: bool = True
    pack_points: int = 5000
    stop_patience: int = 0
    stop_tolerance: float = 1e-4
    compile: str = "auto"
    objective: ObjectiveSettings = field(default_factory=ObjectiveSettings)

    def __post_init__(self):
        check_positive_int(self.iterations, name="iterations", minimum=0)
        check_positive(self.lr, name="lr")
        check_positive(self.lr_sensing, name="lr_sensing")
        check_positive(self.temperature, name="temperature")
        check_non_negative(self.init_scale, name="init_scale")
        check_non_negative(self.logit_noise, name="logit_noise")
        check_positive_int(self.log_every, name="log_every", minimum=0)
        check_positive_int(self.chunk_points, name="chunk_points", minimum=0)
        check_positive_int(self.pack_points, name="pack_points", minimum=0)
        check_positive_int(self.stop_patience, name="stop_patience", minimum=0)
        check_non_negative(self.stop_tolerance, name="stop_tolerance")
        object.__setattr__(self, "compile", compile_mode(self.compile))
        if not isinstance(self.objective, ObjectiveSettings):
            raise TypeError(f"objective must be an ObjectiveSettings, got {self.objective!r}")

    def stopping_rules(self) -> list:
        """The stopping rules these settings ask for (empty unless ``stop_patience > 0``)."""
        return [Plateau(self.stop_patience, self.stop_tolerance)] if self.stop_patience else []


@dataclass
class SolverState:
    """Everything a :class:`Solver` run needs to continue (all per-setup tensors ``(S,)``).

    Attributes:
        params: the optimised leaf tensors by name, each ``(S, ...)``.
        optimizer: the ``torch.optim.Adam`` holding the moment estimates.
        iteration: steps taken so far.
        loss: loss of the iterate the last step started from (``(S,)``, detached; ``None``
            before the first step).
        diverged, stopped: setups held by the divergence guard / a stopping rule.
        diverged_at, stopped_at: the iteration it happened (-1: never).
        history: ``(iteration, loss (S,))`` records every ``log_every`` steps.
        name: what is being solved (e.g. ``"mo-ss-e"``), for callbacks.
        halt: set by a callback to end :meth:`Solver.run` after the current step.
    """

    params: dict[str, torch.Tensor]
    optimizer: torch.optim.Optimizer
    held: dict[str, torch.Tensor]
    diverged: torch.Tensor
    stopped: torch.Tensor
    diverged_at: torch.Tensor
    stopped_at: torch.Tensor
    iteration: int = 0
    loss: torch.Tensor | None = None
    history: list = field(default_factory=list)
    name: str = ""
    halt: bool = False

    @property
    def n_setups(self) -> int:
        return int(self.diverged.shape[0])

    @property
    def frozen(self) -> torch.Tensor:
        """``(S,)`` setups whose parameters no longer change (diverged or stopped)."""
        return self.diverged | self.stopped


@dataclass
class SolverResult:
    """What a run produced, per setup.

    Attributes:
        params: the final (held) parameters by name, detached.
        loss: ``(S,)`` loss of the final iterate.
        terms: the loss terms of the final iterate, each ``(S,)`` numpy.
        diverged: ``(S,)`` bool; diverged_at / stopped_at: ``(S,)`` iteration or -1.
        iterations: steps taken (fewer than asked when every setup stopped early).
        history: ``(n_logs, S)`` loss records (``log_every``), may have 0 rows.
    """

    params: dict[str, torch.Tensor]
    loss: np.ndarray
    terms: dict[str, np.ndarray]
    diverged: np.ndarray
    diverged_at: np.ndarray
    stopped_at: np.ndarray
    iterations: int
    history: np.ndarray

    def per_setup(self) -> dict[str, np.ndarray]:
        """Loss, terms and flags as one dict of ``(S,)`` arrays (the result rows' record)."""
        return {"loss": self.loss, **self.terms, "diverged": self.diverged,
                "diverged_at": self.diverged_at, "stopped_at": self.stopped_at}

    def select(self, idx) -> SolverResult:
        """The record of setups ``idx`` (an index array)."""
        idx = np.asarray(idx)
        history = self.history[:, idx] if self.history.size else np.zeros((0, len(idx)))
        return SolverResult.from_setup_arrays(
            {k: np.asarray(v)[idx] for k, v in self.per_setup().items()}, self.iterations,
            history)

    @classmethod
    def from_setup_arrays(cls, arrays: dict, iterations: int, history=None,
                          params: dict | None = None) -> SolverResult:
        """The inverse of :meth:`per_setup` (e.g. for results reassembled from sub-batches)."""
        arrays = dict(arrays)
        loss = np.asarray(arrays.pop("loss"))
        flags = {k: np.asarray(arrays.pop(k)) for k in ("diverged", "diverged_at", "stopped_at")}
        history = np.zeros((0, len(loss))) if history is None else np.asarray(history)
        return cls(params=dict(params or {}), loss=loss, terms=arrays,
                   diverged=flags["diverged"].astype(bool), diverged_at=flags["diverged_at"],
                   stopped_at=flags["stopped_at"], iterations=int(iterations), history=history)


class Plateau:
    """Stop a setup once its best loss has not improved by ``tolerance`` (relative) for
    ``patience`` iterations: ``best - loss_t > tolerance * |best|`` counts as an improvement."""

    def __init__(self, patience: int, tolerance: float = 1e-4):
        self.patience = check_positive_int(patience, name="patience")
        self.tolerance = check_non_negative(tolerance, name="tolerance")
        self.best = self.since = None

    def __call__(self, loss: torch.Tensor, iteration: int) -> torch.Tensor:
        """Setups to stop now, ``(S,)`` bool, given the current iterate's ``loss`` ``(S,)``."""
        if self.best is None or self.best.shape != loss.shape:
            self.best = torch.full_like(loss, float("inf"))
            self.since = torch.zeros_like(loss, dtype=torch.long)
        finite = torch.isfinite(loss)
        improved = finite & (self.best - loss > self.tolerance * self.best.abs().nan_to_num(0))
        improved |= finite & ~torch.isfinite(self.best)
        self.best = torch.where(improved, loss, self.best)
        self.since = torch.where(improved, 0, self.since + 1)
        return self.since >= self.patience


def adam_options(param: torch.Tensor) -> dict:
    """``fused=True`` (one kernel per step) where this torch build supports it, else foreach."""
    try:
        torch.optim.Adam([torch.zeros(1, dtype=param.dtype, device=param.device)], fused=True)
        return {"fused": True}
    except (RuntimeError, TypeError):
        return {"foreach": True}


class Solver:
    """Batched Adam with per-setup divergence guard, stopping rules and callbacks.

    Args:
        loss_fn: ``loss_fn(params, iteration) -> (loss (S,), terms)``, ``terms`` a dict of
            ``(S,)`` tensors; called with gradients enabled in updates and disabled for the
            final record.
        settings: :class:`SolverSettings` (``iterations``, ``log_every``).
        callbacks: objects with any of ``on_start(state)``, ``on_step(state)``,
            ``on_end(state)``.
        stopping: per-setup stopping rules, ``rule(loss (S,), iteration) -> stop (S,) bool``.
        name: what is solved, handed to callbacks through ``state.name``.
    """

    def __init__(self, loss_fn: LossFn, settings: SolverSettings, *,
                 callbacks: Sequence = (), stopping: Sequence = (), name: str = ""):
        self.loss_fn = loss_fn
        self.settings = settings
        self.callbacks = list(callbacks)
        self.stopping = list(stopping)
        self.name = name

    # ------------------------------------------------------------------ state
    def init(self, params: dict[str, torch.Tensor], lr: dict[str, float]) -> SolverState:
        """A fresh state: ``params`` (tensors ``(S, ...)``) and one learning rate per name.

        A tensor is copied (the caller's tensors never change), except a leaf that already
        requires grad: that one is optimised in place, so views of it stay current.
        """
        if not params:
            raise ValueError("params is empty; expected at least one tensor")
        missing = sorted(set(params) - set(lr))
        if missing:
            raise ValueError(f"no learning rate for parameter(s) {missing}")
        leaves = {k: p if p.requires_grad and p.is_leaf else p.detach().clone().requires_grad_()
                  for k, p in params.items()}
        first = next(iter(leaves.values()))
        S = first.shape[0]
        for k, p in leaves.items():
            if p.shape[0] != S:
                raise ValueError(f"parameter {k!r} has {p.shape[0]} setups, expected {S}")
        groups = [{"params": [p], "lr": lr[k]} for k, p in leaves.items()]
        device = first.device
        state = SolverState(
            params=leaves,
            optimizer=torch.optim.Adam(groups, **adam_options(first)),
            held={k: p.detach().clone() for k, p in leaves.items()},
            diverged=torch.zeros(S, dtype=torch.bool, device=device),
            stopped=torch.zeros(S, dtype=torch.bool, device=device),
            diverged_at=torch.full((S,), -1, dtype=torch.long, device=device),
            stopped_at=torch.full((S,), -1, dtype=torch.long, device=device),
            name=self.name,
        )
        return state

    def done(self, state: SolverState) -> bool:
        """Whether :meth:`run` would stop: all iterations taken, halted, or every setup held."""
        return (state.iteration >= self.settings.iterations or state.halt
                or bool(state.frozen.all()))

    # ------------------------------------------------------------------ one step
    def update(self, state: SolverState) -> SolverState:
        """One Adam step for every setup that is not held (module docstring); returns ``state``
        (updated in place)."""
        params, held = list(state.params.values()), list(state.held.values())
        it = state.iteration
        opt = state.optimizer
        opt.zero_grad(set_to_none=True)
        loss, _ = self.loss_fn(state.params, it)
        bad = ~torch.isfinite(loss.detach())
        if bool(bad.any()):
            torch.where(bad, torch.zeros_like(loss), loss).sum().backward()
        else:
            loss.sum().backward()
        for p in params:
            # one reduction per parameter; the per-setup check only when something is off
            if not bool(torch.isfinite(p.grad.sum())):
                bad |= ~torch.isfinite(p.grad).flatten(1).all(1)
        newly = bad & ~state.frozen
        with torch.no_grad():
            if bool(newly.any()):
                # the current iterate is the first non-finite one: go back to the last finite
                state.diverged |= newly
                state.diverged_at[newly] = it
                for p, h in zip(params, held, strict=True):
                    p[newly] = h[newly]
            state.loss = loss.detach()
            for rule in self.stopping:
                stop = rule(state.loss, it) & ~state.frozen
                if bool(stop.any()):
                    state.stopped |= stop
                    state.stopped_at[stop] = it
            frozen = state.frozen
            any_frozen = bool(frozen.any())
            for p, h in zip(params, held, strict=True):
                if any_frozen:
                    p.grad[frozen] = 0
                    h[~state.diverged] = p[~state.diverged]
                else:
                    h.copy_(p)  # this iterate is finite for every setup
        opt.step()
        if any_frozen:
            with torch.no_grad():
                for p, h in zip(params, held, strict=True):
                    p[frozen] = h[frozen]
        every = self.settings.log_every
        if every and it % every == 0:
            state.history.append((it, state.loss.cpu().numpy()))
        state.iteration = it + 1
        for cb in self.callbacks:
            if hasattr(cb, "on_step"):
                cb.on_step(state)
        return state

    # ------------------------------------------------------------------ the loop
    def run(self, state: SolverState, iterations: int | None = None) -> SolverState:
        """Step until :meth:`done` (or ``iterations`` more steps); returns ``state``."""
        stop_at = None if iterations is None else state.iteration + int(iterations)
        for cb in self.callbacks:
            if hasattr(cb, "on_start"):
                cb.on_start(state, self.settings.iterations)
        while not self.done(state) and (stop_at is None or state.iteration < stop_at):
            self.update(state)
        for cb in self.callbacks:
            if hasattr(cb, "on_end"):
                cb.on_end(state)
        return state

    def result(self, state: SolverState) -> SolverResult:
        """The final record: loss and terms of the held iterate (no gradients). An iterate the
        last step made non-finite is held back at the last finite one, flagged diverged."""
        params, held = list(state.params.values()), list(state.held.values())
        with torch.no_grad():
            loss, terms = self.loss_fn(state.params, state.iteration)
            last = ~torch.isfinite(loss) & ~state.frozen
            if bool(last.any()):
                state.diverged |= last
                state.diverged_at[last] = state.iteration
                for p, h in zip(params, held, strict=True):
                    p[last] = h[last]
                loss, terms = self.loss_fn(state.params, state.iteration)
        history = (np.array([h for _, h in state.history]) if state.history
                   else np.zeros((0, state.n_setups)))
        return SolverResult(
            params={k: p.detach() for k, p in state.params.items()},
            loss=loss.cpu().numpy(),
            terms={k: v.cpu().numpy() for k, v in terms.items()},
            diverged=state.diverged.cpu().numpy(),
            diverged_at=state.diverged_at.cpu().numpy(),
            stopped_at=state.stopped_at.cpu().numpy(),
            iterations=state.iteration,
            history=history,
        )

    def solve(self, params: dict[str, torch.Tensor], lr: dict[str, float]) -> SolverResult:
        """``result(run(init(params, lr)))``."""
        return self.result(self.run(self.init(params, lr)))
