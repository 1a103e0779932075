"""The ergodic metric (paper eq. 2, SPEC 2) and a public scorer for user trajectories."""

from __future__ import annotations

import numpy as np
import torch

from .basis import Domain, FourierBasis


def ergodic_metric(c: torch.Tensor, xi: torch.Tensor, lam: torch.Tensor) -> torch.Tensor:
    """``Phi(c, xi) = sum_k Lambda_k (c_k - xi_k)^2`` (paper eq. 2). Lower is better.

    Args:
        c: trajectory coefficients ``(..., K, K)``.
        xi: map coefficients, broadcastable to ``c``.
        lam: ``Lambda_k`` of shape ``(K, K)``.
    Returns:
        tensor of shape ``(...)``.
    """
    diff = c - xi
    return (diff * diff * lam).sum(dim=(-2, -1))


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
        points: ``(P, 2)`` positions in the domain (a team's positions flattened over agents and
            time are pooled exactly as in SPEC 2).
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
    basis = FourierBasis(K, domain)
    xi = torch.as_tensor(basis.map_coefficients(map_grid))
    pos = torch.as_tensor(pts).reshape(1, 1, -1, 2)
    c = basis.trajectory_coefficients(pos, torch.as_tensor(w).reshape(1, 1, -1, 1))[0, 0]
    return float(ergodic_metric(c, xi, basis.weights()))
