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

import functools
import math
import warnings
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

    def cell_index(self, x: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        """Flat index ``i G2 + j`` of the ``G1 x G2`` grid cell holding each point ``x``
        ``(..., 2)``, ``i = floor(x1 / L1 * G1)`` (a point outside takes the nearest border
        cell)."""
        g1, g2 = grid
        i = (x[..., 0] / self.L1 * g1).floor().long().clamp(0, g1 - 1)
        j = (x[..., 1] / self.L2 * g2).floor().long().clamp(0, g2 - 1)
        return i * g2 + j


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


@functools.lru_cache(maxsize=64)
def _metric_weights_tensor(K: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    with torch.inference_mode(False):  # a normal tensor even if first asked for in inference
        return torch.as_tensor(metric_weights(K), dtype=dtype, device=device)


def metric_weights_tensor(K: int, dtype=torch.float64, device="cpu") -> torch.Tensor:
    """``Lambda_k`` ``(K, K)`` as a tensor, built once per size, dtype and device and shared:
    read-only by convention (:meth:`FourierBasis.metric_weights` hands out copies)."""
    return _metric_weights_tensor(int(K), dtype, torch.device(device))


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


def warn_aliasing(K: int, grid) -> None:
    """Warn when ``K`` wave numbers per axis exceed a map axis of ``G`` cells (``grid`` =
    ``(G1, G2)``): sampled at the cell centres (SPEC 1, :meth:`FourierBasis.map_coefficients`),
    ``cos(G pi x / L)`` is zero there and ``cos(k pi x / L)`` for ``k > G`` equals minus that of
    ``2G - k``. Called by :func:`~ergosense.core.problem.make_problem` (``stacklevel`` names
    its caller)."""
    G = int(min(grid))
    if K > G:
        warnings.warn(f"K={K} wave numbers per axis exceed the {grid[0]}x{grid[1]} map grid: "
                      f"sampled at {G} cell centres, wave numbers k >= {G} are zero or aliases "
                      f"of 2 x {G} - k, so the maps' coefficients there are not theirs; use "
                      f"K <= {G} or finer maps", UserWarning, stacklevel=3)


class FourierBasis:
    """The ``K x K`` cosine basis on a domain, with ``Lambda_k`` and map coefficients.

    Args:
        K: wave numbers per axis (``0 <= k_d < K``), at least 1.
        domain: the search domain.
    """

    def __init__(self, K: int, domain: Domain | None = None):
        self.K = check_positive_int(K, name="K (wave numbers per axis)")
        self.domain = domain if domain is not None else Domain()

    def metric_weights(self, *, dtype=torch.float64, device="cpu") -> torch.Tensor:
        """``Lambda_k``, shape ``(K, K)`` (a fresh tensor; the engine keeps a cached copy)."""
        return metric_weights_tensor(self.K, dtype, device).clone()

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
        return (a.T @ density @ b) * area  # two matrix products (an einsum here loops ~50x slower)

    def trajectory_coefficients(
        self, positions: torch.Tensor, weights: torch.Tensor
    ) -> torch.Tensor:
        """Weighted trajectory coefficients pooled over a team (SPEC 2).

            c_k(w) = sum_{m,t} w[m,t] F_k(x[m,t]) / sum_{m,t} w[m,t],

        with ``c = 0`` where ``sum w == 0`` (a sensor with no samples). All weight channels
        (plain trajectory, one per sensor) are contracted in one batched matrix product
        (:func:`pooled_outer_sum`). The work is laid out channels-first, ``(S, C, M T)``: a
        ``weights`` tensor that is a permuted view of channels-first memory (``w.permute(0, 2, 3,
        1)`` of a contiguous ``(S, C, M, T)``, as the objectives build it) is used without a
        copy.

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
        w = weights.permute(0, 3, 1, 2).reshape(S, C, M * T)
        raw = pooled_outer_sum(
            positions[..., 0].reshape(S, M * T), positions[..., 1].reshape(S, M * T), w,
            self.K, self.domain.lengths,
        )
        return raw * inverse_totals(w)[..., None, None]


def inverse_totals(w: torch.Tensor) -> torch.Tensor:
    """``1 / sum_p w[..., p]``, and 0 where the sum is 0 (then the weighted sums are 0 too, so
    the normalised coefficients are ``c = 0`` for an unused channel). ``w`` ``(..., P)``."""
    total = w.sum(dim=-1)
    used = total > 0
    return torch.where(used, 1.0 / torch.where(used, total, 1.0), 0.0)


class _PooledOuterSum(torch.autograd.Function):
    """``R[s, c, k, l] = sum_p w[s, c, p] f_k(x1[s, p]) g_l(x2[s, p])`` with a hand-made backward.

    Forward, in the channels-first layout ``(S, ., P)`` so that every elementwise operation runs
    along the contiguous point axis: the cosine tables ``fx = cos(theta1) / h1`` and
    ``fy = cos(theta2) / h2`` ``(S, K, P)`` with ``theta_d[s, k, p] = omega_{d,k} x_d[s, p]``,
    the outer product ``A = w (x) fx`` ``(S, C K, P)``, then one batched product ``R = A fy^T``.

    Backward, for ``G = dL/dR`` viewed as ``(S, C K, L)``:

        dL/dfy = G^T A                      (S, L, P),   one batched product,
        Z      = G fy                       (S, C, K, P), one batched product,
        dL/dw[s,c,p]  = sum_k Z[s,c,k,p] fx[s,k,p]      (K fused multiply-adds over (S, C, P)),
        dL/dfx[s,k,p] = sum_c w[s,c,p] Z[s,c,k,p]       (C fused multiply-adds over (S, K, P)),
        dL/dx_d[s,p]  = -sum_k dL/dfx_d[s,k,p] sin(theta_d[s,k,p]) omega_{d,k} / h_{d,k},

    the last as a matrix-vector product over ``k``. The short loops over ``k`` and ``c`` avoid
    the ``(S, C, K, P)`` temporaries of a broadcast multiply-and-sum (``benchmarks/README.md``).
    """

    @staticmethod
    def forward(ctx, x1, x2, w, omega1, inv_h1, omega2, inv_h2):
        raw, saved = outer_sum_forward(x1, x2, w, (omega1, inv_h1, omega2, inv_h2))
        ctx.save_for_backward(*saved)
        return raw

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        needs = ctx.needs_input_grad[:3]
        return (*outer_sum_backward(ctx.saved_tensors, grad, needs), None, None, None, None)


def traced() -> bool:
    """Whether the caller is being compiled or runs under a ``torch.func`` transform (then the
    ``setup_context`` form of a hand-made backward is needed)."""
    return torch.compiler.is_compiling() or torch._C._are_functorch_transforms_active()


def axis_contraction(scale: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``sum_k scale_k x[s, k, p]``, ``(S, P)``, for ``scale`` ``(K,)`` and ``x`` ``(S, K, P)``.

    Eagerly a matrix product (one BLAS call); when compiling a reduction over the middle axis,
    which inductor vectorises along the points (its lowering of the matrix product tiles the
    length-``K`` axis with transposes instead: ~1.2x slower compiled steps,
    ``benchmarks/README.md``). The same sum, accumulated in another order.
    """
    if torch.compiler.is_compiling():
        return (x * scale[:, None]).sum(1)
    return torch.matmul(scale, x)


def outer_sum_forward(x1, x2, w, tables):
    """Forward pass of :class:`_PooledOuterSum`: ``(R (S, C, K, L), tensors for the backward)``.

    ``tables`` is ``(omega1, inv_h1, omega2, inv_h2)`` (:func:`axis_tables`).
    """
    omega1, inv_h1, omega2, inv_h2 = tables
    w = w.contiguous()
    S, C, P = w.shape
    K = omega1.shape[0]
    theta1 = x1.unsqueeze(1) * omega1[:, None]
    theta2 = x2.unsqueeze(1) * omega2[:, None]
    fx = torch.cos(theta1).mul_(inv_h1[:, None])
    fy = torch.cos(theta2).mul_(inv_h2[:, None])
    a = (w.unsqueeze(2) * fx.unsqueeze(1)).reshape(S, C * K, P)  # copies only if not contiguous
    raw = torch.bmm(a, fy.transpose(1, 2)).view(S, C, K, fy.shape[1])
    return raw, (w, theta1, theta2, fx, fy, a, omega1 * inv_h1, omega2 * inv_h2)


def outer_sum_backward(saved, grad, needs):
    """Backward pass of :class:`_PooledOuterSum` for ``grad = dL/dR`` ``(S, C, K, L)``.

    ``needs`` = which of ``(x1, x2, w)`` need a gradient; returns ``(gx1, gx2, gw)`` (``None``
    where not needed).
    """
    w, theta1, theta2, fx, fy, a, scale1, scale2 = saved
    S, C, P = w.shape
    K, L = fx.shape[1], fy.shape[1]
    need_x1, need_x2, need_w = needs
    g = grad.reshape(S, C * K, L)
    gx1 = gx2 = gw = None
    if need_x2:
        gfy = torch.bmm(g.transpose(1, 2), a)  # (S, L, P)
        gx2 = -axis_contraction(scale2, torch.sin(theta2).mul_(gfy))
    if need_x1 or need_w:
        z = torch.bmm(g, fy).view(S, C, K, P)
        if need_w:  # the K slices as views taken at once (one call, not 2 K indexings)
            zk, fk = z.unbind(2), fx.unsqueeze(1).unbind(2)
            gw = zk[0] * fk[0]
            for k in range(1, K):
                gw.addcmul_(zk[k], fk[k])
        if need_x1:
            zc, wc = z.unbind(1), w.unsqueeze(2).unbind(1)
            gfx = zc[0] * wc[0]
            for c in range(1, C):
                gfx.addcmul_(zc[c], wc[c])
            gx1 = -axis_contraction(scale1, torch.sin(theta1).mul_(gfx))
    return gx1, gx2, gw


@functools.lru_cache(maxsize=64)
def _axis_tables(K: int, lengths: tuple[float, float], dtype: torch.dtype,
                 device: torch.device) -> tuple[torch.Tensor, ...]:
    tables = []
    with torch.inference_mode(False):  # normal tensors even if first asked for in inference
        for length in lengths:
            omega = torch.arange(K, dtype=dtype, device=device) * (math.pi / length)
            tables += [omega, torch.as_tensor(1.0 / axis_norms(K, length), dtype=dtype,
                                              device=device)]
    return tuple(tables)


def axis_tables(K: int, lengths: tuple[float, float], dtype, device) -> tuple[torch.Tensor, ...]:
    """``(omega1, inv_h1, omega2, inv_h2)``, each ``(K,)``: ``omega_{d,k} = k pi / L_d`` and
    ``1 / h_{d,k}`` (built once per size, dtype and device and shared: read-only by
    convention)."""
    return _axis_tables(int(K), tuple(float(x) for x in lengths), dtype, torch.device(device))


def pooled_outer_sum(x1: torch.Tensor, x2: torch.Tensor, w: torch.Tensor, K: int,
                     lengths: tuple[float, float]) -> torch.Tensor:
    """Unnormalised weighted sums ``R[s, c, k, l] = sum_p w[s, c, p] F_{(k, l)}(x[s, p])``.

    ``F_{(k, l)}(x) = f_k(x1) g_l(x2)`` with the per-axis tables of :func:`cosine_table`.
    Differentiable (first order) in ``x1``, ``x2`` and ``w``.

    Args:
        x1, x2: ``(S, P)`` coordinates of the points along each axis.
        w: ``(S, C, P)`` weights, one row per channel.
        K: wave numbers per axis.
        lengths: ``(L1, L2)`` of the domain.
    Returns:
        ``(S, C, K, K)``.
    """
    return _PooledOuterSum.apply(x1, x2, w, *axis_tables(K, lengths, x1.dtype, x1.device))
