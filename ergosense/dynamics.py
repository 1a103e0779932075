"""Agent dynamics and the domain boundary (SPEC 3).

Discrete dynamics ``q_{t+1} = q_t + f(q_t, u_t) dt`` for ``t = 0 .. T-2``; positions ``x_t`` for
``t = 0 .. T-1`` with ``x_0`` the setup's start. The control bound ``|u_t| <= u_max`` holds exactly,
by construction: the optimiser works on free parameters ``v`` and

    u = u_max * v / sqrt(1 + |v|^2),    so |u| < u_max for every v.

The dynamics are a replaceable part: anything with ``rollout(start, v, dt, u_max)`` returning
positions and ``controls(v, u_max)`` can be passed to the solver (see :data:`DYNAMICS`).
"""

from __future__ import annotations

import torch


def bounded_controls(v: torch.Tensor, u_max: float) -> torch.Tensor:
    """``u = u_max v / sqrt(1 + |v|^2)``; ``v`` and ``u`` of shape ``(S, M, T-1, 2)``."""
    # |v|^2 as a sum of per-component squares: a reduction over a length-2 last axis is slower
    # than the whole rest of the rollout
    sq = v[..., 0] * v[..., 0]
    for d in range(1, v.shape[-1]):
        sq = torch.addcmul(sq, v[..., d], v[..., d])
    return v * (u_max * torch.rsqrt(1.0 + sq)).unsqueeze(-1)


class SingleIntegrator:
    """``f(q, u) = u``: positions are the running sum of bounded velocities.

    ``rollout(start (S, M, 2), v (S, M, T-1, 2)) -> positions (S, M, T, 2)``.
    """

    name = "single_integrator"

    def controls(self, v: torch.Tensor, u_max: float) -> torch.Tensor:
        return bounded_controls(v, u_max)

    def rollout(self, start: torch.Tensor, v: torch.Tensor, dt: float, u_max: float):
        steps = self.controls(v, u_max) * dt
        return torch.cat([start.unsqueeze(2), start.unsqueeze(2) + steps.cumsum(2)], dim=2)


class DoubleIntegrator:
    """``q = (x, xdot)``, ``f(q, u) = (xdot, u)``: bounded accelerations, starting at rest.

    Semi-implicit Euler: ``xdot_{t+1} = xdot_t + u_t dt``, ``x_{t+1} = x_t + xdot_{t+1} dt``.
    ``rollout(start (S, M, 2), v (S, M, T-1, 2)) -> positions (S, M, T, 2)``.
    """

    name = "double_integrator"

    def controls(self, v: torch.Tensor, u_max: float) -> torch.Tensor:
        return bounded_controls(v, u_max)

    def rollout(self, start: torch.Tensor, v: torch.Tensor, dt: float, u_max: float):
        vel = (self.controls(v, u_max) * dt).cumsum(2)
        steps = vel * dt
        return torch.cat([start.unsqueeze(2), start.unsqueeze(2) + steps.cumsum(2)], dim=2)


DYNAMICS = {"single_integrator": SingleIntegrator, "double_integrator": DoubleIntegrator}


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
    return _BoundaryPenalty.apply(positions, upper, agent_mask)


class _BoundaryPenalty(torch.autograd.Function):
    """:func:`boundary_penalty` with a hand-made backward (2.5x faster than autograd's graph).

    With ``d = x - clamp(x, 0, L)`` (the signed excursion per coordinate; ``d^2 = max(0, -x)^2 +
    max(0, x - L)^2``), ``penalty = sum_{m real, t, d} d^2 / (M_real T)`` and
    ``dpenalty/dx = 2 d / (M_real T)`` on real agents, 0 on padded ones.
    """

    @staticmethod
    def forward(ctx, positions, upper, agent_mask):
        d = positions - torch.minimum(positions.clamp_min(0), upper)
        mask = agent_mask.to(positions.dtype)
        scale = mask / (mask.sum(-1, keepdim=True).clamp_min(1) * positions.shape[2])  # (S, M)
        ctx.save_for_backward(positions, upper, scale)
        # one reduction over the contiguous (T, 2) block per agent, then over the agents
        return ((d * d).sum(dim=(2, 3)) * scale).sum(-1)

    @staticmethod
    def backward(ctx, grad):
        # d recomputed from the positions with differentiable operations, so that the backward
        # itself can be differentiated (Hessian-vector products) when asked with create_graph
        positions, upper, scale = ctx.saved_tensors
        d = positions - torch.minimum(positions.clamp_min(0), upper)
        return d * (2.0 * grad[:, None] * scale)[:, :, None, None], None, None
