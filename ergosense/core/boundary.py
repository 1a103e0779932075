"""The domain boundary: excursion outside the box and the smooth penalty that keeps agents in
(SPEC 3).

Agents should stay in ``X = [0, L1] x [0, L2]``; the objectives add ``boundary_weight *
boundary_penalty`` and every result reports the largest excursion.
"""

from __future__ import annotations

import torch


def excursion(positions: torch.Tensor, lengths: tuple[float, float]) -> torch.Tensor:
    """Distance outside the box per point, ``|max(0, -x) + max(0, x - L)|``, shape ``(S, M, T)``."""
    upper = torch.as_tensor(lengths, dtype=positions.dtype, device=positions.device)
    out = torch.relu(-positions) + torch.relu(positions - upper)
    return torch.linalg.vector_norm(out, dim=-1)


def boundary_penalty(
    positions: torch.Tensor, lengths: tuple[float, float], agent_mask: torch.Tensor
) -> torch.Tensor:
    """Smooth barrier ``sum_{m,t} excursion(x[m,t])^2 / (M_real T)`` per setup, shape ``(S,)``.

    Per coordinate at most one of ``max(0, -x)`` and ``max(0, x - L)`` is non-zero, so the squared
    excursion is ``sum_d max(0, -x_d)^2 + max(0, x_d - L_d)^2``.

    Args:
        positions: ``(S, M, T, 2)``.
        agent_mask: ``(S, M)`` bool, padded agents excluded.
    """
    upper = torch.as_tensor(lengths, dtype=positions.dtype, device=positions.device)
    return _BoundaryPenalty.apply(positions, upper, agent_mask)[0]


class _BoundaryPenalty(torch.autograd.Function):
    """:func:`boundary_penalty` with a hand-made backward (cheaper than autograd's graph;
    ``setup_context`` style, so ``torch.func`` and ``torch.compile`` trace it).

    With ``d = x - clamp(x, 0, L)`` (the signed excursion per coordinate; ``d^2 = max(0, -x)^2 +
    max(0, x - L)^2``), ``penalty = sum_{m real, t, d} d^2 / (M_real T)`` and
    ``dpenalty/dx = 2 d / (M_real T)`` on real agents, 0 on padded ones.
    """

    @staticmethod
    def forward(positions, upper, agent_mask):
        d = positions - torch.minimum(positions.clamp_min(0), upper)
        mask = agent_mask.to(positions.dtype)
        scale = mask / (mask.sum(-1, keepdim=True).clamp_min(1) * positions.shape[2])  # (S, M)
        # one reduction over the contiguous (T, 2) block per agent, then over the agents
        return ((d * d).sum(dim=(2, 3)) * scale).sum(-1), scale

    @staticmethod
    def setup_context(ctx, inputs, output):
        positions, upper, _ = inputs
        ctx.save_for_backward(positions, upper, output[1])
        ctx.mark_non_differentiable(output[1])

    @staticmethod
    def backward(ctx, grad, _):
        # d recomputed from the positions with differentiable operations, so that the backward
        # itself can be differentiated (Hessian-vector products) when asked with create_graph
        positions, upper, scale = ctx.saved_tensors
        d = positions - torch.minimum(positions.clamp_min(0), upper)
        return d * (2.0 * grad[:, None] * scale)[:, :, None, None], None, None
