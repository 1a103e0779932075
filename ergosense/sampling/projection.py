"""Top-``lambda`` projection of relaxed decisions to exactly ``n`` binary samples (SPEC 4).

Projection keeps exactly ``n`` ones per setup, at most one sensor per agent and time, only onboard
sensors; the split over sensors is the allocation's (:mod:`ergosense.sampling.quotas`):

- ``free``: for each (agent, time) take its largest onboard ``lambda``; keep the ``n`` (agent,
  time) slots with the largest such values (ties to the lower index).
- ``equal`` / ``weights``: (agent, time, sensor) triples are accepted greedily in decreasing
  ``lambda`` while the slot is free and the sensor's quota is open. If that misses a quota that
  some assignment meets (checked by Hall's condition), the projection is solved exactly as an
  assignment of quota units to slots maximising the total ``lambda``
  (``scipy.optimize.linear_sum_assignment``); if no assignment meets the quotas (a sensor's
  carriers have too few slots), the remaining samples go to the best free slots regardless of
  sensor, so the total is always exactly ``n``.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.sensing import onboard_mask
from .quotas import ALLOCATIONS, assign_quotas, quotas, quotas_feasible


def project(
    scores: torch.Tensor, sensor_mask: torch.Tensor, agent_mask: torch.Tensor, n: torch.Tensor,
    allocation: str = "free", weights: torch.Tensor | None = None, exclusive: bool = True,
) -> torch.Tensor:
    """Binary decisions ``(S, M, T, N)`` with exactly ``n[s]`` ones (module docstring).

    Args:
        scores: ``(S, M, T, N)`` what the projection ranks: the relaxed decisions ``lambda``,
            or any other scores (larger is preferred).
        sensor_mask: ``(S, M, N)`` bool; agent_mask: ``(S, M)`` bool; n: ``(S,)`` counts.
        allocation: ``free``, ``equal`` or ``weights``; weights: ``(S, N)`` for ``weights``.
        exclusive: one sensor per agent and time (default); ``False`` lets a slot hold several
            sensors' samples (then ``n`` may reach ``M T N_onboard``).
    """
    if allocation not in ALLOCATIONS:
        raise ValueError(f"unknown allocation {allocation!r}; expected one of {list(ALLOCATIONS)}")
    S, M, T, N = scores.shape
    onboard_t = onboard_mask(sensor_mask, agent_mask)
    capacity = agent_mask.sum(-1) * T if exclusive else onboard_t.sum(dim=(1, 2)) * T
    if torch.any(n > capacity) or torch.any(n < 0):
        limit = "team size * T" if exclusive else "onboard sensors * T"
        raise ValueError(f"sample counts must lie in [0, {limit}]")
    score = scores.detach().double().cpu().numpy()
    onboard = onboard_t.cpu().numpy()  # (S, M, N)
    score = np.where(onboard[:, :, None, :], score, -np.inf)
    counts = n.cpu().numpy()
    q = quotas(counts, onboard, agent_mask.cpu().numpy(), allocation,
               None if weights is None else weights.detach().cpu().numpy())
    out = np.zeros((S, M, T, N), dtype=bool)
    for s in range(S):
        one = project_one if exclusive else project_one_shared
        out[s] = one(score[s], int(counts[s]), None if q is None else q[s])
    return torch.as_tensor(out, device=scores.device)



def project_one(score: np.ndarray, n: int, quota: np.ndarray | None) -> np.ndarray:
    """One setup: ``score`` ``(M, T, N)`` with ``-inf`` off-board; returns bool ``(M, T, N)``."""
    M, T, N = score.shape
    out = np.zeros((M, T, N), dtype=bool)
    best = score.max(-1)  # (M, T); -inf for padded agents
    which = score.argmax(-1)
    if quota is None:
        flat = np.argsort(-best.reshape(-1), kind="stable")[:n]
        m, t = np.unravel_index(flat, (M, T))
        out[m, t, which[m, t]] = True
        return out
    left = quota.astype(np.int64).copy()
    free = np.ones((M, T), dtype=bool)
    taken = 0
    order = np.argsort(-score.reshape(-1), kind="stable")
    for f in order:
        if taken == n:
            break
        m, rem = divmod(int(f), T * N)
        t, i = divmod(rem, N)
        if not np.isfinite(score[m, t, i]):
            break
        if free[m, t] and left[i] > 0:
            out[m, t, i] = True
            free[m, t] = False
            left[i] -= 1
            taken += 1
    if taken < n and quota.sum() == n and quotas_feasible(np.isfinite(score).any(1), T, quota):
        # first come, first served missed a quota that some assignment meets (a high-lambda
        # sample took the only slot another sensor could use): solve it as an assignment
        return assign_quotas(score, quota)
    if taken < n:  # a quota cannot be met: fill from the best free slots
        rest = np.where(free, best, -np.inf).reshape(-1)
        flat = np.argsort(-rest, kind="stable")[: n - taken]
        m, t = np.unravel_index(flat, (M, T))
        out[m, t, which[m, t]] = True
    return out



def project_one_shared(score: np.ndarray, n: int, quota: np.ndarray | None) -> np.ndarray:
    """Non-exclusive projection: the ``n`` best (agent, time, sensor) triples, per-sensor quotas
    met first where given (then the best remaining triples); ``score`` ``(M, T, N)``."""
    M, T, N = score.shape
    flat = score.reshape(-1)
    out = np.zeros(flat.shape, dtype=bool)
    if quota is not None:
        sensor = np.arange(flat.size) % N
        for i in range(N):
            cand = np.flatnonzero((sensor == i) & np.isfinite(flat))
            take = cand[np.argsort(-flat[cand], kind="stable")[: int(quota[i])]]
            out[take] = True
    rest = np.where(out | ~np.isfinite(flat), -np.inf, flat)
    missing = n - int(out.sum())
    if missing > 0:
        out[np.argsort(-rest, kind="stable")[:missing]] = True
    return out.reshape(M, T, N)

