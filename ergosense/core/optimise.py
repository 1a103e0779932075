"""The engine's optimisation problems on a :class:`~ergosense.core.problem.Problem` (SPEC 5).

- :func:`optimise_plain`: plain ergodic trajectories on the combined map ``xi'`` (the baselines'
  trajectory and MO-ES's candidates);
- :func:`optimise_mosse`: MO-SS-E's joint trajectories and relaxed sensing decisions;
- :func:`polish`: the controls re-optimised with binary samples fixed.

Each builds its loss and runs a :class:`~ergosense.core.solver.Solver`. Initial control
parameters are drawn from each setup's own seed (never exactly zero: ``v ~ N(0, s^2)`` with
``s = init_scale``), per agent in a fixed order, so padding a team with extra agents or batching
it with other setups does not change its draw. Any of them can be warm-started (``init``: a
:class:`Trajectory` or plan holding parameters, or the tensors themselves) and takes solver
callbacks and stopping rules.

A batch of mixed team sizes (or one larger than ``chunk_points`` agent-steps) is solved one team
size and chunk at a time when ``settings.grouped`` (:mod:`ergosense.core.batching`): the same
numbers as one padded batch, without the cost of padded agents, whose entries come back as their
start (positions) and zeros (parameters, decisions).

The trajectory and MO-SS-E solves run through the compiled whole step where
``settings.compile`` asks for it (:mod:`ergosense.core.compiled`: the same iterations, equal to
float32 rounding); the polish stays eager.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from . import compiled
from .batching import by_team_size, needs_grouping
from .boundary import boundary_penalty
from .objective import coverage_terms, mosse_objective, plain_objective
from .problem import Problem
from .seeding import setup_seed
from .sensing import initial_logits, relaxed_decisions
from .solver import Solver, SolverResult, SolverSettings


@dataclass
class Trajectory:
    """An optimised trajectory per setup (plain ergodic, or MO-SS-E's joint solution).

    Attributes:
        positions: ``(S, M, T, 2)``.
        parameters: ``(S, M, T-1, C)`` the free control parameters ``v`` (the dynamics turn
            them into bounded controls ``u``).
        record: the solver's per-setup record (``None`` if not optimised here).
        decisions: ``(S, M, T, N)`` relaxed sensing decisions ``lambda`` (joint solutions).
        logits: ``(S, M, T, N + 1)`` the sensing logits ``z`` behind them (joint solutions).
    """

    positions: torch.Tensor
    parameters: torch.Tensor
    record: SolverResult | None = None
    decisions: torch.Tensor | None = None
    logits: torch.Tensor | None = None

    def select(self, idx, agents: int | None = None) -> Trajectory:
        """Setups ``idx`` (an index array), their agent axis trimmed to ``agents``."""
        where = torch.as_tensor(np.asarray(idx), device=self.positions.device)

        def cut(t):
            return None if t is None else t[where][:, :agents]

        return Trajectory(cut(self.positions), cut(self.parameters),
                          None if self.record is None else self.record.select(idx),
                          cut(self.decisions), cut(self.logits))


def initial_controls(problem: Problem, settings: SolverSettings) -> torch.Tensor:
    """Seeded control parameters ``(S, M, T-1, C)`` (module docstring)."""
    M, T, C = problem.max_agents, problem.T, problem.dynamics.control_dim
    rows = []
    for s in problem.seeds.tolist():
        g = torch.Generator().manual_seed(setup_seed(settings.seed, int(s), "controls"))
        # one draw per agent: torch's sampler fills a tensor in blocks, so drawing (M, ...) at
        # once would make agent m's controls depend on the padded team size M
        rows.append(torch.stack([torch.randn(T - 1, C, dtype=torch.float64, generator=g)
                                 for _ in range(M)]))
    v = (torch.stack(rows) if rows else torch.zeros(0, M, T - 1, C, dtype=torch.float64))
    return (v * settings.init_scale).to(dtype=problem.dtype, device=problem.device)


def channels_first_parameter(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A leaf parameter stored channels-first and the view the objective reads.

    ``t`` ``(S, A, B, D)`` becomes a contiguous leaf ``(S, D, A, B)`` (what Adam updates) plus its
    ``(S, A, B, D)`` view. Used for the sensing logits: the softmax over the ``N + 1`` options and
    the coefficient contraction then run along the long contiguous time axis instead of the short
    last axis (see ``benchmarks/README.md``). Adam is element-wise, so the layout changes no
    value.
    """
    leaf = t.detach().permute(0, 3, 1, 2).contiguous().requires_grad_()
    return leaf, logits_view(leaf)


def logits_view(z: torch.Tensor) -> torch.Tensor:
    """The ``(S, M, T, N + 1)`` view the objective reads of channels-first logits ``z``
    ``(S, N + 1, M, T)`` (:func:`channels_first_parameter`)."""
    return z.permute(0, 2, 3, 1)


def _init_tensor(init, name: str, problem: Problem) -> torch.Tensor | None:
    """The warm-start tensor ``name`` (``"parameters"`` or ``"logits"``) of ``init``, if any."""
    if init is None:
        return None
    if isinstance(init, torch.Tensor):
        t = init if name == "parameters" else None
    elif isinstance(init, dict):
        t = init.get(name)
    else:
        t = getattr(init, name, None)
    if t is None:
        return None
    t = torch.as_tensor(t, dtype=problem.dtype, device=problem.device)
    return t


def _check_init(t: torch.Tensor, expected: tuple, name: str) -> torch.Tensor:
    if tuple(t.shape) != expected:
        raise ValueError(f"warm-start {name} must have shape {expected}, got {tuple(t.shape)}")
    return t.detach().clone()


def _warm_start(init, problem: Problem) -> dict:
    """The warm start's tensors, shapes checked against the whole (ungrouped) batch:
    ``{"parameters": (S, M, T-1, C) or None, "logits": (S, M, T, N + 1) or None}``."""
    S, M, T, N = problem.n_setups, problem.max_agents, problem.T, problem.n_objectives
    shapes = {"parameters": ((S, M, T - 1, problem.dynamics.control_dim), "v"),
              "logits": ((S, M, T, N + 1), "logits")}
    out = {}
    for key, (shape, label) in shapes.items():
        t = _init_tensor(init, key, problem)
        out[key] = None if t is None else _check_init(t, shape, label)
    return out


def select_warm_start(t, idx, agents: int):
    """Setups ``idx`` of a warm start (tensor, dict, or object with tensors), agents trimmed."""
    if t is None:
        return None
    where = torch.as_tensor(idx)

    def cut(x):
        return None if x is None else torch.as_tensor(x)[where.to(torch.as_tensor(x).device)][
            :, :agents]

    if isinstance(t, torch.Tensor):
        return cut(t)
    if isinstance(t, dict):
        return {k: cut(v) for k, v in t.items()}
    return {k: cut(getattr(t, k, None)) for k in ("parameters", "logits")}


def _grouped(problem: Problem, settings: SolverSettings, solve_chunk) -> Trajectory:
    """Solve ``problem`` one team size and chunk at a time and reassemble (module docstring);
    ``solve_chunk(sub, idx) -> Trajectory``."""

    def run(sub, idx):
        t = solve_chunk(sub, idx)
        agents = {k: v for k, v in (("positions", t.positions), ("parameters", t.parameters),
                                    ("decisions", t.decisions), ("logits", t.logits))
                  if v is not None}
        return agents, {"record": t.record}

    agents, records = by_team_size(problem, run, settings.chunk_points, settings.pack_points)
    return Trajectory(agents["positions"], agents["parameters"], records["record"],
                      agents.get("decisions"), agents.get("logits"))


def _solver(loss_fn, settings, callbacks, stopping, name):
    rules = list(settings.stopping_rules()) + list(stopping)
    return Solver(loss_fn, settings, callbacks=callbacks, stopping=rules, name=name)


def _rollout(problem: Problem, v: torch.Tensor) -> torch.Tensor:
    """Positions ``(S, M, T, 2)`` of parameters ``v`` from the problem's start states."""
    return problem.dynamics.rollout(problem.start_states, v, problem.dt)[..., :2]


def _controls(problem: Problem, v: torch.Tensor, settings: SolverSettings):
    """Bounded controls where the control term is weighted, else ``None`` (skipped)."""
    return problem.dynamics.controls(v) if settings.objective.control_weight else None


def plain_loss(problem: Problem, settings: SolverSettings):
    """The plain ergodic solve's ``loss_fn(params, iteration)``: ``params["v"]`` the control
    parameters ``(S, M, T-1, C)``."""

    def loss_fn(params, iteration):
        x = _rollout(problem, params["v"])
        return plain_objective(problem, x, _controls(problem, params["v"], settings),
                               settings.objective)

    return loss_fn


def mosse_decisions(problem: Problem, settings: SolverSettings, z: torch.Tensor) -> torch.Tensor:
    """Relaxed decisions ``(S, M, T, N)`` of the channels-first logits ``z`` ``(S, N + 1, M, T)``
    (read through :func:`logits_view`)."""
    return relaxed_decisions(logits_view(z), problem.sensor_mask, problem.agent_mask,
                             settings.temperature, exclusive=problem.one_sensor_at_a_time)


def mosse_loss(problem: Problem, settings: SolverSettings, targets: torch.Tensor | None):
    """The MO-SS-E solve's ``loss_fn(params, iteration)`` (SPEC 5): ``params["v"]`` the control
    parameters, ``params["z"]`` the channels-first logits; the decision-entropy weight ramps
    from 0 to ``binarise`` over the iterations."""
    ramp_steps = max(1, settings.iterations - 1)

    def loss_fn(params, iteration):
        v = params["v"]
        x = _rollout(problem, v)
        ramp = settings.objective.binarise * min(1.0, iteration / ramp_steps)
        return mosse_objective(problem, x, _controls(problem, v, settings),
                               mosse_decisions(problem, settings, params["z"]),
                               settings.objective, binarise=ramp, targets=targets)

    return loss_fn


def seeded_logits(problem: Problem, settings: SolverSettings) -> torch.Tensor:
    """The seeded initial sensing logits ``(S, M, T, N + 1)`` of every setup."""
    return initial_logits(
        problem.budget, problem.sensor_mask, problem.T,
        [setup_seed(settings.seed, int(s), "logits") for s in problem.seeds.tolist()],
        settings.logit_noise, dtype=problem.dtype, device=problem.device,
        exclusive=problem.one_sensor_at_a_time,
    )


def optimise_plain(problem: Problem, settings: SolverSettings | None = None, *, init=None,
                   callbacks=(), stopping=()) -> Trajectory:
    """Plain ergodic trajectories on ``xi'`` for every setup (module docstring).

    Args:
        init: warm start: ``(S, M, T-1, C)`` parameters, or a :class:`Trajectory` / plan /
            dict holding ``parameters`` (default the seeded draw).
        callbacks, stopping: handed to the :class:`~ergosense.core.solver.Solver`.
    """
    settings = settings or SolverSettings()
    init = _warm_start(init, problem)
    if settings.grouped and needs_grouping(problem, settings.chunk_points):
        flat = replace(settings, grouped=False)
        return _grouped(problem, settings, lambda sub, idx: optimise_plain(
            sub, flat, init=select_warm_start(init, idx, sub.max_agents), callbacks=callbacks,
            stopping=stopping))
    v0 = init["parameters"]
    v0 = initial_controls(problem, settings) if v0 is None else v0
    solver = _solver(plain_loss(problem, settings), settings, callbacks, stopping, "ergodic")
    record = compiled.solve(solver, problem, {"v": v0}, {"v": settings.lr}, kind="plain")
    v = record.params["v"]
    with torch.no_grad():
        x = _rollout(problem, v)
    return Trajectory(x, v, record)


def optimise_mosse(problem: Problem, settings: SolverSettings | None = None, *, init=None,
                   targets: torch.Tensor | None = None, callbacks=(), stopping=()) -> Trajectory:
    """Joint trajectories and relaxed sensing decisions minimising J (SPEC 5).

    Args:
        targets: ``(S, N)`` per-sensor sample counts for the budget term (see
            :func:`ergosense.core.objective.mosse_objective`); default the team total ``n``.
        init: warm start: a :class:`Trajectory` / plan / dict holding ``parameters``
            ``(S, M, T-1, C)`` and optionally ``logits`` ``(S, M, T, N + 1)``, or the parameters
            tensor alone.
        callbacks, stopping: handed to the :class:`~ergosense.core.solver.Solver`.
    """
    settings = settings or SolverSettings()
    init = _warm_start(init, problem)
    if settings.grouped and needs_grouping(problem, settings.chunk_points):
        flat = replace(settings, grouped=False)

        def chunk(sub, idx):
            q = None if targets is None else targets[torch.as_tensor(idx, device=targets.device)]
            return optimise_mosse(sub, flat, init=select_warm_start(init, idx, sub.max_agents),
                                  targets=q,
                                  callbacks=callbacks, stopping=stopping)

        return _grouped(problem, settings, chunk)
    v0, z0 = init["parameters"], init["logits"]
    v0 = initial_controls(problem, settings) if v0 is None else v0
    z_leaf, _ = channels_first_parameter(seeded_logits(problem, settings) if z0 is None else z0)
    solver = _solver(mosse_loss(problem, settings, targets), settings, callbacks, stopping,
                     "mo-ss-e")
    record = compiled.solve(solver, problem, {"v": v0, "z": z_leaf},
                            {"v": settings.lr, "z": settings.lr_sensing}, kind="mosse",
                            targets=targets)
    v, z = record.params["v"], record.params["z"]
    with torch.no_grad():
        x = _rollout(problem, v)
        lam = mosse_decisions(problem, settings, z).contiguous()
    return Trajectory(x, v, record, decisions=lam,
                      logits=logits_view(z.detach()).contiguous())


def polish(problem: Problem, init, samples: torch.Tensor,
           settings: SolverSettings, *, callbacks=(), stopping=()) -> Trajectory:
    """Re-optimise control parameters ``init`` ``(S, M, T-1, C)`` (or a trajectory or plan
    holding them) for ``settings.iterations`` steps with the binary ``samples`` ``(S, M, T, N)``
    fixed.

    Loss per setup: ``sum_i Phi(c(samples_i), xi_i) + Phi(c(1), xi') + boundary_weight *
    boundary`` — the sensors' coverage of the samples actually taken, plus the combined-map term.
    """
    init = _warm_start(init, problem)
    if settings.grouped and needs_grouping(problem, settings.chunk_points):
        flat = replace(settings, grouped=False)
        return _grouped(problem, settings, lambda sub, idx: polish(
            sub, select_warm_start(init, idx, sub.max_agents),
            select_warm_start(samples, idx, sub.max_agents), flat,
            callbacks=callbacks, stopping=stopping))
    lam = samples.to(problem.dtype)
    weight = settings.objective.boundary_weight

    def loss_fn(params, iteration):
        x = _rollout(problem, params["v"])
        per_sensor, combined = coverage_terms(problem, x, lam, settings.objective.normalisation)
        boundary = boundary_penalty(x, problem.domain.lengths, problem.agent_mask)
        loss = per_sensor.sum(-1) + combined + weight * boundary
        return loss, {"coverage": per_sensor.sum(-1), "combined": combined, "boundary": boundary}

    solver = _solver(loss_fn, settings, callbacks, stopping, "polish")
    if init["parameters"] is None:
        raise ValueError("polish needs the control parameters to start from (init)")
    record = solver.solve({"v": init["parameters"]}, {"v": settings.lr})
    v = record.params["v"]
    with torch.no_grad():
        x = _rollout(problem, v)
    return Trajectory(x, v, record)
