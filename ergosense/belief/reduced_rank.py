"""Reduced-rank Gaussian-process belief over objective maps, in the planner's cosine basis.

Model
-----
The domain is the box ``X = [0, L1] x [0, L2]``. A map is a grid ``(G1, G2)`` whose cell ``[i, j]``
is centred at ``((i + 0.5) L1 / G1, (j + 0.5) L2 / G2)`` (axis 0 along ``x1``, ``indexing="ij"``).
A batch element ``b`` is one (setup, objective) pair; its belief is

    f_b(x) = m_b(x) + g_b(x),      g_b ~ GP(0, k_b),      y = f_b(x) + e,   e ~ N(0, s_n,b^2),

with the prior mean ``m_b`` a given map (the planner's prior map) and ``k_b`` a stationary,
isotropic kernel of length scale ``l_b`` and variance ``s_f,b^2``: squared exponential (``"se"``,
``k(r) = s_f^2 exp(-r^2 / (2 l^2))``) or Matern-5/2 (``"matern52"``,
``k(r) = s_f^2 (1 + sqrt(5) r / l + 5 r^2 / (3 l^2)) exp(-sqrt(5) r / l)``).

Prior-mean lookup. ``m_b(x)`` is the prior map at the cell containing ``x`` (``"nearest"``, the
default: the map is taken as constant on each cell, which is what the planner's cell sums
integrate) or the bilinear interpolant through the cell centres, held constant beyond the outermost
centres (``"bilinear"``). Both agree with the map at every cell centre, so on the grid the posterior
mean is ``prior map + E[g]`` either way; they differ only for observations off the cell centres.

Reduced-rank kernel (Solin & Sarkka, "Hilbert space methods for reduced-rank Gaussian process
regression", Statistics and Computing 2020). The Laplacian on ``X`` with Neumann boundaries has
the orthonormal eigenfunctions

    F_k(x) = cos(k1 pi x1 / L1) cos(k2 pi x2 / L2) / h_k,
    h_k    = prod_d sqrt(L_d * (1 if k_d == 0 else 1/2)),

with eigenvalues ``|omega_k|^2 = (pi k1 / L1)^2 + (pi k2 / L2)^2``; these are exactly the planner's
ergodic basis functions. With ``S`` the kernel's spectral density in 2-D,

    k(x, x') ~= k_K(x, x') = sum_{0 <= k_d < K} S(|omega_k|) F_k(x) F_k(x'),
    SE:         S(w) = s_f^2 2 pi l^2 exp(-l^2 w^2 / 2),
    Matern-5/2: S(w) = s_f^2 10 pi 5^(5/2) l^-5 (5 / l^2 + w^2)^(-7/2),

(convention ``k(r) = (2 pi)^-2 int S(|w|) exp(i w . r) dw``, so ``k(0) = s_f^2``), ``K`` basis
functions per axis (``n_basis``, the GP's own ``K_gp``, typically larger than the planner's K).
So ``g(x) = sum_k w_k F_k(x)`` with independent weights ``w_k ~ N(0, S_k)``, ``S_k = S(|omega_k|)``.

Boundary behaviour. As ``K -> infinity``, ``k_K`` tends to the Neumann kernel: by Poisson
summation it is the sum of ``k(x, x'')`` over the mirror images ``x''`` of ``x'`` in the walls of
the box (reflections and their ``2 L_d`` translates). For an SE kernel the image of ``x'`` in a
wall adds ``k(d + d')``, ``d`` and ``d'`` the distances of ``x`` and ``x'`` from that wall: at a
wall the prior variance approaches ``2 s_f^2``, at a corner ``4 s_f^2``, observations near a wall
act as if mirrored across it, and only deeper than about ``3 l`` (``exp(-(3 l)^2 / (2 l^2)) ~
1e-2``) is ``k_K`` the stationary kernel. This is a different prior near the walls, not a small
approximation error: ``benchmarks/belief.py`` measures posterior standard deviations up to
``s_f`` away from those of the stationary GP at the walls. The prior standard deviation this
module reports is that of ``k_K``, ``sqrt(sum_k S_k F_k(x)^2)``.

Margin (Solin & Sarkka's domain extension, optional). With ``margin = Delta > 0`` the basis is
that of the enlarged box ``[-Delta1, L1 + Delta1] x [-Delta2, L2 + Delta2]``,
``F_k(x) = prod_d cos(k_d pi (x_d + Delta_d) / (L_d + 2 Delta_d)) / h_k`` with ``h_k`` and
``omega_k`` of that box, so the walls and their images sit ``Delta`` outside the domain: with
``Delta >= 3 l`` (SE) the image terms are below ``exp(-2 Delta^2 / l^2) ~ 1.5e-8`` everywhere on
the domain, corners included. The price: ``K`` must grow by ``(L + 2 Delta) / L`` for the same
spectral reach ``pi K / (L + 2 Delta)``, and the planner's coefficients become a projection of the
grid mean rather than a slice of the weights (below). The default ``margin = 0`` uses the
planner's own basis.

Posterior over the weights ``w`` ``(K^2)`` given ``n`` observations with features
``Phi[p, k] = F_k(x_p)`` ``(n, K^2)`` and residuals ``r = y - m(x)``:

    A = Phi^T Phi / s_n^2 + diag(1 / S),      E[w] = A^-1 Phi^T r / s_n^2,      Cov[w] = A^-1.

It is computed in the whitened weights ``v = D^-1 w``, ``D = diag(sqrt(S))``: with
``Psi = Phi D``,

    A_v = I + Psi^T Psi / s_n^2 = D A D,      E[w] = D A_v^-1 Psi^T r / s_n^2,
    Cov[w] = D A_v^-1 D,

whose eigenvalues are ``>= 1``, so the Cholesky factorisation ``A_v = L L^T`` is stable even where
``S_k`` underflows to 0 (``diag(1 / S)`` is then infinite). The state kept is the information form
``(A_v, b_v = Psi^T r / s_n^2)``; a round of new observations adds to both
(:meth:`ReducedRankPosterior.update`), so incremental and batch updates give the same posterior.

Cost per element with ``M = K^2`` weights: ``O(n M^2)`` to add ``n`` observations, ``O(M^3 / 3)``
for the Cholesky factor (mean and query-point predictions), ``O(M^3)`` more for ``Cov[w]`` and
``O(G K^4 + G^2 K^2)`` for the grid standard deviation (separable cosine tables, never an
``(G1 G2, K^2)`` feature matrix). The cost does not grow with the number of observations beyond
the ``O(n M^2)`` accumulation.

Precision. The default working dtype is float64. float32 (``dtype=torch.float32``) halves the
memory, and the whitening keeps its Cholesky factorisation stable: in ``benchmarks/belief.py``
(``K = 24``, 75 elements, ``s_n^2 = 0.02 s_f^2``) it is about 1.8 times faster and stays within
``1e-4 s_f`` of float64. Its round-off grows with ``n s_f^2 / s_n^2``, the condition number of
``A_v``, so it is an option, not the default.

Planner coefficients. Without a margin the bases coincide, so the posterior mean of ``g`` in the
planner's basis ``F_k``, ``k_d < K_planner <= K``, is the slice ``E[w][:, :K_planner,
:K_planner]`` (:meth:`ReducedRankPosterior.deviation_coefficients`). The planner's raw
coefficients of the posterior mean map, ``c_k = sum_cells (m + E[g])(x_c) F_k(x_c) cell_area``
(before any clipping or normalisation to a density), are those of the prior map plus this slice;
on a grid with ``K <= min(G1, G2)`` this holds exactly, by the discrete orthogonality of cosines
sampled at cell centres (DCT-II), otherwise up to the aliasing of wave numbers ``>= G_d``. With a
margin, :meth:`~ReducedRankPosterior.deviation_coefficients` returns those raw cell sums of
``E[g]`` on the prior map's grid, so the same identity holds exactly.

Shapes are batch-major: ``B`` elements, ``n`` (padded) observations each with a boolean mask,
``Q`` query points, points as ``(..., 2)`` coordinates ``(x1, x2)`` in domain units.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import torch

from ..core.basis import cosine_table
from ..core.validation import check_choice, check_integer, check_lengths
from .checks import (
    INTERPOLATIONS,
    KERNELS,
    check_dtype,
    check_margin,
    check_observations,
    check_points,
    check_prior_map,
    per_element,
)
from .grid import grid_centres, lookup_map

__all__ = [
    "KERNELS",
    "INTERPOLATIONS",
    "ReducedRankPosterior",
    "cosine_table",
    "grid_centres",
    "lookup_map",
    "reduced_rank_posterior",
    "reduced_rank_prior",
    "spectral_density",
    "truncated_kernel",
]

#: Work arrays are cut into chunks of about this many elements.
_CHUNK = 1 << 22


def _axis_table(x: torch.Tensor, n_basis: int, length: float, margin: float) -> torch.Tensor:
    """The GP's basis along one axis: the cosine table of ``[-margin, L + margin]``."""
    return cosine_table(x + margin, n_basis, length + 2.0 * margin)


