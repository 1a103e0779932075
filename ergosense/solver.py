"""Batched gradient descent over a whole :class:`~ergosense.problem.Problem` (SPEC 5).

One ``torch.optim.Adam`` optimises the control parameters ``v`` ``(S, M, T-1, 2)`` (and, for
MO-SS-E, the sensing logits ``z`` ``(S, M, T, N+1)``) of every setup at once. The loss that is
back-propagated is the sum of the per-setup objectives; since Adam is element-wise and setups
share no parameters, each setup follows exactly the path it would follow alone.

Initial controls are drawn from each setup's own seed (never exactly zero: ``v ~ N(0, s^2)`` with
``s = init_scale``), per agent in a fixed order, so padding a team with extra agents or batching it
with other setups does not change its draw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from .batching import by_team_size, needs_grouping
from .dynamics import DYNAMICS
from .objective import ObjectiveWeights, mosse_objective, plain_objective
from .problem import Problem
from .sensing import initial_logits, relaxed_decisions
from .validation import check_non_negative, check_positive, check_positive_int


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
        weights: weights of the objective terms.
        dynamics: a key of :data:`ergosense.dynamics.DYNAMICS`.
        seed: mixed with each setup's seed for the initial draws.
        log_every: record the per-setup loss every this many iterations (0: never).
        chunk_points: batches solved per team size are cut into near-equal chunks of at most
            this many agent-steps (0: no cut); see :mod:`ergosense.batching`.
    """

    iterations: int = 300
    lr: float = 0.05
    lr_sensing: float = 0.1
    init_scale: float = 0.5
    logit_noise: float = 0.1
    temperature: float = 1.0
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    dynamics: str = "single_integrator"
    seed: int = 0
    log_every: int = 0
    chunk_points: int = 50000

    def __post_init__(self):
        check_positive_int(self.iterations, name="iterations", minimum=0)
        check_positive(self.lr, name="lr")
        check_positive(self.lr_sensing, name="lr_sensing")
        check_positive(self.temperature, name="temperature")
        check_non_negative(self.init_scale, name="init_scale")
        check_non_negative(self.logit_noise, name="logit_noise")
        check_positive_int(self.log_every, name="log_every", minimum=0)
        check_positive_int(self.chunk_points, name="chunk_points", minimum=0)
        if self.dynamics not in DYNAMICS:
            raise ValueError(
                f"unknown dynamics {self.dynamics!r}; expected one of {sorted(DYNAMICS)}"
            )


@dataclass
class SolveRecord:
    """Per-setup record of a run: final loss terms ``(S,)`` each, and the loss history."""

    terms: dict[str, np.ndarray]
    history: np.ndarray  # (n_logs, S)
    iterations: int


def _setup_seed(settings_seed: int, setup_seed: int, stream: int) -> int:
    return int(np.random.SeedSequence([settings_seed, setup_seed, stream]).generate_state(1)[0])


def initial_controls(problem: Problem, settings: SolverSettings) -> torch.Tensor:
    """Seeded control parameters ``(S, M, T-1, 2)`` (module docstring)."""
    M, T = problem.max_agents, problem.T
    rows = []
    for s in problem.seeds.tolist():
        g = torch.Generator().manual_seed(_setup_seed(settings.seed, int(s), 0))
        # one draw per agent: torch's sampler fills a tensor in blocks, so drawing (M, ...) at
        # once would make agent m's controls depend on the padded team size M
        rows.append(torch.stack([torch.randn(T - 1, 2, dtype=torch.float64, generator=g)
                                 for _ in range(M)]))
    v = torch.stack(rows) * settings.init_scale
    return v.to(dtype=problem.dtype, device=problem.device)


def get_dynamics(name: str):
    if name not in DYNAMICS:
        raise ValueError(f"unknown dynamics {name!r}; expected one of {sorted(DYNAMICS)}")
    return DYNAMICS[name]()


def rollout(problem: Problem, v: torch.Tensor, settings: SolverSettings) -> torch.Tensor:
    """Positions ``(S, M, T, 2)`` of control parameters ``v``."""
    return get_dynamics(settings.dynamics).rollout(problem.starts, v, problem.dt, problem.u_max)


def _controls(dyn, v: torch.Tensor, problem: Problem, settings: SolverSettings):
    """The bounded controls ``(S, M, T-1, 2)`` where the control term is weighted, else ``None``."""
    return dyn.controls(v, problem.u_max) if settings.weights.control else None


