"""The ergodic metric (paper eq. 2, SPEC 2) and a public scorer for user trajectories."""

from __future__ import annotations

import numpy as np
import torch

from .basis import (
    Domain,
    FourierBasis,
    axis_tables,
    inverse_totals,
    metric_weights_tensor,
    outer_sum_backward,
    outer_sum_forward,
    traced,
)
from .validation import check_maps


def ergodic_metric(c: torch.Tensor, xi: torch.Tensor, metric_weights: torch.Tensor) -> torch.Tensor:
    """``Phi(c, xi) = sum_k Lambda_k (c_k - xi_k)^2`` (paper eq. 2). Lower is better.

    Args:
        c: trajectory coefficients ``(..., K, K)``.
        xi: map coefficients, broadcastable to ``c``.
        metric_weights: ``Lambda_k`` of shape ``(K, K)`` (SPEC 1).
    Returns:
        tensor of shape ``(...)``.
    """
    diff = c - xi
    return (diff * diff * metric_weights).sum(dim=(-2, -1))


def pooled_ergodic_metric(basis: FourierBasis, positions: torch.Tensor, weights: torch.Tensor,
                          xi: torch.Tensor, groups=None, past=None) -> torch.Tensor:
    """``Phi(c(w_c), xi_c)`` for every weight channel ``c``, in one fused autograd step.

    The same numbers as ``ergodic_metric(basis.trajectory_coefficients(positions, w), xi,
    Lambda)`` (SPEC 2, paper eq. 2), with the normalisation ``c = R / sum w`` (``c = 0`` where a
    channel has no weight) and the metric folded into the contraction's hand-made backward:

        dPhi/dR = 2 Lambda (c - xi) / sum w,
        dPhi/dw[c, p] = sum_k dPhi/dR_k F_k(x_p) - sum_k 2 Lambda_k (c_k - xi_k) c_k / sum w,

    the second term being the derivative through the normaliser ``sum_p w[c, p]``.

    ``groups`` (``(C,)`` ints, default one group per channel) lets channels share a normaliser:
    ``c_c = R_c / Z_{g(c)}`` with ``Z_g = sum_{c' in g} sum_p w[c', p]`` (the paper's eq. 8
    pools the sensors' decisions this way, SPEC 5); then the normaliser term of ``dPhi/dw[c', p]``
    is ``- sum_{c in g(c')} sum_k 2 Lambda_k (c_k - xi_k) c_k / Z_{g(c')}``.

    ``past`` (a :class:`~ergosense.core.problem.PastStatistics`: constant sums ``raw`` ``(S, C, K,
    K)`` and ``totals`` ``(S, C)`` of an executed part) makes the statistics cover it too,
    ``c = (R + raw) / (sum w + totals)``; the derivatives keep the form above with that ``c`` and
    normaliser.

    Args:
        positions: ``(S, M, T, 2)``.
        weights: ``(S, C, M, T)`` non-negative, channels first.
        xi: ``(S, C, K, K)`` target coefficients (differentiable too, ``dPhi/dxi = -2 Lambda
            (c - xi)``).
    Returns:
        ``(S, C)``, in the promoted dtype of the three inputs (as autograd's type promotion
        would give).
    """
    dtype = torch.promote_types(torch.promote_types(positions.dtype, weights.dtype), xi.dtype)
    tables = axis_tables(basis.K, basis.domain.lengths, dtype, positions.device)
    weights_k = metric_weights_tensor(basis.K, dtype, positions.device)
    pool = None if groups is None else group_pool(groups, weights.shape[1], dtype,
                                                  positions.device)
    past_raw, past_totals = (None, None) if past is None else (past.raw, past.totals)
    return pooled_metric(positions, weights, xi, weights_k, tables, pool, past_raw, past_totals)


def group_pool(groups, C: int, dtype, device) -> torch.Tensor:
    """``(C, C)`` ``pool[c, c'] = 1`` where channels ``c`` and ``c'`` share a normaliser."""
    g = torch.as_tensor(groups, device=device)
    if g.shape != (C,):
        raise ValueError(f"groups must have shape ({C},), got {tuple(g.shape)}")
    return (g[:, None] == g[None, :]).to(dtype)


