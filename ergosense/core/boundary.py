"""The domain boundary: excursion outside the box and the smooth penalty that keeps agents in
(SPEC 3).

Agents should stay in ``X = [0, L1] x [0, L2]``; the objectives add ``boundary_weight *
boundary_penalty`` and every result reports the largest excursion.
"""

from __future__ import annotations

import torch

from .metric import traced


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
    fn = _TraceableBoundaryPenalty if traced() else _BoundaryPenalty
    return fn.apply(positions, upper, agent_mask)


def _scale(agent_mask: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
    """``(S, M)`` ``1 / (M_real T)`` on real agents, 0 on padded ones."""
    mask = agent_mask.to(positions.dtype)
    return mask / (mask.sum(-1, keepdim=True).clamp_min(1) * positions.shape[2])


def _penalty(positions, upper, scale):
    d = positions - torch.minimum(positions.clamp_min(0), upper)
    # one reduction over the contiguous (T, 2) block per agent, then over the agents
    return ((d * d).sum(dim=(2, 3)) * scale).sum(-1)


def _penalty_grad(positions, upper, scale, grad):
    # d recomputed from the positions with differentiable operations, so that the backward
    # itself can be differentiated (Hessian-vector products) when asked with create_graph
    d = positions - torch.minimum(positions.clamp_min(0), upper)
    return d * (2.0 * grad[:, None] * scale)[:, :, None, None]


class _BoundaryPenalty(torch.autograd.Function):
    """:func:`boundary_penalty` with a hand-made backward (cheaper than autograd's graph).

    With ``d = x - clamp(x, 0, L)`` (the signed excursion per coordinate; ``d^2 = max(0, -x)^2 +
    max(0, x - L)^2``), ``penalty = sum_{m real, t, d} d^2 / (M_real T)`` and
    ``dpenalty/dx = 2 d / (M_real T)`` on real agents, 0 on padded ones.
    """

    @staticmethod
    def forward(ctx, positions, upper, agent_mask):
        scale = _scale(agent_mask, positions)
        ctx.save_for_backward(positions, upper, scale)
        return _penalty(positions, upper, scale)

    @staticmethod
    def backward(ctx, grad):
        return _penalty_grad(*ctx.saved_tensors, grad), None, None


class _TraceableBoundaryPenalty(torch.autograd.Function):
    """The same in ``setup_context`` style (``torch.func`` transforms, ``torch.compile``)."""

    @staticmethod
    def forward(positions, upper, agent_mask):
        return _penalty(positions, upper, _scale(agent_mask, positions))

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(*inputs)

    @staticmethod
    def backward(ctx, grad):
        positions, upper, agent_mask = ctx.saved_tensors
        return _penalty_grad(positions, upper, _scale(agent_mask, positions), grad), None, None