def _solve_grouped(problem: Problem, settings: SolverSettings, names: tuple[str, ...],
                   solve_chunk):
    """An optimiser's result over ``problem``, one team size and chunk at a time.

    ``solve_chunk(sub, idx)`` returns the optimiser's tuple for the sub-batch: per-agent tensors
    named ``names`` (in order), then its :class:`SolveRecord`. Returns the same tuple for the
    whole batch (:func:`ergosense.batching.by_team_size`).
    """
    def run(sub, idx):
        *arrays, rec = solve_chunk(sub, idx)
        return dict(zip(names, arrays, strict=True)), rec.terms, rec.history

    agents, terms, history = by_team_size(problem, run, settings.chunk_points)
    return (*(agents[n] for n in names),
            SolveRecord(terms=terms, history=history, iterations=settings.iterations))


def _rows(t: torch.Tensor | None, idx, agents: int | None = None):
    """Rows ``idx`` of a per-setup tensor (``None`` stays ``None``), trimmed to ``agents``."""
    if t is None:
        return None
    out = t[torch.as_tensor(idx, device=t.device)]
    return out if agents is None else out[:, :agents]


def channels_first_parameter(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A leaf parameter stored channels-first and the view the objective reads.

    ``t`` ``(S, A, B, D)`` becomes a contiguous leaf ``(S, D, A, B)`` (what Adam updates) plus its
    ``(S, A, B, D)`` view. Used for the sensing logits: the softmax over the ``N + 1`` options and
    the coefficient contraction then run along the long contiguous time axis instead of the short
    last axis (3-4x faster softmax). Adam is element-wise, so the layout changes no value.
    """
    leaf = t.detach().permute(0, 3, 1, 2).contiguous().requires_grad_()
    return leaf, leaf.permute(0, 2, 3, 1)


def adam_options(param: torch.Tensor) -> dict:
    """``fused=True`` (one kernel per step) where this torch build supports it, else foreach."""
    try:
        torch.optim.Adam([torch.zeros(1, dtype=param.dtype, device=param.device)], fused=True)
        return {"fused": True}
    except (RuntimeError, TypeError):
        return {"foreach": True}


def _run(params, groups, loss_fn, settings: SolverSettings, progress: bool, desc: str,
         state: dict | None = None):
    """Batched Adam with a per-setup divergence guard.

    A setup whose loss or gradient becomes non-finite is restored to its last finite iterate and
    frozen there (its gradients are zeroed and its parameters held), so it never returns NaN/inf
    and the other setups of the batch are unaffected (Adam is element-wise). The record's
    ``diverged`` term flags it and ``diverged_at`` gives the iteration (-1: never).
    ``state["it"]``, if given, holds the current iteration for ``loss_fn``.
    """
    opt = torch.optim.Adam(groups, **adam_options(params[0]))
    S = params[0].shape[0]
    device = params[0].device
    frozen = torch.zeros(S, dtype=torch.bool, device=device)
    diverged_at = torch.full((S,), -1, dtype=torch.long, device=device)
    held = [p.detach().clone() for p in params]  # last finite iterate of every setup
    history = []
    for it in tqdm(range(settings.iterations), disable=not progress, desc=desc, leave=False):
        if state is not None:
            state["it"] = it  # read by loss functions with iteration-dependent terms
        opt.zero_grad(set_to_none=True)
        loss, _ = loss_fn()
        bad = ~torch.isfinite(loss.detach())
        if bool(bad.any()):
            torch.where(bad, torch.zeros_like(loss), loss).sum().backward()
        else:
            loss.sum().backward()
        for p in params:
            # one reduction per parameter; the per-setup check only when something is off
            if not bool(torch.isfinite(p.grad.sum())):
                bad |= ~torch.isfinite(p.grad).flatten(1).all(1)
        newly = bad & ~frozen
        with torch.no_grad():
            if bool(newly.any()):
                # the current iterate is the first non-finite one: go back to the last finite
                frozen |= newly
                diverged_at[newly] = it
                for p, h in zip(params, held, strict=True):
                    p[newly] = h[newly]
            any_frozen = bool(frozen.any())
            for p, h in zip(params, held, strict=True):
                if any_frozen:
                    p.grad[frozen] = 0
                    h[~frozen] = p[~frozen]
                else:
                    h.copy_(p)  # this iterate is finite for every setup
        opt.step()
        if any_frozen:
            with torch.no_grad():
                for p, h in zip(params, held, strict=True):
                    p[frozen] = h[frozen]
        if settings.log_every and it % settings.log_every == 0:
            history.append(loss.detach().cpu().numpy())
    with torch.no_grad():
        loss, terms = loss_fn()
        # the iterate of the last step was never checked: hold setups it made non-finite
        last = ~torch.isfinite(loss) & ~frozen
        if bool(last.any()):
            frozen |= last
            diverged_at[last] = settings.iterations
            for p, h in zip(params, held, strict=True):
                p[last] = h[last]
            loss, terms = loss_fn()
    record = SolveRecord(
        terms={"loss": loss.cpu().numpy(), **{k: v.cpu().numpy() for k, v in terms.items()},
               "diverged": frozen.cpu().numpy(), "diverged_at": diverged_at.cpu().numpy()},
        history=np.array(history) if history else np.zeros((0, len(loss))),
        iterations=settings.iterations,
    )
    return record


def optimise_plain(problem: Problem, settings: SolverSettings, *, progress: bool = False,
                   init: torch.Tensor | None = None, grouped: bool = True):
    """Plain ergodic trajectories on ``xi'`` for every setup.

    ``init`` ``(S, M, T-1, 2)``: initial control parameters (default the seeded draw).
    ``grouped``: solve a batch of mixed team sizes, or one over ``settings.chunk_points``
    agent-steps, one team size and chunk at a time (:mod:`ergosense.batching`: the same numbers
    without the cost of padded agents); ``False`` runs the padded batch as one.

    Returns:
        ``(positions (S, M, T, 2), v (S, M, T-1, 2), SolveRecord)``; padded agents stay at
        their start with ``v = 0`` when grouped.
    """
    if grouped and needs_grouping(problem, settings.chunk_points):
        return _solve_grouped(problem, settings, ("positions", "controls"), lambda sub, idx: (
            optimise_plain(sub, settings, progress=progress, grouped=False,
                           init=_rows(init, idx, sub.max_agents))))
    dyn = get_dynamics(settings.dynamics)
    v = (initial_controls(problem, settings) if init is None else init.clone()).requires_grad_()

    def loss_fn():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
        return plain_objective(problem, x, _controls(dyn, v, problem, settings), settings.weights)

    record = _run([v], [{"params": [v], "lr": settings.lr}], loss_fn, settings, progress,
                  "ergodic")
    with torch.no_grad():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
    return x, v.detach(), record


def optimise_mosse(problem: Problem, settings: SolverSettings, *, progress: bool = False,
                   init: torch.Tensor | None = None, targets: torch.Tensor | None = None,
                   grouped: bool = True):
    """Joint trajectories and relaxed sensing decisions minimising J (SPEC 5).

    ``targets`` ``(S, N)``: per-sensor sample counts for the budget term (see
    :func:`ergosense.objective.mosse_objective`); default the team total ``n`` only.
    ``init`` and ``grouped`` as in :func:`optimise_plain`.

    Returns:
        ``(positions (S, M, T, 2), lambda (S, M, T, N), v, SolveRecord)``.
    """
    if grouped and needs_grouping(problem, settings.chunk_points):
        return _solve_grouped(
            problem, settings, ("positions", "lambda", "controls"), lambda sub, idx: (
                optimise_mosse(sub, settings, progress=progress, grouped=False,
                               init=_rows(init, idx, sub.max_agents),
                               targets=_rows(targets, idx))))
    dyn = get_dynamics(settings.dynamics)
    v = (initial_controls(problem, settings) if init is None else init.clone()).requires_grad_()
    z = initial_logits(
        problem.budget, problem.sensor_mask, problem.T,
        [_setup_seed(settings.seed, int(s), 1) for s in problem.seeds.tolist()],
        settings.logit_noise, dtype=problem.dtype, device=problem.device,
        exclusive=problem.one_sensor_at_a_time,
    )
    z_leaf, z = channels_first_parameter(z)

    def decisions():
        return relaxed_decisions(z, problem.sensor_mask, problem.agent_mask, settings.temperature,
                                 exclusive=problem.one_sensor_at_a_time)

    state = {"it": 0}

    def loss_fn():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
        u = _controls(dyn, v, problem, settings)
        ramp = settings.weights.binarise * state["it"] / max(1, settings.iterations - 1)
        return mosse_objective(problem, x, u, decisions(), settings.weights, binarise=ramp,
                               targets=targets)

    groups = [{"params": [v], "lr": settings.lr}, {"params": [z_leaf], "lr": settings.lr_sensing}]
    record = _run([v, z_leaf], groups, loss_fn, settings, progress, "mo-ss-e", state)
    with torch.no_grad():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
        lam = decisions().contiguous()
    return x, lam, v.detach(), record