def pooled_metric(positions: torch.Tensor, weights: torch.Tensor, xi: torch.Tensor,
                  metric_weights: torch.Tensor, tables: tuple, pool: torch.Tensor | None = None,
                  past_raw: torch.Tensor | None = None,
                  past_totals: torch.Tensor | None = None) -> torch.Tensor:
    """:func:`pooled_ergodic_metric` on explicit tensors (what the solver's objectives call).

    Args:
        positions: ``(S, M, T, 2)``; weights: ``(S, C, M, T)``; xi: ``(S, C, K, K)``.
        metric_weights: ``(K, K)`` ``Lambda_k``; tables: :func:`~ergosense.core.basis.axis_tables`.
        pool: ``(C, C)`` shared normalisers (:func:`group_pool`) or ``None``.
        past_raw, past_totals: ``(S, C, K, K)`` / ``(S, C)`` executed sums, or ``None``.
    Returns:
        ``(S, C)``.
    """
    S, M, T, _ = positions.shape
    C = weights.shape[1]
    K = metric_weights.shape[-1]
    if weights.shape != (S, C, M, T):
        raise ValueError(f"weights must have shape {(S, C, M, T)}, got {tuple(weights.shape)}")
    dtype = torch.promote_types(torch.promote_types(positions.dtype, weights.dtype), xi.dtype)
    positions, weights, xi = positions.to(dtype), weights.to(dtype), xi.to(dtype)
    if past_raw is not None:
        past_raw, past_totals = past_raw.to(dtype), past_totals.to(dtype)
        if past_raw.shape != (S, C, K, K) or past_totals.shape != (S, C):
            raise ValueError(f"past statistics must have shapes {(S, C, K, K)} and "
                             f"{(S, C)}, got {tuple(past_raw.shape)} and "
                             f"{tuple(past_totals.shape)}")
    args = (positions[..., 0].reshape(S, M * T), positions[..., 1].reshape(S, M * T),
            weights.reshape(S, C, M * T), xi, metric_weights.to(dtype), pool, past_raw, past_totals,
            *tables)
    return _TraceablePooledMetric.apply(*args)[0] if traced() else _PooledMetric.apply(*args)


def _metric_forward(x1, x2, w, xi, weights_k, pool, past_raw, past_totals, tables):
    """``phi (S, C)`` and what the backward reads: ``(c, Lambda (c - xi), 1 / Z, outer-sum
    intermediates)`` (:func:`pooled_ergodic_metric`'s formulas)."""
    raw, saved = outer_sum_forward(x1, x2, w, tables)
    if past_raw is None and pool is None:
        inv = inverse_totals(w)
    else:
        totals = w.sum(-1)
        if past_raw is not None:  # the executed part of a mission
            raw = raw + past_raw
            totals = totals + past_totals
        if pool is not None:  # shared normalisers: Z_c = sum over the channels of c's group
            totals = totals @ pool
        inv = inverse_totals(totals.unsqueeze(-1))
    c = raw * inv[..., None, None]
    weighted = (c - xi).mul_(weights_k)  # Lambda (c - xi)
    phi = (weighted * (c - xi)).sum(dim=(-2, -1))
    return phi, (c, weighted, inv, *saved)


def _metric_backward(saved, pool, grad, needs):
    """``(dx1, dx2, dw, dxi)`` of :func:`_metric_forward` for ``grad = dL/dphi`` ``(S, C)``;
    ``needs``: which of ``(x1, x2, w, xi)`` need one (``None`` elsewhere)."""
    c, weighted, inv, *outer = saved
    dc = weighted * (2.0 * grad)[..., None, None]  # dL/dc
    gx1, gx2, gw = outer_sum_backward(outer, dc * inv[..., None, None], needs[:3])
    if needs[2]:
        through_norm = (dc * c).sum(dim=(-2, -1)) * inv  # (S, C)
        if pool is not None:
            through_norm = through_norm @ pool
        gw = gw - through_norm.unsqueeze(-1)
    return gx1, gx2, gw, (-dc if needs[3] else None)


