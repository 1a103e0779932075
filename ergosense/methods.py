"""The compared methods (SPEC 7), each a named function of the same batched problem.

- ``uniform``: plain ergodic trajectory on ``xi'``; the ``n`` measurements are split evenly over
  the team's agents (``n div M`` each, one more for the first ``n mod M`` agents), each agent's
  ``n_m`` measurements evenly spaced over its ``T`` steps (measurement ``j`` at time
  ``floor((j + 1/2) T / n_m)``), and each agent uses its onboard sensors in turn (round robin,
  starting with its lowest-index sensor).
- ``heuristic``: the same trajectory; ``n`` (agent, time, sensor) triples drawn without replacement
  with probability proportional to ``phi_i(x[m, t])`` (the density of map ``i`` at the cell under
  the agent), onboard sensors only, one sensor per agent and time, seeded per setup. Implemented
  exactly with Gumbel keys: sequential sampling that removes a drawn (agent, time) slot together
  with its other sensors keeps each slot's largest key, so the draw is the ``n`` slots with the
  largest per-slot maximum of ``log p + Gumbel``. Slots of zero probability are taken last (by
  index) only if fewer than ``n`` positive-probability slots exist.
- ``greedy``: the same trajectory; the ``n`` samples chosen one at a time, each the (agent, time,
  sensor) that most decreases the total coverage ``sum_i Phi(c(lambda_i), xi_i)``
  (:mod:`ergosense.greedy`).
- ``mosse_<allocation>``: MO-SS-E joint optimisation (SPEC 5) then projection with the allocation
  ``free``, ``equal`` or ``weights`` (SPEC 4); ``mosse_greedy`` replaces the projection by the
  greedy selection along the MO-SS-E trajectory, and ``mosse_systematic`` by systematic rounding
  (each sensor's samples follow its relaxed ``lambda``-weighted distribution; see
  :func:`ergosense.sensing.systematic`).
- ``mosse_<allocation>_polish``: as ``mosse_<allocation>``, then the controls are optimised again
  for ``polish_iterations`` with the projected binary samples fixed (objective: the sensors'
  coverage terms plus the combined-map term and the boundary), so the trajectory serves the
  samples actually taken. The two phases share the iteration budget: ``iterations -
  polish_iterations`` joint steps, then ``polish_iterations`` (default ``iterations // 3``), so a
  polish variant costs no more Adam steps than the other methods.

Every method runs on the same problem, starts and optimiser settings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from .batching import by_team_size, needs_grouping
from .dynamics import boundary_penalty
from .greedy import greedy_samples
from .objective import coverage_terms
from .problem import Problem
from .sensing import ALLOCATIONS, project, systematic
from .sensing import quotas as sensor_quotas
from .solver import (
    SolveRecord,
    SolverSettings,
    _run,
    _setup_seed,
    get_dynamics,
    optimise_mosse,
    optimise_plain,
)


@dataclass
class Plan:
    """A method's plan: ``positions`` ``(S, M, T, 2)``, binary ``samples`` ``(S, M, T, N)``."""

    method: str
    positions: torch.Tensor
    samples: torch.Tensor
    relaxed: torch.Tensor | None = None
    record: SolveRecord | None = None


@dataclass
class Trajectory:
    """A plain ergodic trajectory shared by the baselines: positions, control parameters, record."""

    positions: torch.Tensor
    controls: torch.Tensor
    record: SolveRecord


def plain_trajectory(problem: Problem, settings: SolverSettings, *, progress=False,
                     grouped: bool = True) -> Trajectory:
    """The plain ergodic trajectory on ``xi'`` (:func:`ergosense.solver.optimise_plain`)."""
    x, v, rec = optimise_plain(problem, settings, progress=progress, grouped=grouped)
    return Trajectory(x, v, rec)


