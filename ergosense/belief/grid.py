"""The belief's grid: cell centres and the prior map's value at a point (nearest cell, the
engine's one cell rule, or bilinear)."""

from __future__ import annotations

import torch

from ..core.basis import Domain
from ..core.validation import check_choice, check_lengths
from .checks import INTERPOLATIONS, check_points


def grid_centres(grid, lengths=(1.0, 1.0), *, dtype=torch.float64, device="cpu"):
    """Cell centres ``(x1 (G1,), x2 (G2,))``, ``x_d[i] = (i + 0.5) L_d / G_d``."""
    g1, g2 = (int(g) for g in grid)
    L1, L2 = check_lengths(lengths)
    return (
        (torch.arange(g1, dtype=dtype, device=device) + 0.5) * (L1 / g1),
        (torch.arange(g2, dtype=dtype, device=device) + 0.5) * (L2 / g2),
    )


def lookup_map(maps: torch.Tensor, x: torch.Tensor, lengths=(1.0, 1.0),
               interpolation: str = "nearest") -> torch.Tensor:
    """Values of grid maps at points: ``m_b(x_{b,p})``.

    ``"nearest"``: the map at the cell containing the point,
    :meth:`ergosense.core.basis.Domain.cell_index` (a point on an inner cell edge belongs to the
    upper cell). ``"bilinear"``: bilinear
    interpolation between the four surrounding cell centres, the coordinate clamped to the
    outermost centres.

    Args:
        maps: ``(B, G1, G2)``.
        x: ``(B, P, 2)`` points in the box.
        lengths: ``(L1, L2)``.
        interpolation: ``"nearest"`` or ``"bilinear"``.

    Returns:
        ``(B, P)``, the dtype of ``maps``.
    """
    check_choice(interpolation, INTERPOLATIONS, name="interpolation")
    lengths = check_lengths(lengths)
    if maps.ndim != 3:
        raise ValueError(f"maps must have shape (B, G1, G2), got {tuple(maps.shape)}")
    B, G1, G2 = maps.shape
    x = check_points(x, B, "x")
    flat = maps.reshape(B, G1 * G2)
    if interpolation == "nearest":  # the cell rule of the whole engine
        return torch.gather(flat, 1, Domain(*lengths).cell_index(x.to(maps.dtype), (G1, G2)))
    u = x[..., 0].to(maps.dtype) * (G1 / lengths[0])
    v = x[..., 1].to(maps.dtype) * (G2 / lengths[1])
    u = (u - 0.5).clamp(0.0, G1 - 1.0)
    v = (v - 0.5).clamp(0.0, G2 - 1.0)
    i0 = u.floor().long().clamp_(max=G1 - 2)
    j0 = v.floor().long().clamp_(max=G2 - 2)
    a, c = u - i0, v - j0

    def at(di, dj):
        return torch.gather(flat, 1, (i0 + di) * G2 + (j0 + dj))

    return (1 - a) * ((1 - c) * at(0, 0) + c * at(0, 1)) + a * ((1 - c) * at(1, 0) + c * at(1, 1))