class _PooledMetric(torch.autograd.Function):
    """The fused metric with its hand-made backward (:func:`_metric_forward`,
    :func:`_metric_backward`), for eager autograd."""

    @staticmethod
    def forward(ctx, x1, x2, w, xi, weights_k, pool, past_raw, past_totals, *tables):
        phi, saved = _metric_forward(x1, x2, w, xi, weights_k, pool, past_raw, past_totals, tables)
        ctx.pool = pool
        ctx.save_for_backward(*saved)
        return phi

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        grads = _metric_backward(ctx.saved_tensors, ctx.pool, grad, ctx.needs_input_grad[:4])
        return grads + (None,) * 8  # Lambda, pool, past and the 4 axis tables


class _TraceablePooledMetric(torch.autograd.Function):
    """The same metric and backward in ``setup_context`` style, which ``torch.func``
    transforms and ``torch.compile`` trace (the backward's inputs are extra, non-differentiable
    outputs; the eager class avoids their per-call cost)."""

    @staticmethod
    def forward(x1, x2, w, xi, weights_k, pool, past_raw, past_totals, *tables):
        phi, (c, weighted, inv, _, *outer) = _metric_forward(x1, x2, w, xi, weights_k, pool,
                                                             past_raw, past_totals, tables)
        # the weights themselves are an input (the saved[3] is ``w`` or its contiguous copy)
        return (phi, c, weighted, inv, *outer)

    @staticmethod
    def setup_context(ctx, inputs, output):
        _, c, weighted, inv, *outer = output
        ctx.has_pool = inputs[5] is not None
        ctx.save_for_backward(inputs[5], c, weighted, inv, inputs[2], *outer)
        ctx.mark_non_differentiable(c, weighted, inv, *outer)

    @staticmethod
    def backward(ctx, grad, *unused):
        pool, *saved = ctx.saved_tensors
        grads = _metric_backward(saved, pool if ctx.has_pool else None, grad,
                                 ctx.needs_input_grad[:4])
        return grads + (None,) * 8


def score_trajectory(
    points,
    map_grid,
    *,
    domain: Domain | tuple[float, float] = (1.0, 1.0),
    K: int = 10,
    weights=None,
) -> float:
    """Ergodic metric of given points against a map, for scoring one's own trajectories.

    ``Phi(c(w), xi)`` with ``c_k(w) = sum_p w_p F_k(x_p) / sum_p w_p`` (SPEC 2) and ``xi`` the
    coefficients of ``map_grid`` normalised to a density (SPEC 1). Computed in float64.

    Args:
        points: ``(P, 2)`` positions (a team's positions flattened over agents and time are
            pooled exactly as in SPEC 2). A point outside the domain is scored as
            :func:`~ergosense.core.evaluate.evaluate` scores a plan's excursions: the cosine
            basis is even about each side, so it counts as its mirror image inside.
        map_grid: ``(G1, G2)`` non-negative map, ``[i, j]`` at cell centre
            ``((i + 0.5) L1 / G1, (j + 0.5) L2 / G2)``.
        domain: a :class:`Domain` or ``(L1, L2)``.
        K: wave numbers per axis.
        weights: optional ``(P,)`` non-negative per-point weights (default 1).
    Returns:
        the metric as a float (``sum_k Lambda_k xi_k^2`` if all weights are zero).
    """
    if not isinstance(domain, Domain):
        domain = Domain(*domain)
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"points must have shape (P, 2) with P >= 1, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points contain NaN/inf; expected finite positions")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(pts),):
        raise ValueError(f"weights must have shape ({len(pts)},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    grid = check_maps(map_grid, name="map_grid")
    if grid.ndim != 2:
        raise ValueError(f"map_grid must be one map of shape (G1, G2), got shape {grid.shape}")
    basis = FourierBasis(K, domain)
    xi = torch.as_tensor(basis.map_coefficients(grid))
    pos = torch.as_tensor(pts).reshape(1, 1, -1, 2)
    c = basis.trajectory_coefficients(pos, torch.as_tensor(w).reshape(1, 1, -1, 1))[0, 0]
    return float(ergodic_metric(c, xi, basis.metric_weights()))
