"""Relaxed sensing decisions ``lambda[m, t, i]`` (SPEC 4).

Relaxed decisions are a softmax, per agent and time, over the agent's onboard sensors plus a
"no measurement" option,

    lambda[s, m, t, :] = softmax(z[s, m, t, :] masked to onboard sensors + none)[:N],

so ``0 <= lambda <= 1`` and ``sum_i lambda[m, t, i] <= 1`` hold by construction, a sensor an agent
does not carry has ``lambda = 0`` exactly (its logit is ``-inf``), and a padded agent has only the
"none" option, hence ``lambda = 0`` everywhere. Turning relaxed decisions into binary samples is
the job of :mod:`ergosense.sampling`.
"""

from __future__ import annotations

import math

import torch


def option_mask(sensor_mask: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """``(S, M, N + 1)`` bool: onboard sensors of real agents, plus the always-open "none"."""
    none = torch.ones_like(sensor_mask[..., :1])
    return torch.cat([sensor_mask & agent_mask.unsqueeze(-1), none], dim=-1)


def relaxed_decisions(
    logits: torch.Tensor, sensor_mask: torch.Tensor, agent_mask: torch.Tensor,
    temperature: float = 1.0, exclusive: bool = True,
) -> torch.Tensor:
    """Relaxed ``lambda`` ``(S, M, T, N)`` from logits ``(S, M, T, N + 1)`` (module docstring).

    With ``exclusive=True`` the result is a view of channels-first memory ``(S, N, M, T)``
    (not contiguous; ``.contiguous()`` gives a standard-layout copy).

    ``exclusive=False`` relaxes the one-sensor-at-a-time constraint (an agent may measure with
    several sensors at once): ``lambda_i = sigmoid(z_i)`` independently per onboard sensor, exact 0
    for absent sensors and padded agents; the "none" logit is unused.
    """
    if not exclusive:
        onboard = (sensor_mask & agent_mask.unsqueeze(-1)).unsqueeze(2)
        return torch.sigmoid(logits[..., :-1] / temperature) * onboard
    # the softmax runs over dim 1 of the channels-first view (S, N + 1, M, T): torch's softmax
    # vectorises along the contiguous inner axis, which the size-(N + 1) option axis is too
    # short for (benchmarks/README.md). Logits stored channels-first (a permuted view of a
    # contiguous (S, N + 1, M, T), as the solver keeps them) are used without a copy, and the
    # decisions
    # come back as a view of channels-first memory.
    opts = option_mask(sensor_mask, agent_mask).transpose(1, 2).unsqueeze(-1)  # (S, N+1, M, 1)
    z = logits.permute(0, 3, 1, 2)
    if temperature != 1.0:
        z = z / temperature
    # masked softmax: closed options get exp(-inf) = 0 exactly; "none" is always open, so every
    # row has a finite maximum and the softmax is well defined (no mask needed if all are open)
    if not bool(opts.all()):
        z = torch.where(opts, z, -math.inf)
    lam = torch.softmax(z, dim=1)[:, :-1]
    return lam.permute(0, 2, 3, 1)


def initial_logits(
    budget: torch.Tensor, sensor_mask: torch.Tensor, T: int, generator_seeds, noise: float,
    dtype=torch.float32, device="cpu", exclusive: bool = True,
) -> torch.Tensor:
    """Logits whose decisions measure with probability ``b`` split equally over onboard sensors.

    ``z_none = log(1 - b)``, ``z_i = log(b / n_onboard) + noise * N(0, 1)``, the noise drawn
    from each setup's own seed (non-exclusive: ``z_i = logit(b / n_onboard) + noise``).
    Returns ``(S, M, T, N + 1)``.
    """
    S, M, N = sensor_mask.shape
    b = budget.double().clamp(1e-6, 1 - 1e-6).view(S, 1, 1, 1)
    count = sensor_mask.sum(-1).clamp_min(1).double().view(S, M, 1, 1).cpu()
    p = (b.cpu() / count).clamp(1e-6, 1 - 1e-6)
    base = (torch.log(p) if exclusive else torch.logit(p)).expand(S, M, T, N)
    none = torch.log(1 - b.cpu()).expand(S, M, T, 1)
    eps = []
    for seed in generator_seeds:
        g = torch.Generator().manual_seed(int(seed))
        # one draw per agent, so that padding a team does not change its draws
        eps.append(torch.stack([torch.randn(T, N, generator=g, dtype=torch.float64)
                                for _ in range(M)]))
    eps = torch.stack(eps)
    z = torch.cat([base + noise * eps, none], dim=-1)
    return z.to(dtype=dtype, device=device)
