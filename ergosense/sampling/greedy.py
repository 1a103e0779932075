"""Greedy sample selection along a fixed trajectory.

Given positions ``x`` ``(S, M, T, 2)``, choose exactly ``n`` (agent, time, sensor) samples one at a
time, each time the one that most decreases the total coverage ``sum_i Phi(c(lambda_i), xi_i)``
(SPEC 2, the quantity every method is evaluated on), honouring the sensor masks, padded agents,
optional per-sensor quotas and (by default) one sensor per agent and time.

Adding point ``p`` to sensor ``i``, which has ``n_i`` samples with basis sum ``A_i``, gives
``c'_i = (A_i + F(x_p)) / a`` with ``a = n_i + 1``, so with ``B_i = A_i / a - xi_i``

    Phi(c'_i) = sum_k Lambda_k B_ik^2 + (2 / a) sum_k Lambda_k B_ik F_k(x_p)
                + (1 / a^2) sum_k Lambda_k F_k(x_p)^2,

and the change for every candidate of every setup is one batched matrix product per step. The
first sample of a sensor replaces ``c = 0`` (metric ``sum_k Lambda_k xi_k^2``). Ties go to the
lowest (agent, time, sensor) index. A mission's executed samples (``problem.past``) start the
sums ``A_i`` and counts ``n_i``. Memory: ``S * M * T * K^2`` basis values.
"""

from __future__ import annotations

import torch

from ..core.basis import cosine_table
from ..core.problem import Problem
from .quotas import quotas as sensor_quotas


def greedy_samples(problem: Problem, positions: torch.Tensor, allocation: str = "free"
                   ) -> torch.Tensor:
    """Binary samples ``(S, M, T, N)`` chosen greedily along ``positions`` (module docstring).

    Args:
        positions: ``(S, M, T, 2)``.
        allocation: ``free`` (the greedy choice decides the split), or ``equal``/``weights``
            quotas as in :func:`ergosense.sampling.quotas.quotas`; a quota that cannot be met is
            dropped for the remaining samples.
    """
    S, M, T, _ = positions.shape
    N, K = problem.n_objectives, problem.basis.K
    P = M * T
    dtype = torch.float64
    x = positions.detach().to(dtype)
    L1, L2 = problem.domain.lengths
    fx = cosine_table(x[..., 0], K, L1).reshape(S, P, K)
    fy = cosine_table(x[..., 1], K, L2).reshape(S, P, K)
    H = (fx.unsqueeze(-1) * fy.unsqueeze(-2)).reshape(S, P, K * K)  # F_k(x_p)
    Lambda = problem.basis.metric_weights(dtype=dtype, device=x.device).reshape(K * K)
    xi = problem.xi.to(dtype).reshape(S, N, K * K)
    h2 = (H * H) @ Lambda  # (S, P)
    onboard = problem.onboard  # (S, M, N)
    valid = onboard.unsqueeze(2).expand(S, M, T, N).reshape(S, P, N)
    n = problem.n_samples.to(x.device)
    q = sensor_quotas(n.cpu().numpy(), onboard.cpu().numpy(), problem.agent_mask.cpu().numpy(),
                      allocation, problem.combine_weights.detach().cpu().numpy())
    quota = None if q is None else torch.as_tensor(q, device=x.device)

    A = torch.zeros(S, N, K * K, dtype=dtype, device=x.device)
    count = torch.zeros(S, N, dtype=dtype, device=x.device)
    if problem.past is not None:  # a mission's executed samples count towards the statistics
        A = problem.past.raw[:, :N].reshape(S, N, K * K).to(dtype).clone()
        count = problem.past.totals[:, :N].to(dtype).clone()
    before = count.clone()
    chosen = torch.zeros(S, P, N, dtype=torch.bool, device=x.device)
    rows = torch.arange(S, device=x.device)
    for step in range(int(n.max())):
        active = step < n
        a = count + 1
        B = A / a.unsqueeze(-1) - xi
        mean = A / count.clamp_min(1).unsqueeze(-1)
        current = torch.where((count > 0).unsqueeze(-1), mean, 0.0) - xi
        old = (current * current * Lambda).sum(-1)  # (S, N)
        base = (B * B * Lambda).sum(-1)
        cross = torch.bmm(H, (B * Lambda).transpose(1, 2))  # (S, P, N)
        delta = (base - old).unsqueeze(1) + 2 * cross / a.unsqueeze(1) + (
            h2.unsqueeze(-1) / (a * a).unsqueeze(1)
        )
        free = valid & ~chosen
        if problem.one_sensor_at_a_time:
            free &= ~chosen.any(-1, keepdim=True)
        open_q = free if quota is None else free & (count - before < quota).unsqueeze(1)
        pick = _argmin(torch.where(open_q, delta, torch.inf))
        if quota is not None:  # a setup whose quotas cannot be met takes the best free slot
            stuck = ~open_q.flatten(1).any(1)
            if bool(stuck.any()):
                pick = torch.where(stuck, _argmin(torch.where(free, delta, torch.inf)), pick)
        p, i = pick // N, pick % N
        take = active & free.flatten(1)[rows, pick]
        s = rows[take]
        chosen[s, p[take], i[take]] = True
        A[s, i[take]] += H[s, p[take]]
        count[s, i[take]] += 1
    return chosen.reshape(S, M, T, N).to(positions.device)


def _argmin(values: torch.Tensor) -> torch.Tensor:
    """Index of the smallest value per setup over ``(P, N)``, lowest index on ties."""
    flat = values.flatten(1)
    best = flat.min(dim=1, keepdim=True).values
    hits = (flat == best) & torch.isfinite(flat)
    idx = torch.arange(flat.shape[1], device=flat.device).expand_as(flat)
    return torch.where(hits, idx, flat.shape[1]).min(dim=1).values.clamp_max(flat.shape[1] - 1)