def _features(x: torch.Tensor, n_basis: int, lengths, margin=(0.0, 0.0)) -> torch.Tensor:
    """``Phi[..., p, k1 K + k2] = F_k(x_p)`` for points ``x`` ``(..., P, 2)``: ``(..., P, K^2)``.

    ``F_k`` is the basis of the box enlarged by ``margin`` on every side (module docstring).
    """
    f1 = _axis_table(x[..., 0], n_basis, lengths[0], margin[0])
    f2 = _axis_table(x[..., 1], n_basis, lengths[1], margin[1])
    return (f1.unsqueeze(-1) * f2.unsqueeze(-2)).flatten(-2)


def spectral_density(omega_sq: torch.Tensor, *, length_scale, signal_var, kernel: str = "se"):
    """2-D spectral density ``S(|omega|)`` of an isotropic kernel (Solin & Sarkka 2020, Sec. 3).

    SE: ``S = s_f^2 2 pi l^2 exp(-l^2 |omega|^2 / 2)``; Matern-5/2:
    ``S = s_f^2 10 pi 5^(5/2) l^-5 (5 / l^2 + |omega|^2)^(-7/2)`` (the general Matern density
    ``s_f^2 2^D pi^(D/2) Gamma(nu + D/2) (2 nu)^nu / (Gamma(nu) l^(2 nu)) (2 nu / l^2 + w^2)^-(nu
    + D/2)`` at ``nu = 5/2, D = 2``). Both integrate to ``(2 pi)^2 s_f^2`` over the plane.

    Args:
        omega_sq: ``|omega|^2``, any shape ``(...)``.
        length_scale, signal_var: ``l`` and ``s_f^2``, numbers or tensors broadcastable against
            ``omega_sq``.
        kernel: ``"se"`` or ``"matern52"``.

    Returns:
        ``(...)`` (broadcast shape), the dtype of ``omega_sq``.
    """
    check_choice(kernel, KERNELS, name="kernel")
    ell = torch.as_tensor(length_scale, dtype=omega_sq.dtype, device=omega_sq.device)
    sf2 = torch.as_tensor(signal_var, dtype=omega_sq.dtype, device=omega_sq.device)
    if kernel == "se":
        return sf2 * (2.0 * math.pi) * ell**2 * torch.exp(-0.5 * ell**2 * omega_sq)
    return sf2 * (10.0 * math.pi * 5.0**2.5) * ell**-5 * (5.0 / ell**2 + omega_sq) ** -3.5


