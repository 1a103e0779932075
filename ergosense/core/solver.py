"""The eager driver of the optimiser step: ``init`` / ``update`` / ``run`` / ``result`` (SPEC 5).

:class:`Solver` minimises a per-setup loss ``loss_fn(params, iteration) -> (loss (S,), terms)``
over named parameter tensors whose first axis is the setup. Each ``update`` is one
:func:`~ergosense.core.step.step` (value and gradient, divergence guard, stopping rules, Adam),
the same function the compiled driver (:mod:`ergosense.core.compiled`) runs inside one graph;
the gradient is that of the sum of the per-setup losses, and since Adam is element-wise and
setups share no parameters, each setup follows exactly the path it would follow alone.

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

from .compile_options import compile_mode, compile_shapes
from .objective import ObjectiveSettings
from .step import Plateau, StepConfig, StepState, as_rule, init_state, step
from .validation import check_non_negative, check_positive, check_positive_int

LossFn = Callable[[dict, int], tuple[torch.Tensor, dict]]


@dataclass(frozen=True)
class SolverSettings:
    """Optimiser settings shared by every method (same iterations for baselines and MO-SS-E).

    Attributes:
        iterations: Adam steps.
        lr: learning rate of the control parameters ``v``.
        polish_lr_scale: the polish pass's learning rate of ``v`` as a multiple of ``lr``
            (:func:`ergosense.core.optimise.polish`); ``None`` (default): the dynamics model's
            own (``Dynamics.polish_lr_scale``: 1 for the integrators, ``min(1, 2 pi / (omega_max
            dt (T - 1)))`` for the unicycle, 0.21 at the defaults).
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
        compile_cache: keep each compiled solve on disk, an AOTInductor package in the user
            cache folder (:mod:`ergosense.core.artifacts`), and load it in any later process
            instead of compiling; with ``compile_shapes="any"``, ``auto`` then runs every
            trajectory and MO-SS-E solve from its package (:func:`.compile_options.wanted`).
            Off by default: a package is built on first use (about one to two minutes per solve
            kind, horizon, grid and dtype; ``ergosense warmup`` builds a sweep's beforehand).
        compile_shapes: which package ``compile_cache`` keeps
            (:func:`.compile_options.options_for`): ``"any"`` (one step serving every batch and
            team size) or ``"each"`` (the whole loop, one package per shape).
        objective: the weights of the objective's terms.
    """

    iterations: int = 300
    lr: float = 0.05
    polish_lr_scale: float | None = None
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
    compile_cache: bool = False
    compile_shapes: str = "any"
    objective: ObjectiveSettings = field(default_factory=ObjectiveSettings)

    def __post_init__(self):
        check_positive_int(self.iterations, name="iterations", minimum=0)
        check_positive(self.lr, name="lr")
        if self.polish_lr_scale is not None:
            check_positive(self.polish_lr_scale, name="polish_lr_scale")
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
        if not isinstance(self.compile_cache, bool):
            raise TypeError(f"compile_cache must be a bool, got {self.compile_cache!r}")
        object.__setattr__(self, "compile_shapes", compile_shapes(self.compile_shapes))
        if not isinstance(self.objective, ObjectiveSettings):
            raise TypeError(f"objective must be an ObjectiveSettings, got {self.objective!r}")

    def stopping_rules(self) -> list:
        """The stopping rules these settings ask for (empty unless ``stop_patience > 0``)."""
        return [Plateau(self.stop_patience, self.stop_tolerance)] if self.stop_patience else []


@dataclass
class SolverState:
    """Everything a :class:`Solver` run needs to continue: the step's
    :class:`~ergosense.core.step.StepState` plus the run's bookkeeping.

    Attributes:
        step: the optimiser state (parameters, Adam moments, guard and rule carries).
        config: the step's learning rates and stopping rules.
        history: ``(iteration, loss (S,))`` records every ``log_every`` steps.
        name: what is being solved (e.g. ``"mo-ss-e"``), for callbacks.
        halt: set by a callback to end :meth:`Solver.run` after the current step.
        leaves: the caller's leaf tensors that receive the final parameters in place.

    ``params``, ``iteration``, ``loss`` (``None`` before the first step), ``diverged``,
    ``stopped``, ``diverged_at``, ``stopped_at`` (all per setup, ``(S,)``) read the step state.
    """

    step: StepState
    config: StepConfig
    history: list = field(default_factory=list)
    name: str = ""
    halt: bool = False
    leaves: dict = field(default_factory=dict)

    @property
    def params(self) -> dict[str, torch.Tensor]:
        return self.step.params

    @property
    def iteration(self) -> int:
        return int(self.step.iteration)

    @property
    def loss(self) -> torch.Tensor | None:
        return None if self.iteration == 0 else self.step.loss

    @property
    def diverged(self) -> torch.Tensor:
        return self.step.diverged

    @property
    def stopped(self) -> torch.Tensor:
        return self.step.stopped

    @property
    def diverged_at(self) -> torch.Tensor:
        return self.step.diverged_at

    @property
    def stopped_at(self) -> torch.Tensor:
        return self.step.stopped_at

    @property
    def n_setups(self) -> int:
        return int(self.step.diverged.shape[0])

    @property
    def frozen(self) -> torch.Tensor:
        """``(S,)`` setups whose parameters no longer change (diverged or stopped)."""
        return self.step.frozen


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


class Solver:
    """Batched Adam with per-setup divergence guard, stopping rules and callbacks, one
    :func:`~ergosense.core.step.step` per update.

    Args:
        loss_fn: ``loss_fn(params, iteration) -> (loss (S,), terms)``, ``terms`` a dict of
            ``(S,)`` tensors; called with gradients enabled in updates and disabled for the
            final record.
        settings: :class:`SolverSettings` (``iterations``, ``log_every``).
        callbacks: objects with any of ``on_start(state)``, ``on_step(state)``,
            ``on_end(state)``.
        stopping: per-setup stopping rules: :class:`~ergosense.core.step.Plateau`, or any
            ``rule(loss (S,), iteration) -> stop (S,) bool``.
        name: what is solved, handed to callbacks through ``state.name``.
    """

    def __init__(self, loss_fn: LossFn, settings: SolverSettings, *,
                 callbacks: Sequence = (), stopping: Sequence = (), name: str = ""):
        self.loss_fn = loss_fn
        self.settings = settings
        self.callbacks = list(callbacks)
        self.stopping = list(stopping)
        self.rules = tuple(as_rule(r) for r in self.stopping)
        self.name = name

    # ------------------------------------------------------------------ state
    def config(self, lr: dict[str, float]) -> StepConfig:
        """The step's configuration: learning rates ``lr`` by name and these stopping rules."""
        return StepConfig(lr=tuple((k, float(v)) for k, v in lr.items()), rules=self.rules)

    def init(self, params: dict[str, torch.Tensor], lr: dict[str, float]) -> SolverState:
        """A fresh state: ``params`` (tensors ``(S, ...)``) and one learning rate per name.

        A tensor is copied (the caller's tensors never change), except a leaf that already
        requires grad: that one receives the final parameters in place (:meth:`result`).
        """
        config = self.config(lr)
        laid_out = getattr(self.loss_fn, "laid_out", None)
        start = laid_out(params) if laid_out is not None else params
        return SolverState(step=init_state(start, config), config=config, name=self.name,
                           leaves={k: p for k, p in params.items()
                                   if p.requires_grad and p.is_leaf})

    def wrap(self, state: StepState, config: StepConfig, *, history=(),
             leaves=None) -> SolverState:
        """A :class:`SolverState` around a step state (the compiled driver's)."""
        return SolverState(step=state, config=config, history=list(history), name=self.name,
                           leaves=dict(leaves or {}))

    def done(self, state: SolverState) -> bool:
        """Whether :meth:`run` would stop: all iterations taken, halted, or every setup held."""
        return (state.iteration >= self.settings.iterations or state.halt
                or bool(state.frozen.all()))

    # ------------------------------------------------------------------ one step
    def update(self, state: SolverState) -> SolverState:
        """One step for every setup that is not held (module docstring); returns ``state``
        (updated in place)."""
        it = state.iteration
        state.step = step(state.step, self.loss_fn, state.config)
        every = self.settings.log_every
        if every and it % every == 0:
            state.history.append((it, state.step.loss.cpu().numpy()))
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
        st = state.step
        with torch.no_grad():
            loss, terms = self.loss_fn(st.params, state.iteration)
            last = ~torch.isfinite(loss) & ~st.frozen
            if bool(last.any()):
                params = {k: torch.where(last.view(-1, *([1] * (p.dim() - 1))), st.held[k], p)
                          for k, p in st.params.items()}
                st = st._replace(params=params, diverged=st.diverged | last,
                                 diverged_at=torch.where(last, state.iteration, st.diverged_at))
                state.step = st
                loss, terms = self.loss_fn(st.params, state.iteration)
            params = {}
            for k, p in st.params.items():
                leaf = state.leaves.get(k)
                if leaf is not None:
                    leaf.copy_(p)
                params[k] = p.detach() if leaf is None else leaf.detach()
        history = (np.array([h for _, h in state.history]) if state.history
                   else np.zeros((0, state.n_setups)))
        return SolverResult(
            params=params,
            loss=loss.cpu().numpy(),
            terms={k: v.cpu().numpy() for k, v in terms.items()},
            diverged=st.diverged.cpu().numpy(),
            diverged_at=st.diverged_at.cpu().numpy(),
            stopped_at=st.stopped_at.cpu().numpy(),
            iterations=state.iteration,
            history=history,
        )

    def solve(self, params: dict[str, torch.Tensor], lr: dict[str, float]) -> SolverResult:
        """``result(run(init(params, lr)))``."""
        return self.result(self.run(self.init(params, lr)))


__all__ = ["LossFn", "Plateau", "Solver", "SolverResult", "SolverSettings", "SolverState",
           "compile_mode"]
