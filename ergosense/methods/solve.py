"""Plan a batch with a registered method: :func:`solve` and its result, :class:`Plan`.

A :class:`~ergosense.methods.registry.MethodSpec` is run in three steps: the trajectory (the plain
ergodic trajectory, MO-SS-E's joint optimisation, or a geometric path), the sample choice, then
optionally the polish pass. Every method runs on the same problem, starts and optimiser settings
and spends the same number of Adam steps: a polish variant spends ``iterations -
polish_iterations`` on the joint optimisation and ``polish_iterations`` (default ``iterations //
3``) on the polish pass.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from ..core.batching import grouped_solve
from ..core.optimise import (
    Trajectory,
    check_warm_start,
    optimise_mosse,
    optimise_plain,
    polish,
    select_warm_start,
    settings_of,
)
from ..core.problem import PROBLEM, Problem
from ..core.solver import SolverResult, SolverSettings
from ..core.validation import check_instance, check_integer
from ..sampling.quotas import quotas
from .registry import MethodSpec, SolveContext, get_method, get_path, get_sampler


@dataclass
class Plan:
    """A method's plan for every setup.

    Attributes:
        method: the method's name.
        positions: ``(S, M, T, 2)`` trajectories.
        samples: ``(S, M, T, N)`` bool, agent ``m`` measures with sensor ``i`` at time ``t``.
        relaxed: ``(S, M, T, N)`` MO-SS-E's relaxed decisions ``lambda`` (else ``None``).
        parameters: ``(S, M, T-1, C)`` the final control parameters ``v`` (``None`` for a
            geometric path); a warm start for a later solve.
        logits: ``(S, M, T, N + 1)`` the final sensing logits (MO-SS-E), also for warm starts.
        record: the trajectory's solver record (``None`` for a geometric path).
        polish_record: the polish pass's solver record (``None`` without polish).
    """

    method: str
    positions: torch.Tensor
    samples: torch.Tensor
    relaxed: torch.Tensor | None = None
    parameters: torch.Tensor | None = None
    logits: torch.Tensor | None = None
    record: SolverResult | None = None
    polish_record: SolverResult | None = None

    def per_setup(self) -> dict[str, np.ndarray]:
        """The records' ``(S,)`` arrays; the polish pass's prefixed ``polish_``."""
        out = {} if self.record is None else self.record.per_setup()
        if self.polish_record is not None:
            out.update({f"polish_{k}": v for k, v in self.polish_record.per_setup().items()})
        return out


def plain_trajectory(problem: Problem, settings: SolverSettings | None = None, *,
                     callbacks=(), init=None) -> Trajectory:
    """The plain ergodic trajectory on ``xi'`` the baselines share
    (:func:`ergosense.core.optimise.optimise_plain`)."""
    return optimise_plain(problem, settings, init=init, callbacks=callbacks)


def sensor_targets(problem: Problem, targets: str | None) -> torch.Tensor | None:
    """Per-sensor sample counts ``(S, N)`` the relaxed problem aims at (``None``: the team
    total only): the quotas of allocation ``targets`` (:func:`ergosense.sampling.quotas.
    quotas`), so that no sensor can keep a perfect relaxed coverage with a vanishing
    ``lambda_i`` (see :func:`ergosense.core.objective.mosse_objective`). In a mission
    (``problem.past``) they split the remaining samples by what each sensor still lacks of its
    quota of the whole budget."""
    if targets is None:
        return None
    onboard = problem.onboard.cpu().numpy()
    agents = problem.agent_mask.cpu().numpy()
    weights = problem.combine_weights.detach().cpu().numpy()
    n = problem.n_samples.cpu().numpy()
    if problem.past is not None:  # a mission: the quotas of the whole budget, less what was taken
        used = problem.past.totals[:, :-1].detach().cpu().numpy().round().astype(np.int64)
        need = np.clip(quotas(n + used.sum(-1), onboard, agents, targets, weights) - used, 0,
                       None)
        return torch.as_tensor(quotas(n, onboard, agents, "weights", need), device=problem.device)
    q = quotas(n, onboard, agents, targets, weights)
    return torch.as_tensor(q, device=problem.device)


def polish_split(settings: SolverSettings, polish_iterations: int | None) -> tuple[int, int]:
    """``(joint iterations, polish iterations)`` of a polish variant (module docstring)."""
    iters = settings.iterations // 3 if polish_iterations is None else check_integer(
        polish_iterations, name="polish_iterations (or None: iterations // 3)")
    if not 0 <= iters < max(1, settings.iterations):
        raise ValueError(
            f"polish_iterations must lie in [0, iterations={settings.iterations}), got {iters}"
        )
    return settings.iterations - iters, iters


def joint_settings(spec: MethodSpec, settings: SolverSettings,
                   polish_iterations: int | None = None) -> SolverSettings:
    """The settings of a method's trajectory optimisation (fewer steps for polish variants)."""
    if not spec.polish:
        return settings
    return replace(settings, iterations=polish_split(settings, polish_iterations)[0])