def _spectrum(n_basis: int, lengths, length_scale, signal_var, kernel: str) -> torch.Tensor:
    """``S_k`` for every element: ``(B, K, K)`` from ``(B,)`` hyperparameters; ``lengths`` are
    the sides of the GP's box (the domain's plus twice the margin)."""
    dtype, device = length_scale.dtype, length_scale.device
    k = torch.arange(n_basis, dtype=dtype, device=device)
    w1, w2 = (k * (math.pi / lengths[0])) ** 2, (k * (math.pi / lengths[1])) ** 2
    omega_sq = w1[:, None] + w2[None, :]
    return spectral_density(
        omega_sq, length_scale=length_scale[:, None, None], signal_var=signal_var[:, None, None],
        kernel=kernel,
    )


def truncated_kernel(a: torch.Tensor, b: torch.Tensor, *, n_basis: int, length_scale,
                     signal_var, lengths=(1.0, 1.0), kernel: str = "se",
                     margin=0.0) -> torch.Tensor:
    """The reduced-rank kernel ``k_K(a, b) = sum_{k_d < K} S_k F_k(a) F_k(b)``.

    Args:
        a: ``(B, P, 2)``; b: ``(B, Q, 2)`` points.
        n_basis: ``K`` per axis.
        length_scale, signal_var: scalars or ``(B,)``.
        lengths: ``(L1, L2)``; kernel: ``"se"`` or ``"matern52"``.
        margin: ``Delta`` or ``(Delta1, Delta2)``, the basis is that of
            ``[-Delta1, L1 + Delta1] x [-Delta2, L2 + Delta2]``.

    Returns:
        ``(B, P, Q)``, the dtype of ``a`` (float64 for integer input).
    """
    n_basis = check_integer(n_basis, name="n_basis", minimum=1, wrong_type=ValueError)
    lengths = check_lengths(lengths)
    margin = check_margin(margin)
    box = tuple(L + 2.0 * m for L, m in zip(lengths, margin, strict=True))
    check_choice(kernel, KERNELS, name="kernel")
    a = check_points(a, None, "a")
    B = a.shape[0]
    b = check_points(b, B, "b").to(a.dtype)
    kw = dict(dtype=a.dtype, device=a.device)
    S = _spectrum(n_basis, box, per_element(length_scale, B, "length_scale", **kw),
                  per_element(signal_var, B, "signal_var", **kw), kernel)
    fa, fb = _features(a, n_basis, lengths, margin), _features(b, n_basis, lengths, margin)
    return torch.matmul(fa * S.flatten(1)[:, None, :], fb.transpose(1, 2))