def uniform_samples(problem: Problem, positions: torch.Tensor) -> torch.Tensor:
    """Evenly spaced measurements with round-robin sensors (module docstring)."""
    S, M, T, _ = positions.shape
    N = problem.n_objectives
    out = np.zeros((S, M, T, N), dtype=bool)
    masks = problem.sensor_mask.cpu().numpy()
    for s in range(S):
        m_real = int(problem.team_sizes[s])
        n = int(problem.n_samples[s])
        share = np.full(m_real, n // m_real) + (np.arange(m_real) < n % m_real)
        for a in range(m_real):
            times = np.floor((np.arange(share[a]) + 0.5) * T / share[a]).astype(np.int64)
            onboard = np.flatnonzero(masks[s, a])
            out[s, a, times, onboard[np.arange(share[a]) % onboard.size]] = True
    return torch.as_tensor(out, device=positions.device)


def density_at(problem: Problem, positions: torch.Tensor) -> torch.Tensor:
    """``phi_i(x)`` of the cell under each position: ``(S, M, T, N)`` (nearest cell, clamped)."""
    S, N, G1, G2 = problem.densities.shape
    L1, L2 = problem.domain.lengths
    i = (positions[..., 0] / L1 * G1).floor().long().clamp(0, G1 - 1)
    j = (positions[..., 1] / L2 * G2).floor().long().clamp(0, G2 - 1)
    flat = problem.densities.reshape(S, N, G1 * G2).transpose(1, 2)  # (S, G, N)
    idx = (i * G2 + j).reshape(S, -1, 1).expand(-1, -1, N)
    return torch.gather(flat, 1, idx).reshape(*positions.shape[:3], N)


def heuristic_samples(problem: Problem, positions: torch.Tensor, seed: int = 0) -> torch.Tensor:
    """Probabilistic heuristic samples (module docstring), seeded by ``seed`` and setup seeds."""
    S, M, T, _ = positions.shape
    p = density_at(problem, positions.detach()).double().cpu()
    onboard = (problem.sensor_mask & problem.agent_mask.unsqueeze(-1)).cpu()[:, :, None, :]
    gumbel = torch.stack([
        -torch.log(-torch.log(torch.rand(
            M, T, problem.n_objectives, dtype=torch.float64,
            generator=torch.Generator().manual_seed(_setup_seed(seed, int(s), 2)),
        ).clamp(1e-300, 1.0)))
        for s in problem.seeds.tolist()
    ])
    keys = torch.where(onboard & (p > 0), torch.log(p) + gumbel, torch.tensor(-np.inf))
    # zero-probability onboard slots rank below every positive one but above padding
    keys = torch.where(onboard & (p <= 0), torch.tensor(-1e300, dtype=torch.float64), keys)
    # project(..., "free") keeps, per slot, the sensor of largest key and the n best slots
    # (without the one-sensor constraint: the n best triples, i.e. plain Gumbel top-n)
    return project(keys, problem.sensor_mask, problem.agent_mask, problem.n_samples, "free",
                   exclusive=problem.one_sensor_at_a_time).to(positions.device)


def _polish(problem: Problem, v: torch.Tensor, samples: torch.Tensor, settings: SolverSettings,
            iterations: int, progress: bool):
    """Re-optimise controls with the binary samples fixed (see module docstring)."""
    dyn = get_dynamics(settings.dynamics)
    v = v.clone().requires_grad_()
    lam = samples.to(problem.dtype)

    def loss_fn():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
        per_sensor, combined = coverage_terms(problem, x, lam)
        boundary = boundary_penalty(x, problem.domain.lengths, problem.agent_mask)
        loss = per_sensor.sum(-1) + combined + settings.weights.boundary * boundary
        return loss, {"coverage": per_sensor.sum(-1), "combined": combined, "boundary": boundary}

    polish_settings = replace(settings, iterations=iterations)
    record = _run([v], [{"params": [v], "lr": settings.lr}], loss_fn, polish_settings, progress,
                  "polish")
    with torch.no_grad():
        x = dyn.rollout(problem.starts, v, problem.dt, problem.u_max)
    return x, record


TRAJECTORY_METHODS = ("uniform", "heuristic", "greedy")  # sampling along the plain trajectory
PROJECTIONS = (*ALLOCATIONS, "systematic", "greedy")


def method_names() -> list[str]:
    names = list(TRAJECTORY_METHODS)
    for proj in PROJECTIONS:
        names += [f"mosse_{proj}", f"mosse_{proj}_polish"]
    return names


# per-sensor sample targets of the relaxed budget term, by projection (None: the team total only)
TARGET_ALLOCATION = {"free": None, "equal": "equal", "weights": "weights",
                     "systematic": "equal", "greedy": "equal"}


def sensor_targets(problem: Problem, projection: str) -> torch.Tensor | None:
    """Per-sensor sample counts ``(S, N)`` the relaxed problem aims at for ``projection``.

    ``free`` keeps the paper's single team budget. The others use per-sensor quotas
    (:func:`ergosense.sensing.quotas`: ``equal`` for ``equal``, ``systematic`` and ``greedy``,
    ``weights`` for ``weights``), so that no sensor can keep a perfect relaxed coverage with a
    vanishing ``lambda_i`` (see :func:`ergosense.objective.mosse_objective`).
    """
    alloc = TARGET_ALLOCATION[projection]
    if alloc is None:
        return None
    onboard = (problem.sensor_mask & problem.agent_mask.unsqueeze(-1)).cpu().numpy()
    q = sensor_quotas(problem.n_samples.cpu().numpy(), onboard, problem.agent_mask.cpu().numpy(),
                      alloc, problem.combine_weights.detach().cpu().numpy())
    return torch.as_tensor(q, device=problem.device)


def binary_samples(problem: Problem, positions: torch.Tensor, lam: torch.Tensor,
                   projection: str) -> torch.Tensor:
    """Project relaxed ``lam`` (an allocation of :mod:`ergosense.sensing`) or choose greedily."""
    if projection == "greedy":
        return greedy_samples(problem, positions)
    if projection == "systematic":
        return systematic(lam, problem.sensor_mask, problem.agent_mask, problem.n_samples,
                          exclusive=problem.one_sensor_at_a_time)
    return project(lam, problem.sensor_mask, problem.agent_mask, problem.n_samples, projection,
                   problem.combine_weights, exclusive=problem.one_sensor_at_a_time)


def solve(
    problem: Problem,
    method: str,
    settings: SolverSettings | None = None,
    *,
    trajectory: Trajectory | None = None,
    polish_iterations: int | None = None,
    progress: bool = False,
    grouped: bool = True,
) -> Plan:
    """Plan every setup of ``problem`` with ``method`` (one of :func:`method_names`).

    Args:
        trajectory: a plain ergodic trajectory already optimised on this problem (the baselines
            reuse it; computed if missing).
        polish_iterations: Adam steps of the polish pass, taken out of ``settings.iterations``
            (default ``settings.iterations // 3``).
        grouped: solve a batch of mixed team sizes (or one larger than
            ``settings.chunk_points`` agent-steps) one team size and chunk at a time
            (:func:`solve_by_team_size`: same numbers, no padding cost); ``False`` solves the
            padded batch as one.
    """
    settings = settings or SolverSettings()
    if grouped and needs_grouping(problem, settings.chunk_points):
        return solve_by_team_size(problem, method, settings, trajectory=trajectory,
                                  polish_iterations=polish_iterations, progress=progress)
    names = method_names()
    if method not in names:
        raise ValueError(f"unknown method {method!r}; expected one of {names}")
    if method in TRAJECTORY_METHODS:
        traj = trajectory or plain_trajectory(problem, settings, progress=progress,
                                              grouped=grouped)
        if method == "uniform":
            samples = uniform_samples(problem, traj.positions)
        elif method == "heuristic":
            samples = heuristic_samples(problem, traj.positions, settings.seed)
        else:
            samples = greedy_samples(problem, traj.positions)
        return Plan(method, traj.positions, samples, record=traj.record)
    parts = method.split("_")
    allocation, polish = parts[1], parts[-1] == "polish"
    joint = settings
    if polish:
        iters = settings.iterations // 3 if polish_iterations is None else int(polish_iterations)
        if not 0 <= iters < max(1, settings.iterations):
            raise ValueError(
                f"polish_iterations must lie in [0, iterations={settings.iterations}), got {iters}"
            )
        joint = replace(settings, iterations=settings.iterations - iters)
    x, lam, v, record = optimise_mosse(problem, joint, progress=progress, grouped=grouped,
                                       targets=sensor_targets(problem, allocation))
    samples = binary_samples(problem, x, lam, allocation)
    if polish:
        x, polish_record = _polish(problem, v, samples, settings, iters, progress)
        record.terms.update({f"polish_{k}": val for k, val in polish_record.terms.items()})
    return Plan(method, x, samples, relaxed=lam, record=record)


def solve_by_team_size(problem: Problem, method: str, settings: SolverSettings | None = None, *,
                       trajectory: Trajectory | None = None, polish_iterations=None,
                       progress: bool = False) -> Plan:
    """:func:`solve`, one batch per team size (:func:`by_team_size`); identical results."""
    settings = settings or SolverSettings()

    def run(sub, idx):
        traj = None
        if trajectory is not None:
            m = sub.max_agents
            traj = Trajectory(trajectory.positions[idx][:, :m], trajectory.controls[idx][:, :m],
                              trajectory.record)
        plan = solve(sub, method, settings, trajectory=traj, polish_iterations=polish_iterations,
                     progress=progress, grouped=False)
        agents = {"positions": plan.positions, "samples": plan.samples}
        if plan.relaxed is not None:
            agents["relaxed"] = plan.relaxed
        terms = plan.record.terms if plan.record is not None else {}
        hist = plan.record.history if plan.record is not None else None
        if trajectory is not None and method in TRAJECTORY_METHODS:
            # the plan carries the whole given trajectory's record: take this group's columns
            terms = {k: np.asarray(v)[idx] for k, v in trajectory.record.terms.items()}
            history = np.asarray(trajectory.record.history)
            hist = history[:, idx] if history.size else None
        return agents, terms, hist

    agents, terms, history = by_team_size(problem, run, settings.chunk_points)
    record = SolveRecord(terms=terms, history=history, iterations=settings.iterations)
    return Plan(method, agents["positions"], agents["samples"], agents.get("relaxed"), record)


def plain_trajectory_by_team_size(problem: Problem, settings: SolverSettings, *,
                                  progress: bool = False) -> Trajectory:
    """:func:`plain_trajectory`, one batch per team size; identical results.

    The same as :func:`plain_trajectory` with its default ``grouped=True`` (the grouping lives in
    :func:`ergosense.solver.optimise_plain`); kept as the name the runner's switch selects.
    """
    return plain_trajectory(problem, settings, progress=progress, grouped=True)