def solve(
    problem: Problem,
    method: str,
    settings: SolverSettings | None = None,
    *,
    trajectory: Trajectory | None = None,
    polish_iterations: int | None = None,
    callbacks=(),
    init=None,
) -> Plan:
    """Plan every setup of ``problem`` with the registered ``method``.

    Args:
        problem: a :class:`~ergosense.core.problem.Problem` (from :func:`make_problem`).
        settings: :class:`SolverSettings`, a dict of its fields, or ``None`` (the defaults).
        trajectory: a trajectory already optimised on this problem with this method's
            trajectory settings — the shared plain trajectory for ``trajectory="plain"``
            methods, a joint solution for ``"mosse"`` ones (methods that share a joint problem
            reuse it); computed if missing.
        polish_iterations: Adam steps of the polish pass, taken out of ``settings.iterations``
            (default ``settings.iterations // 3``).
        callbacks: solver callbacks (e.g. a progress bar).
        init: a warm start for the trajectory optimisation (a previous :class:`Plan` or
            :class:`~ergosense.core.optimise.Trajectory`, or a dict of ``parameters`` /
            ``logits``; see :func:`ergosense.core.optimise.optimise_mosse`).
    """
    check_instance(problem, Problem, name="problem", what=PROBLEM)
    settings = settings_of(settings)
    check_warm_start(init)
    entry = get_method(method)
    grouped = _solve_grouped(problem, method, settings, trajectory, polish_iterations,
                             callbacks, init)
    if grouped is not None:
        return grouped
    if not isinstance(entry, MethodSpec):
        plan = entry(problem, settings, SolveContext(trajectory, polish_iterations,
                                                     tuple(callbacks), init))
        if not isinstance(plan, Plan):
            raise TypeError(f"method {method!r} returned {type(plan).__name__}, expected a Plan")
        return plan
    spec = entry
    if spec.trajectory == "plain":
        traj = trajectory or optimise_plain(problem, settings, init=init, callbacks=callbacks)
    elif spec.trajectory == "mosse":
        if trajectory is not None and trajectory.decisions is None:
            raise ValueError(f"method {method!r} chooses its samples from a joint solution's "
                             "relaxed decisions; the trajectory given has none (a plain "
                             "trajectory?): pass a joint solution (optimise_mosse) or none")
        traj = trajectory or optimise_mosse(
            problem, joint_settings(spec, settings, polish_iterations), init=init,
            targets=sensor_targets(problem, spec.targets), callbacks=callbacks)
    else:
        traj = trajectory or Trajectory(get_path(spec.trajectory)(problem, settings), None)
    sampler = get_sampler(spec.samples)
    samples = sampler.fn(problem, traj.positions, relaxed=traj.decisions,
                         allocation=spec.allocation, seed=settings.seed)
    plan = Plan(method, traj.positions, samples, relaxed=traj.decisions,
                parameters=traj.parameters, logits=traj.logits, record=traj.record)
    if spec.polish:
        iters = polish_split(settings, polish_iterations)[1]
        polished = polish(problem, traj.parameters, samples,
                          replace(settings, iterations=iters), callbacks=callbacks)
        plan.positions, plan.parameters = polished.positions, polished.parameters
        plan.polish_record = polished.record
    return plan


_PLAN_FIELDS = ("positions", "samples", "relaxed", "parameters", "logits")


def _solve_grouped(problem: Problem, method: str, settings: SolverSettings, trajectory,
                   polish_iterations, callbacks, init) -> Plan | None:
    """:func:`solve` one team size and chunk at a time (:func:`~ergosense.core.batching.
    grouped_solve`; ``None`` when the batch needs no grouping): each chunk's trajectory,
    samples and polish see only its own, trimmed, sub-batch."""

    def chunk(sub, idx, flat):
        traj = None if trajectory is None else trajectory.select(idx, sub.max_agents)
        return solve(sub, method, flat, trajectory=traj, polish_iterations=polish_iterations,
                     callbacks=callbacks, init=select_warm_start(init, idx, sub.max_agents))

    def assemble(agents, records):
        return Plan(method, agents["positions"], agents["samples"], agents.get("relaxed"),
                    agents.get("parameters"), agents.get("logits"), records["record"],
                    records["polish_record"])

    return grouped_solve(problem, settings, chunk, assemble, _PLAN_FIELDS,
                         ("record", "polish_record"))