# --------------------------------------------------------------------------------------------
# The posterior
# --------------------------------------------------------------------------------------------


def _weights_cov(chol: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``D (L L^T)^-1 D`` ``(b, M, M)`` from ``L`` ``(b, M, M)`` and ``diag(D)`` ``(b, M)``."""
    return torch.cholesky_inverse(chol).mul_(scale[:, :, None]).mul_(scale[:, None, :])


@dataclass(frozen=True, eq=False)
class ReducedRankPosterior:
    """Reduced-rank GP posterior of ``B`` elements in information form (module docstring).

    Build one with :func:`reduced_rank_prior` (no observations) or
    :func:`reduced_rank_posterior`, and add rounds of observations with :meth:`update`. Weights
    are indexed ``w[b, k1, k2]``, flattened as ``k1 K + k2`` where a matrix is ``(B, K^2, K^2)``.

    Attributes:
        n_basis: ``K`` wave numbers per axis, ``M = K^2`` weights.
        lengths: ``(L1, L2)`` of the domain.
        margin: ``(Delta1, Delta2)``; the basis is that of the box enlarged by it on every side
            (``(0, 0)``: the domain's own basis, the planner's).
        kernel: ``"se"`` or ``"matern52"``.
        interpolation: prior-mean lookup, ``"nearest"`` or ``"bilinear"`` (:func:`lookup_map`).
        prior_map: ``(B, G1, G2)`` prior mean maps ``m_b``.
        length_scale, signal_var, noise_var: ``(B,)`` ``l``, ``s_f^2`` and ``s_n^2`` per element.
        scale: ``(B, M)`` ``sqrt(S_k)``, the diagonal of ``D``.
        precision: ``(B, M, M)`` whitened precision ``A_v = I + Psi^T Psi / s_n^2 = D A D``.
        information: ``(B, M)`` whitened information vector ``b_v = Psi^T r / s_n^2``.
        chol: ``(B, M, M)`` lower Cholesky factor ``L`` of ``A_v``.
        n_obs: ``(B,)`` int64, observations absorbed so far.
    """

    n_basis: int
    lengths: tuple[float, float]
    margin: tuple[float, float]
    kernel: str
    interpolation: str
    prior_map: torch.Tensor
    length_scale: torch.Tensor
    signal_var: torch.Tensor
    noise_var: torch.Tensor
    scale: torch.Tensor
    precision: torch.Tensor
    information: torch.Tensor
    chol: torch.Tensor
    n_obs: torch.Tensor

    @property
    def batch_size(self) -> int:
        return self.prior_map.shape[0]

    @property
    def grid(self) -> tuple[int, int]:
        return tuple(self.prior_map.shape[1:])

    @property
    def dtype(self) -> torch.dtype:
        return self.prior_map.dtype

    # ---- updates -------------------------------------------------------------------------

    def update(self, x, y, mask=None) -> ReducedRankPosterior:
        """Absorb a round of observations: ``A_v += Psi^T Psi / s_n^2``, ``b_v += Psi^T r / s_n^2``.

        ``r = y - m(x)``; padded entries (``mask`` False) contribute nothing and may hold any
        value, NaN included. Conditioning on two rounds one after the other equals conditioning
        on both at once.

        Args:
            x: ``(B, n, 2)`` observation points in the box (``n`` may be 0).
            y: ``(B, n)`` observed values ``f_b(x) + e``.
            mask: ``(B, n)`` bool, True where an observation is real; ``None``: all real.

        Returns:
            A new :class:`ReducedRankPosterior` (this one is unchanged).
        """
        B = self.batch_size
        x, y, mask = check_observations(x, y, mask, B, self.lengths, self.dtype,
                                         self.prior_map.device)
        if x.shape[1] == 0:
            return self
        resid = (y - lookup_map(self.prior_map, x, self.lengths, self.interpolation)) * mask
        inv_noise = (1.0 / self.noise_var)[:, None]
        psi = _features(x, self.n_basis, self.lengths, self.margin) * self.scale[:, None, :]
        psi = psi * mask[..., None].to(psi.dtype)  # (B, n, M)
        precision = torch.baddbmm(self.precision, psi.transpose(1, 2) * inv_noise[..., None], psi)
        information = self.information + torch.einsum("bpm,bp->bm", psi, resid * inv_noise)
        chol = torch.linalg.cholesky(precision)
        return dataclasses.replace(
            self, precision=precision, information=information, chol=chol,
            n_obs=self.n_obs + mask.sum(dim=1),
        )

    # ---- weights -------------------------------------------------------------------------

    @functools.cached_property
    def _whitened_mean(self) -> torch.Tensor:
        """``E[v] = A_v^-1 b_v`` ``(B, M)``, computed once per posterior."""
        return torch.cholesky_solve(self.information[..., None], self.chol).squeeze(-1)

    def weights_mean(self) -> torch.Tensor:
        """Posterior mean of the weights, ``E[w] = D A_v^-1 b_v``: ``(B, K, K)``."""
        K = self.n_basis
        return (self.scale * self._whitened_mean).view(-1, K, K)

    def weights_cov(self) -> torch.Tensor:
        """Posterior covariance of the weights, ``Cov[w] = D A_v^-1 D = A^-1``: ``(B, M, M)``.

        Costs ``O(M^3)`` per element. Its Cholesky factor is ``D L^-T`` (upper triangular):
        ``Cov[w] = (D L^-T)(D L^-T)^T`` with :attr:`chol` ``= L``.
        """
        return _weights_cov(self.chol, self.scale)

    def deviation_coefficients(self, K: int) -> torch.Tensor:
        """Posterior mean of the deviation ``g`` in the planner's basis ``F_k``, ``k_d < K``.

        Without a margin the bases coincide and ``E[<g, F_k>] = E[w_k]``, the slice
        ``weights_mean()[:, :K, :K]`` (``K <= n_basis``); the planner's raw coefficients of the
        posterior mean map (``sum_cells phi F_k cell_area`` before clipping or density
        normalisation) are those of ``prior_map`` plus these, exactly when
        ``n_basis <= min(G1, G2)`` (module docstring). With a margin the bases differ and the
        coefficients are those raw cell sums of ``E[g]`` on the grid of ``prior_map``,
        ``f_P^T E[g] g_P cell_area`` with the planner's tables ``f_P (G1, K)``, ``g_P (G2, K)``
        (any ``K >= 1``), so the same identity holds exactly on that grid.

        Args:
            K: the planner's wave numbers per axis.

        Returns:
            ``(B, K, K)``.
        """
        if self.margin == (0.0, 0.0):
            if isinstance(K, bool) or not isinstance(K, int) or not 1 <= K <= self.n_basis:
                raise ValueError(
                    f"K must be an integer in [1, n_basis = {self.n_basis}] (the planner's basis "
                    f"must be part of the GP's), got {K!r}"
                )
            return self.weights_mean()[:, :K, :K].clone()
        if isinstance(K, bool) or not isinstance(K, int) or K < 1:
            raise ValueError(f"K must be an integer >= 1 (planner's wave numbers), got {K!r}")
        mean, _ = self.predict_grid(sd=False)
        x1, x2 = grid_centres(self.grid, self.lengths, dtype=self.dtype,
                              device=self.prior_map.device)
        fp, gp = cosine_table(x1, K, self.lengths[0]), cosine_table(x2, K, self.lengths[1])
        area = self.lengths[0] * self.lengths[1] / (self.grid[0] * self.grid[1])
        return fp.T @ (mean - self.prior_map) @ gp * area

    # ---- predictions ---------------------------------------------------------------------

    def predict(self, x) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and standard deviation of the latent ``f_b`` at points.

        ``E[f(x)] = m(x) + Phi(x) E[w]``, ``Var[f(x)] = |L^-1 D Phi(x)^T|^2`` (noise-free).

        Args:
            x: ``(B, Q, 2)`` query points in the box.

        Returns:
            ``(mean (B, Q), sd (B, Q))``.
        """
        B, M = self.batch_size, self.n_basis**2
        x = check_points(x, B, "x", self.lengths).to(self.dtype).to(self.prior_map.device)
        mean_w = self.scale * self._whitened_mean
        Q = x.shape[1]
        if Q == 0:
            return x.new_zeros(B, 0), x.new_zeros(B, 0)
        prior = lookup_map(self.prior_map, x, self.lengths, self.interpolation)
        step = max(1, _CHUNK // max(1, B * M))
        means, sds = [], []
        for q0 in range(0, Q, step):
            phi = _features(x[:, q0 : q0 + step], self.n_basis, self.lengths, self.margin)
            means.append(torch.einsum("bqm,bm->bq", phi, mean_w))
            rhs = (phi * self.scale[:, None, :]).transpose(1, 2)
            v = torch.linalg.solve_triangular(self.chol, rhs, upper=False)
            sds.append(v.square().sum(dim=1).sqrt())
        return prior + torch.cat(means, dim=1), torch.cat(sds, dim=1)

    def predict_grid(self, *, sd: bool = True):
        """Posterior mean and standard deviation of ``f_b`` at the cell centres of ``prior_map``.

        Separable in the per-axis tables ``f (G1, K)``, ``g (G2, K)`` of the GP's basis:
        ``E[f] = prior_map + f E[w] g^T`` and, with ``C = Cov[w]`` viewed as
        ``C[a, c, a', c']``,

            Var[f(x_ij)] = sum_{c, c'} g[j, c] g[j, c'] H[i, c, c'],
            H[i, c, c']  = sum_{a, a'} f[i, a] f[i, a'] C[a, c, a', c'],

        two matrix products per element, ``(K^2, K^2) x (K^2, G1)`` and
        ``(G1, K^2) x (K^2, G2)`` (``O(G1 K^4 + G1 G2 K^2)`` after the ``O(M^3)`` covariance),
        with the row-wise outer products ``f (x) f`` ``(G1, K^2)`` and ``g (x) g`` ``(G2, K^2)``.

        Args:
            sd: also compute the standard deviation (the costly part); else it is ``None``.

        Returns:
            ``(mean (B, G1, G2), sd (B, G1, G2) or None)``.
        """
        B, K = self.batch_size, self.n_basis
        x1, x2 = grid_centres(self.grid, self.lengths, dtype=self.dtype,
                              device=self.prior_map.device)
        f = _axis_table(x1, K, self.lengths[0], self.margin[0])
        g = _axis_table(x2, K, self.lengths[1], self.margin[1])
        mean = self.prior_map + f @ self.weights_mean() @ g.T
        if not sd:
            return mean, None
        G1, G2 = self.grid
        ff = (f[:, :, None] * f[:, None, :]).reshape(G1, K * K)  # [i, (a, a')]
        gg = (g[:, :, None] * g[:, None, :]).reshape(G2, K * K)  # [j, (c, c')]
        step = max(1, _CHUNK // (K**4))
        out = []
        for b0 in range(0, B, step):
            C = _weights_cov(self.chol[b0 : b0 + step], self.scale[b0 : b0 + step])
            # C[b, (a, c), (a', c')] -> [b, (c, c'), (a, a')]
            nb = C.shape[0]
            C = C.reshape(nb, K, K, K, K).permute(0, 2, 4, 1, 3).reshape(nb, K * K, K * K)
            H = torch.matmul(ff, C.transpose(1, 2))  # [b, i, (c, c')]
            var = torch.matmul(H, gg.T)  # [b, i, j]
            out.append(var.clamp_min_(0.0).sqrt_())
        return mean, torch.cat(out, dim=0)


def reduced_rank_prior(prior_map, *, n_basis: int, length_scale, signal_var, noise_var,
                       lengths=(1.0, 1.0), kernel: str = "se", interpolation: str = "nearest",
                       margin=0.0, dtype=torch.float64) -> ReducedRankPosterior:
    """The reduced-rank GP belief before any observation (``A_v = I``, ``b_v = 0``).

    Its mean is ``prior_map`` and its standard deviation ``sqrt(sum_k S_k F_k(x)^2)``, that of
    the truncated kernel (module docstring).

    Args:
        prior_map: ``(B, G1, G2)`` prior mean maps ``m_b`` (the planner's prior maps).
        n_basis: ``K_gp`` wave numbers per axis (``M = K_gp^2`` weights).
        length_scale: ``l``, a scalar or ``(B,)``, domain units.
        signal_var: ``s_f^2``, a scalar or ``(B,)``.
        noise_var: ``s_n^2 > 0``, a scalar or ``(B,)``.
        lengths: ``(L1, L2)`` of the domain.
        kernel: ``"se"`` (squared exponential) or ``"matern52"``.
        interpolation: prior-mean lookup at observation points, ``"nearest"`` or
            ``"bilinear"``.
        margin: ``Delta >= 0`` or ``(Delta1, Delta2)``, domain units: use the basis of the box
            enlarged by it on every side, which moves the Neumann walls away from the domain
            (``Delta >= 3 l`` makes the kernel stationary on the whole domain; module docstring).
            Default 0: the planner's own basis.
        dtype: working dtype, ``torch.float64`` (default) or ``torch.float32``.

    Returns:
        :class:`ReducedRankPosterior` on the device of ``prior_map``.
    """
    n_basis = check_integer(n_basis, name="n_basis", minimum=1, wrong_type=ValueError)
    lengths = check_lengths(lengths)
    margin = check_margin(margin)
    box = tuple(L + 2.0 * m for L, m in zip(lengths, margin, strict=True))
    check_choice(kernel, KERNELS, name="kernel")
    check_choice(interpolation, INTERPOLATIONS, name="interpolation")
    dtype = check_dtype(dtype)
    m = check_prior_map(prior_map, dtype)
    B, device = m.shape[0], m.device
    kw = dict(dtype=dtype, device=device)
    ell = per_element(length_scale, B, "length_scale", **kw)
    sf2 = per_element(signal_var, B, "signal_var", **kw)
    sn2 = per_element(noise_var, B, "noise_var", **kw)
    M = n_basis**2
    # S_k in float64 (no spurious underflow), then the working dtype
    S = _spectrum(n_basis, box, ell.double(), sf2.double(), kernel).flatten(1)
    eye = torch.eye(M, **kw).expand(B, M, M).clone()
    return ReducedRankPosterior(
        n_basis=n_basis, lengths=lengths, margin=margin, kernel=kernel,
        interpolation=interpolation,
        prior_map=m, length_scale=ell, signal_var=sf2, noise_var=sn2,
        scale=S.sqrt().to(dtype), precision=eye, information=torch.zeros(B, M, **kw),
        chol=eye.clone(), n_obs=torch.zeros(B, dtype=torch.int64, device=device),
    )


def reduced_rank_posterior(prior_map, x, y, mask=None, *, n_basis: int, length_scale,
                           signal_var, noise_var, lengths=(1.0, 1.0), kernel: str = "se",
                           interpolation: str = "nearest", margin=0.0,
                           dtype=torch.float64) -> ReducedRankPosterior:
    """The reduced-rank GP belief conditioned on one batch of observations.

    ``reduced_rank_prior(prior_map, ...).update(x, y, mask)``; see :func:`reduced_rank_prior`
    for the keyword arguments and :meth:`ReducedRankPosterior.update` for ``x (B, n, 2)``,
    ``y (B, n)`` and ``mask (B, n)``.
    """
    prior = reduced_rank_prior(
        prior_map, n_basis=n_basis, length_scale=length_scale, signal_var=signal_var,
        noise_var=noise_var, lengths=lengths, kernel=kernel, interpolation=interpolation,
        margin=margin, dtype=dtype,
    )
    return prior.update(x, y, mask)
