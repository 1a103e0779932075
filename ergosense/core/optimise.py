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

Every solve minimises an :class:`~ergosense.core.losses.Objective` through
:func:`ergosense.core.compiled.minimise`: the compiled driver where ``settings.compile`` asks for
it, else the eager :class:`~ergosense.core.solver.Solver`; both run the same
:func:`~ergosense.core.step.step` (equal to float32 rounding).
"""

from __future__ import annotations

import dataclasses
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
import torch

from . import compiled
from .batching import grouped_solve
from .initial import channels_first_parameter, initial_controls, logits_view, seeded_logits
from .losses import Objective, make_objective
from .objective import ObjectiveSettings
from .problem import Problem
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


def _from_mapping(cls, values: Mapping, name: str):
    """``cls(**values)`` for a settings dataclass, unknown keys named in a ``TypeError``."""
    fields = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(str(k) for k in values if k not in fields)
    if unknown:
        raise TypeError(f"unknown {name} {unknown}; expected some of {fields}")
    return cls(**values)


def settings_of(settings) -> SolverSettings:
    """``settings`` as :class:`SolverSettings`: ``None`` (the defaults), an instance, or a dict
    of its fields (``objective`` may itself be a dict of
    :class:`~ergosense.core.objective.ObjectiveSettings` fields)."""
    if settings is None:
        return SolverSettings()
    if isinstance(settings, SolverSettings):
        return settings
    if isinstance(settings, Mapping):
        values = dict(settings)
        if isinstance(values.get("objective"), Mapping):
            values["objective"] = _from_mapping(ObjectiveSettings, values["objective"],
                                                "objective setting(s)")
        return _from_mapping(SolverSettings, values, "solver setting(s)")
    raise TypeError(f"settings must be a SolverSettings, a dict of its fields or None, got "
                    f"{type(settings).__name__} {reprlib.repr(settings)}")


def check_warm_start(init) -> None:
    """Raise ``TypeError`` unless ``init`` is a warm start :func:`_init_tensor` reads: ``None``,
    a parameters tensor (or array), a dict holding ``parameters`` and/or ``logits``, or an
    object with those attributes (a :class:`Trajectory` or plan)."""
    if init is None or isinstance(init, torch.Tensor | np.ndarray):
        return
    if isinstance(init, Mapping):
        if not {"parameters", "logits"} & set(init):
            raise TypeError(f"a warm-start dict init must hold 'parameters' and/or 'logits', got "
                            f"keys {sorted(map(str, init))}")
        return
    if hasattr(init, "parameters") or hasattr(init, "logits"):
        return
    raise TypeError("init must be None, a Trajectory or Plan (an object with parameters / "
                    "logits), a dict holding 'parameters' and/or 'logits', or the parameters "
                    f"tensor (S, M, T-1, C); got {type(init).__name__} {reprlib.repr(init)}")


def _init_tensor(init, name: str, problem: Problem) -> torch.Tensor | None:
    """The warm-start tensor ``name`` (``"parameters"`` or ``"logits"``) of ``init``, if any."""
    if init is None:
        return None
    if isinstance(init, torch.Tensor | np.ndarray):
        t = init if name == "parameters" else None
    elif isinstance(init, Mapping):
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
    check_warm_start(init)
    S, M, T, N = problem.n_setups, problem.max_agents, problem.T, problem.n_objectives
    shapes = {"parameters": ((S, M, T - 1, problem.dynamics.control_dim), "v"),
              "logits": ((S, M, T, N + 1), "logits")}
    out = {}
    for key, (shape, label) in shapes.items():
        t = _init_tensor(init, key, problem)
        out[key] = None if t is None else _check_init(t, shape, label)
    return out


def select_warm_start(t, idx, agents: int):
    """Setups ``idx`` of a warm start (tensor, dict, or object with tensors), agents trimmed
    (``t`` as :func:`check_warm_start` accepts it: the solvers check it where it enters)."""
    if t is None:
        return None
    where = torch.as_tensor(idx)

    def cut(x):
        return None if x is None else torch.as_tensor(x)[where.to(torch.as_tensor(x).device)][
            :, :agents]

    if isinstance(t, torch.Tensor | np.ndarray):
        return cut(t)
    if isinstance(t, Mapping):
        return {k: cut(v) for k, v in t.items()}
    return {k: cut(getattr(t, k, None)) for k in ("parameters", "logits")}


def _solver(objective: Objective, settings: SolverSettings, callbacks, stopping,
            name: str) -> Solver:
    rules = list(settings.stopping_rules()) + list(stopping)
    return Solver(objective, settings, callbacks=callbacks, stopping=rules, name=name)


_TRAJECTORY_FIELDS = ("positions", "parameters", "decisions", "logits")


def _assemble(agents: dict, records: dict) -> Trajectory:
    return Trajectory(agents["positions"], agents["parameters"], records["record"],
                      agents.get("decisions"), agents.get("logits"))


def _grouped(problem: Problem, settings: SolverSettings, solve_chunk) -> Trajectory | None:
    """:func:`~ergosense.core.batching.grouped_solve` for trajectories (module docstring)."""
    return grouped_solve(problem, settings, solve_chunk, _assemble, _TRAJECTORY_FIELDS,
                         ("record",))


def plain_loss(problem: Problem, settings: SolverSettings) -> Objective:
    """The plain ergodic solve's objective ``(params, iteration) -> (loss, terms)``:
    ``params["v"]`` the control parameters ``(S, M, T-1, C)``."""
    return make_objective(problem, settings, "plain")


def mosse_loss(problem: Problem, settings: SolverSettings,
               targets: torch.Tensor | None) -> Objective:
    """The MO-SS-E solve's objective (SPEC 5): ``params["v"]`` the control parameters,
    ``params["z"]`` the channels-first logits ``(S, N + 1, M, T)``; the decision-entropy weight
    ramps from 0 to ``binarise`` over the iterations."""
    return make_objective(problem, settings, "mosse", targets=targets)


def mosse_decisions(problem: Problem, settings: SolverSettings, z: torch.Tensor) -> torch.Tensor:
    """Relaxed decisions ``(S, M, T, N)`` of the channels-first logits ``z`` ``(S, N + 1, M, T)``
    (read through :func:`logits_view`)."""
    return make_objective(problem, settings, "mosse").decisions(z)


def optimise_plain(problem: Problem, settings: SolverSettings | None = None, *, init=None,
                   callbacks=(), stopping=()) -> Trajectory:
    """Plain ergodic trajectories on ``xi'`` for every setup (module docstring).

    Args:
        init: warm start: ``(S, M, T-1, C)`` parameters, or a :class:`Trajectory` / plan /
            dict holding ``parameters`` (default the seeded draw).
        callbacks, stopping: handed to the :class:`~ergosense.core.solver.Solver`.
    """
    settings = settings_of(settings)
    init = _warm_start(init, problem)
    grouped = _grouped(problem, settings, lambda sub, idx, flat: optimise_plain(
        sub, flat, init=select_warm_start(init, idx, sub.max_agents), callbacks=callbacks,
        stopping=stopping))
    if grouped is not None:
        return grouped
    v0 = init["parameters"]
    v0 = initial_controls(problem, settings) if v0 is None else v0
    objective = plain_loss(problem, settings)
    solver = _solver(objective, settings, callbacks, stopping, "ergodic")
    record = compiled.minimise(solver, {"v": v0}, {"v": settings.lr})
    v = record.params["v"]
    with torch.no_grad():
        x = objective.positions(v)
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
    settings = settings_of(settings)
    init = _warm_start(init, problem)

    def chunk(sub, idx, flat):
        q = None if targets is None else targets[torch.as_tensor(idx, device=targets.device)]
        return optimise_mosse(sub, flat, init=select_warm_start(init, idx, sub.max_agents),
                              targets=q, callbacks=callbacks, stopping=stopping)

    grouped = _grouped(problem, settings, chunk)
    if grouped is not None:
        return grouped
    v0, logits0 = init["parameters"], init["logits"]
    v0 = initial_controls(problem, settings) if v0 is None else v0
    z_leaf, _ = channels_first_parameter(seeded_logits(problem, settings) if logits0 is None
                                         else logits0)
    objective = mosse_loss(problem, settings, targets)
    solver = _solver(objective, settings, callbacks, stopping, "mo-ss-e")
    record = compiled.minimise(solver, {"v": v0, "z": z_leaf},
                               {"v": settings.lr, "z": settings.lr_sensing})
    v, z = record.params["v"], record.params["z"]
    with torch.no_grad():
        x = objective.positions(v)
        lam = objective.decisions(z).contiguous()
    return Trajectory(x, v, record, decisions=lam,
                      logits=logits_view(z.detach()).contiguous())


def polish(problem: Problem, init, samples: torch.Tensor,
           settings: SolverSettings, *, callbacks=(), stopping=()) -> Trajectory:
    """Re-optimise control parameters ``init`` ``(S, M, T-1, C)`` (or a trajectory or plan
    holding them) for ``settings.iterations`` steps with the binary ``samples`` ``(S, M, T, N)``
    fixed.

    Loss per setup: ``sum_i Phi(c(samples_i), xi_i) + Phi(c(1), xi') + boundary_weight *
    boundary`` — the sensors' coverage of the samples actually taken, plus the combined-map term
    (:mod:`ergosense.core.losses`). The learning rate and the boundary weight are the
    solver's scaled by :func:`polish_scales` (the unicycle's are smaller and larger; the
    integrators' unscaled).
    """
    settings = settings_of(settings)
    init = _warm_start(init, problem)
    grouped = _grouped(problem, settings, lambda sub, idx, flat: polish(
        sub, select_warm_start(init, idx, sub.max_agents),
        select_warm_start(samples, idx, sub.max_agents), flat,
        callbacks=callbacks, stopping=stopping))
    if grouped is not None:
        return grouped
    if init["parameters"] is None:
        raise ValueError("polish needs the control parameters to start from (init)")
    lr_scale, boundary_scale = polish_scales(problem, settings)
    if boundary_scale != 1:
        w = settings.objective
        settings = replace(settings, objective=replace(
            w, boundary_weight=w.boundary_weight * boundary_scale))
    objective = make_objective(problem, settings, "polish", samples=samples)
    solver = _solver(objective, settings, callbacks, stopping, "polish")
    record = compiled.minimise(solver, {"v": init["parameters"]},
                               {"v": settings.lr * lr_scale})
    v = record.params["v"]
    with torch.no_grad():
        x = objective.positions(v)
    return Trajectory(x, v, record)


def polish_scales(problem: Problem, settings: SolverSettings) -> tuple[float, float]:
    """``(lr scale, boundary-weight scale)`` of :func:`polish`: ``settings.polish_lr_scale`` and
    ``settings.objective.polish_boundary_scale``, each, where ``None``, the dynamics model's own
    (``Dynamics.polish_lr_scale(T, dt)`` and ``Dynamics.polish_boundary_scale``; both 1 for the
    integrators, whose polish runs at ``lr`` and ``boundary_weight`` exactly; the unicycle's:
    :class:`~ergosense.core.dynamics.Unicycle`). A dynamics model without them: 1."""
    dyn = problem.dynamics
    lr_scale = settings.polish_lr_scale
    if lr_scale is None:
        own = getattr(dyn, "polish_lr_scale", None)
        lr_scale = 1.0 if own is None else float(own(problem.T, float(problem.dt)))
    boundary_scale = settings.objective.polish_boundary_scale
    if boundary_scale is None:
        boundary_scale = float(getattr(dyn, "polish_boundary_scale", 1.0))
    return float(lr_scale), float(boundary_scale)


__all__ = ["Trajectory", "channels_first_parameter", "initial_controls", "logits_view",
           "mosse_decisions", "mosse_loss", "optimise_mosse", "optimise_plain", "plain_loss",
           "polish", "polish_scales", "seeded_logits", "select_warm_start", "settings_of",
           "check_warm_start"]
