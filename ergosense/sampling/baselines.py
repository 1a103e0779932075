"""Sample choice along a fixed trajectory for the baselines (SPEC 7).

- ``uniform``: the ``n`` measurements are split evenly over the team's agents (``n div M`` each,
  one more for the first ``n mod M`` agents), each agent's ``n_m`` measurements evenly spaced over
  its ``T`` steps (measurement ``j`` at time ``floor((j + 1/2) T / n_m)``), and each agent uses its
  onboard sensors in turn (round robin, starting with its lowest-index sensor). A mission round
  (``problem.past`` set, SPEC 10) continues the rotation instead of restarting it: the whole
  mission's per-sensor counts ``C_i`` are those of the offline rule for its ``n = past + n_round``
  samples, the round's are ``D_i = C_i - past_i`` (``past_i``: the samples of sensor ``i`` already
  taken, ``problem.past.totals``), and its measurements, in time order (then agent), each take
  the agent's onboard sensor with the largest share ``left_i / max(D_i, 1)`` of its round count
  still unassigned (ties to the lowest index). For one agent that is the offline rotation
  continued; the last round places exactly the counts left, so a mission's per-sensor totals are
  the offline plan's (for teams, wherever the agents' onboard sensors allow it).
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


def _shares(n: int, m_real: int) -> np.ndarray:
    """Measurements per agent: ``n div M``, one more for the first ``n mod M`` agents."""
    return np.full(m_real, n // m_real) + (np.arange(m_real) < n % m_real)


def rotation_counts(masks: np.ndarray, n: int) -> np.ndarray:
    """Per-sensor counts ``(N,)`` of the offline ``uniform`` rule for ``n`` measurements by the
    agents with onboard sensors ``masks`` ``(M_real, N)`` (each agent's round robin)."""
    counts = np.zeros(masks.shape[1], dtype=np.int64)
    for a, share in enumerate(_shares(n, masks.shape[0])):
        onboard = np.flatnonzero(masks[a])
        np.add.at(counts, onboard[np.arange(share) % onboard.size], 1)
    return counts


def _continued_sensors(masks: np.ndarray, times: list, past: np.ndarray) -> list:
    """Sensors of each agent's measurements at ``times[a]`` in a mission round, continuing the
    rotation from the ``past`` ``(N,)`` counts (module docstring)."""
    n_round = sum(len(t) for t in times)
    target = rotation_counts(masks, n_round + int(past.sum())) - past  # D_i
    left = target.astype(np.float64).tolist()
    scale = np.maximum(target, 1).astype(np.float64).tolist()
    slots_left = np.array([len(t) for t in times], dtype=np.float64)
    # Hall's condition of the agents x sensors transport problem: every set Q of sensors needs
    # at most the slots of the agents carrying one of them (all subsets Q, N is small):
    # need[Q] = sum_{i in Q} max(left_i, 0) <= room[Q] = sum_{a carries some i in Q} slots_a,
    # both kept up to date as the slots are assigned (integers: exact in float64)
    codes = np.arange(1, 2 ** masks.shape[1])
    inc = ((codes[:, None] >> np.arange(masks.shape[1])) & 1).astype(np.float64)  # (Q, N)
    carriers = (inc @ masks.T.astype(np.float64) > 0).astype(np.float64)  # (Q, M)
    need = (inc @ np.maximum(np.array(left), 0)).tolist()
    room = (carriers @ slots_left).tolist()
    sets_of = [np.flatnonzero(inc[:, i]).tolist() for i in range(masks.shape[1])]  # Q with i
    sets_carried = [np.flatnonzero(carriers[:, a]).tolist() for a in range(masks.shape[0])]

    def feasible() -> bool:
        return all(n <= r + 1e-9 for n, r in zip(need, room, strict=True))

    check = not masks.all() and target.min() >= 0 and feasible()
    onboard_of = [np.flatnonzero(m).tolist() for m in masks]
    sensors = [np.empty(len(t), dtype=np.int64) for t in times]
    slots = sorted((int(t), a, j) for a, ts in enumerate(times) for j, t in enumerate(ts))
    def move(i: int, by: float) -> None:  # left_i += by, each need[Q] with it
        change = max(left[i] + by, 0.0) - max(left[i], 0.0)
        left[i] += by
        if change:
            for q in sets_of[i]:
                need[q] += change

    for _, a, j in slots:
        # the largest share left first (ties: lowest index; a stable sort)
        order = sorted(onboard_of[a], key=lambda i: -(left[i] / scale[i]))
        for q in sets_carried[a]:
            room[q] -= 1.0
        for i in order:  # the first whose sample keeps the rest feasible
            move(i, -1.0)
            if not check or feasible():
                break
            move(i, 1.0)
        else:
            i = order[0]
            move(i, -1.0)
        sensors[a][j] = i
    return sensors


def uniform_samples(problem: Problem, positions: torch.Tensor) -> torch.Tensor:
    """Evenly spaced measurements with round-robin sensors (module docstring), continued from
    ``problem.past`` in a mission round."""
    S, M, T, _ = positions.shape
    N = problem.n_objectives
    out = np.zeros((S, M, T, N), dtype=bool)
    masks = problem.sensor_mask.cpu().numpy()
    past = None if problem.past is None else \
        np.rint(problem.past.totals[:, :N].detach().cpu().numpy()).astype(np.int64)
    for s in range(S):
        m_real = int(problem.team_sizes[s])
        share = _shares(int(problem.n_samples[s]), m_real)
        times = [np.floor((np.arange(share[a]) + 0.5) * T / share[a]).astype(np.int64)
                 for a in range(m_real)]
        if past is None:
            sensors = [np.flatnonzero(masks[s, a])[np.arange(share[a])
                                                   % np.count_nonzero(masks[s, a])]
                       for a in range(m_real)]
        else:
            sensors = _continued_sensors(masks[s, :m_real], times, past[s])
        for a in range(m_real):
            out[s, a, times[a], sensors[a]] = True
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
    onboard = problem.onboard.cpu()[:, :, None, :]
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
