"""Domain and cosine Fourier basis of the ergodic metric (SPEC 1).

The search domain is the box ``X = [0, L1] x [0, L2]``. For wave numbers ``k = (k1, k2)`` with
``0 <= k_d < K`` the basis functions are

    F_k(x) = prod_d cos(k_d pi x_d / L_d) / h_k,
    h_k    = sqrt(prod_d L_d * (1 if k_d == 0 else 1/2)),

so that ``F_k`` has unit L2 norm over ``X``. Both ``F_k`` and ``h_k`` factor over the axes, which is
why every coefficient here is computed from one 1-D cosine table per axis,

    F_k(x) = f_{k1}(x_1) g_{k2}(x_2),   f_{k}(x_1) = cos(k pi x_1 / L1) / h_{1,k},

and combined by a matrix product, never by a loop over ``k``.

Grid convention (used everywhere in ergosense): a map is an array ``phi[i, j]`` of shape
``(G1, G2)`` whose cell ``[i, j]`` is centred at ``((i + 0.5) L1 / G1, (j + 0.5) L2 / G2)``:
axis 0 runs along ``x_1`` and axis 1 along ``x_2`` (``indexing="ij"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .validation import check_maps, check_positive, check_positive_int


@dataclass(frozen=True)
class Domain:
    """The box ``[0, L1] x [0, L2]`` (SPEC 1); default the unit square."""

    L1: float = 1.0
    L2: float = 1.0

    def __post_init__(self):
        check_positive(self.L1, name="domain L1")
        check_positive(self.L2, name="domain L2")

    @property
    def lengths(self) -> tuple[float, float]:
        return (float(self.L1), float(self.L2))

    def cell_centres(self, grid: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres ``(x1 of shape (G1,), x2 of shape (G2,))`` of a ``G1 x G2`` grid."""
        g1, g2 = grid
        return (
            (np.arange(g1) + 0.5) * self.L1 / g1,
            (np.arange(g2) + 0.5) * self.L2 / g2,
        )

    def cell_area(self, grid: tuple[int, int]) -> float:
        return self.L1 * self.L2 / (grid[0] * grid[1])


def axis_norms(K: int, length: float) -> np.ndarray:
    """Per-axis factor of ``h_k``, ``h_{d,k} = sqrt(L_d * (1 if k == 0 else 1/2))``: ``(K,)``."""
    h = np.full(K, math.sqrt(length / 2.0))
    h[0] = math.sqrt(length)
    return h


def metric_weights(K: int, dim: int = 2) -> np.ndarray:
    """``Lambda_k = (1 + |k|^2) ** (-(d + 1) / 2)`` on the ``K x K`` wave-number grid (SPEC 1)."""
    k = np.arange(K, dtype=np.float64)
    ksq = k[:, None] ** 2 + k[None, :] ** 2
    return (1.0 + ksq) ** (-(dim + 1) / 2.0)


def cosine_table(x: torch.Tensor, K: int, length: float) -> torch.Tensor:
    """1-D basis table ``f_k(x) = cos(k pi x / L) / h_{d,k}``.

    Args:
        x: positions along one axis, any shape ``(...)``.
    Returns:
        tensor of shape ``(..., K)``.
    """
    k = torch.arange(K, dtype=x.dtype, device=x.device)
    inv_h = torch.as_tensor(1.0 / axis_norms(K, length), dtype=x.dtype, device=x.device)
    return torch.cos(x.unsqueeze(-1) * (k * (math.pi / length))) * inv_h


class FourierBasis:
    """The ``K x K`` cosine basis on a domain, with ``Lambda_k`` and map coefficients.

    Args:
        K: wave numbers per axis (``0 <= k_d < K``), at least 1.
        domain: the search domain.
    """

    def __init__(self, K: int, domain: Domain | None = None):
        self.K = check_positive_int(K, name="K (wave numbers per axis)")
        self.domain = domain if domain is not None else Domain()

    def weights(self, *, dtype=torch.float64, device="cpu") -> torch.Tensor:
        """``Lambda_k``, shape ``(K, K)``."""
        return torch.as_tensor(metric_weights(self.K), dtype=dtype, device=device)

    def map_coefficients(self, maps) -> np.ndarray:
        """Coefficients ``xi_k = sum_cells phi(x) F_k(x) cell_area`` of density-normalised maps.

        Each map is first normalised to a density, ``sum(phi) * cell_area = 1`` (SPEC 1). The sum
        is separable: ``xi = A^T phi B * cell_area`` with per-axis tables ``A (G1, K)``,
        ``B (G2, K)``. Computed in float64 numpy.

        Args:
            maps: array ``(..., G1, G2)`` of non-negative maps (ij convention, module docstring).
        Returns:
            array ``(..., K, K)``.
        """
        arr = check_maps(maps)
        grid = arr.shape[-2:]
        area = self.domain.cell_area(grid)
        density = arr / (arr.sum(axis=(-2, -1), keepdims=True) * area)
        x1, x2 = self.domain.cell_centres(grid)
        a = cosine_table(torch.as_tensor(x1), self.K, self.domain.L1).numpy()
        b = cosine_table(torch.as_tensor(x2), self.K, self.domain.L2).numpy()
        return np.einsum("...ij,ik,jl->...kl", density, a, b) * area

    def trajectory_coefficients(
        self, positions: torch.Tensor, weights: torch.Tensor
    ) -> torch.Tensor:
        """Weighted trajectory coefficients pooled over a team (SPEC 2).

            c_k(w) = sum_{m,t} w[m,t] F_k(x[m,t]) / sum_{m,t} w[m,t],

        with ``c = 0`` where ``sum w == 0`` (a sensor with no samples). All weight channels
        (plain trajectory, one per sensor) are contracted in one batched matrix product.

        Args:
            positions: ``(S, M, T, 2)`` agent positions.
            weights: ``(S, M, T, C)`` non-negative weights, one channel per statistic.
        Returns:
            ``(S, C, K, K)`` coefficients.
        """
        S, M, T, _ = positions.shape
        C = weights.shape[-1]
        if weights.shape[:3] != (S, M, T):
            raise ValueError(
                f"weights must have shape {(S, M, T, C)} to match positions, "
                f"got {tuple(weights.shape)}"
            )
        fx = cosine_table(positions[..., 0], self.K, self.domain.L1).reshape(S, M * T, self.K)
        fy = cosine_table(positions[..., 1], self.K, self.domain.L2).reshape(S, M * T, self.K)
        w = weights.reshape(S, M * T, C)
        total = w.sum(dim=1)  # (S, C)
        # (S, P, C, K) -> (S, C*K, P) @ (S, P, K) -> (S, C, K, K)
        wf = (w.unsqueeze(-1) * fx.unsqueeze(-2)).reshape(S, M * T, C * self.K)
        raw = torch.bmm(wf.transpose(1, 2), fy).reshape(S, C, self.K, self.K)
        safe = torch.where(total > 0, total, torch.ones_like(total))
        return raw / safe[..., None, None] * (total > 0)[..., None, None]
