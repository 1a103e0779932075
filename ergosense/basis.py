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


def to_density(maps: np.ndarray, cell_area: float) -> np.ndarray:
    """Normalise maps ``(..., G1, G2)`` so that ``sum(phi) * cell_area = 1`` (SPEC 1).

    Each map is first divided by its maximum, so huge finite values cannot overflow the sum.
    """
    peak = maps.max(axis=(-2, -1), keepdims=True)
    scaled = maps / peak
    return scaled / (scaled.sum(axis=(-2, -1), keepdims=True) * cell_area)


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

    Differentiable in ``x`` with a hand-made backward,
    ``df/dx . g = -sum_k g_k sin(omega_k x) omega_k / h_{d,k}`` with ``omega_k = k pi / L``
    (one matrix-vector product instead of autograd's chain of broadcast products).

    Args:
        x: positions along one axis, any shape ``(...)``.
    Returns:
        tensor of shape ``(..., K)``.
    """
    omega = torch.arange(K, dtype=x.dtype, device=x.device) * (math.pi / length)
    inv_h = torch.as_tensor(1.0 / axis_norms(K, length), dtype=x.dtype, device=x.device)
    return _CosineTable.apply(x, omega, inv_h)


class _CosineTable(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, omega, inv_h):
        theta = x.unsqueeze(-1) * omega
        ctx.save_for_backward(theta, omega * inv_h)
        return torch.cos(theta) * inv_h

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        theta, scale = ctx.saved_tensors
        return -torch.matmul(grad * torch.sin(theta), scale), None, None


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
        density = to_density(arr, area)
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
        raw = weighted_outer_sum(w, fx, fy).reshape(S, C, self.K, self.K)
        # 1 / sum(w), and 0 where sum(w) == 0 (then raw == 0 too): c = 0 for an unused channel
        scale = torch.where(total > 0, 1.0 / torch.where(total > 0, total, 1.0), 0.0)
        return raw * scale[..., None, None]


class _WeightedOuterSum(torch.autograd.Function):
    """``R[s, (c, k), l] = sum_p w[s, p, c] fx[s, p, k] fy[s, p, l]`` with a hand-made backward.

    Forward: ``A = w (x) fx`` of shape ``(S, P, C K)``, then one batched product ``A^T fy``.
    Backward, for ``G = dL/dR`` ``(S, C K, L)``, without autograd's broadcast reductions:

        dL/dfy = A G,     Z = fy G^T  (S, P, C, K),
        dL/dw[s,p,c] = sum_k Z[s,p,c,k] fx[s,p,k],   dL/dfx[s,p,k] = sum_c w[s,p,c] Z[s,p,c,k],

    the last two as batched matrix-vector products over the ``S P`` points.
    """

    @staticmethod
    def forward(ctx, w, fx, fy):
        S, P, C = w.shape
        K = fx.shape[-1]
        a = (w.unsqueeze(-1) * fx.unsqueeze(-2)).reshape(S, P, C * K)
        ctx.save_for_backward(w, fx, fy, a)
        return torch.bmm(a.transpose(1, 2), fy)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        w, fx, fy, a = ctx.saved_tensors
        S, P, C = w.shape
        K = fx.shape[-1]
        gw = gfx = gfy = None
        if ctx.needs_input_grad[2]:
            gfy = torch.bmm(a, grad)
        if ctx.needs_input_grad[0] or ctx.needs_input_grad[1]:
            z = torch.bmm(fy, grad.transpose(1, 2)).reshape(S * P, C, K)
            if ctx.needs_input_grad[0]:
                gw = torch.matmul(z, fx.reshape(S * P, K, 1)).reshape(S, P, C)
            if ctx.needs_input_grad[1]:
                gfx = torch.matmul(w.reshape(S * P, 1, C), z).reshape(S, P, K)
        return gw, gfx, gfy


def weighted_outer_sum(w: torch.Tensor, fx: torch.Tensor, fy: torch.Tensor) -> torch.Tensor:
    """``sum_p w[s,p,c] fx[s,p,k] fy[s,p,l]`` as ``(S, C K, L)``; w ``(S, P, C)``, fx ``(S, P, K)``,
    fy ``(S, P, L)``. Differentiable in all three (first order)."""
    return _WeightedOuterSum.apply(w, fx, fy)
