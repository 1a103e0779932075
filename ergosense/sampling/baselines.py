"""Sample choice along a fixed trajectory for the baselines (SPEC 7).

- ``uniform``: the ``n`` measurements are split evenly over the team's agents (``n div M`` each,
  one more for the first ``n mod M`` agents), each agent's ``n_m`` measurements evenly spaced over
  its ``T`` steps (measurement ``j`` at time ``floor((j + 1/2) T / n_m)``), and each agent uses its
  onboard sensors in turn (round robin, starting with its lowest-index sensor).
- ``heuristic``: ``n`` (agent, time, sensor) triples drawn without replacement with probability
  proportional to ``phi_i(x[m, t])`` (the density of map ``i`` at the cell under the agent),
  onboard sensors only, one sensor per agent and time, seeded per setup. Implemented exactly
  with Gumbel keys: sequential sampling that removes a drawn (agent, time) slot together with its
  other sensors keeps each slot's largest key, so the draw is the ``n`` slots with the largest
  per-slot maximum of ``log p + Gumbel``. Slots of zero probability are taken last (by index)
  only if fewer than ``n`` positive-probability slots exist.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.problem import Problem
from ..core.seeding import setup_seed
from .projection import project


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
    flat = problem.densities.reshape(S, N, G1 * G2).transpose(1, 2)  # (S, G, N)
    idx = problem.domain.cell_index(positions, (G1, G2)).reshape(S, -1, 1).expand(-1, -1, N)
    return torch.gather(flat, 1, idx).reshape(*positions.shape[:3], N)


def heuristic_samples(problem: Problem, positions: torch.Tensor, seed: int = 0) -> torch.Tensor:
    """Probabilistic heuristic samples (module docstring), seeded by ``seed`` and setup seeds."""
    S, M, T, _ = positions.shape
    p = density_at(problem, positions.detach()).double().cpu()
    onboard = (problem.sensor_mask & problem.agent_mask.unsqueeze(-1)).cpu()[:, :, None, :]
    gumbel = torch.stack([
        -torch.log(-torch.log(torch.rand(
            M, T, problem.n_objectives, dtype=torch.float64,
            generator=torch.Generator().manual_seed(setup_seed(seed, int(s), "heuristic")),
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
