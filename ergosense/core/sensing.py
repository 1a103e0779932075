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


def onboard_mask(sensor_mask: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """``(S, M, N)`` bool: agent ``m`` is real and carries sensor ``i``
    (:attr:`~ergosense.core.problem.Problem.onboard`)."""
    return sensor_mask & agent_mask.unsqueeze(-1)


def option_mask(sensor_mask: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """``(S, M, N + 1)`` bool: onboard sensors of real agents, plus the always-open "none"."""
    none = torch.ones_like(sensor_mask[..., :1])
    return torch.cat([onboard_mask(sensor_mask, agent_mask), none], dim=-1)


def channels_first_options(sensor_mask: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """:func:`option_mask` laid out like channels-first logits: ``(S, N + 1, M, 1)``."""
    return option_mask(sensor_mask, agent_mask).transpose(1, 2).unsqueeze(-1)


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
    opts = channels_first_options(sensor_mask, agent_mask)
    return decisions(logits.permute(0, 3, 1, 2), opts, onboard_mask(sensor_mask, agent_mask),
                     temperature, exclusive, all_open=bool(opts.all()))


def decisions(z: torch.Tensor, opts: torch.Tensor, onboard: torch.Tensor, temperature: float,
              exclusive: bool, all_open: bool = False) -> torch.Tensor:
    """:func:`relaxed_decisions` of channels-first logits ``z`` ``(S, N + 1, M, T)``: the
    ``(S, M, T, N)`` view of channels-first memory.

    Args:
        opts: ``(S, N + 1, M, 1)`` open options (:func:`channels_first_options`).
        onboard: ``(S, M, N)`` (:func:`onboard_mask`; read when not ``exclusive``).
        all_open: every option of every agent is open (then the mask is skipped).
    """
    if not exclusive:
        return torch.sigmoid(z.permute(0, 2, 3, 1)[..., :-1] / temperature) * onboard.unsqueeze(2)
    # the softmax runs over dim 1 of the channels-first (S, N + 1, M, T): torch's softmax
    # vectorises along the contiguous inner axis, which the size-(N + 1) option axis is too
    # short for (benchmarks/README.md); the decisions come back as a view of that memory.
    if temperature != 1.0:
        z = z / temperature
    # masked softmax: closed options get exp(-inf) = 0 exactly; "none" is always open, so every
    # row has a finite maximum and the softmax is well defined
    if not all_open:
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
