"""Batched exact Gaussian-process regression (float64), the reference for the reduced-rank belief.

For each batch element ``b``, training inputs ``X_b`` ``(n, F)`` with a mask of the real ones,
targets ``y_b`` ``(n,)``, prior means ``m_b`` at the training and query inputs, and the
squared-exponential kernel with automatic relevance determination (SE-ARD),

    k(a, a') = s_f^2 exp(-|(a - a') / l|^2 / 2),

(or Matern-5/2 in the same scaled distance ``r = |(a - a') / l|``,
``k = s_f^2 (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)``), the latent (noise-free) posterior at a
query ``x`` is

    K       = k(X, X) + (s_n^2 + eps s_f^2) I,                 eps = 1e-10 (jitter),
    E[f(x)] = m(x) + k(x, X) K^-1 (y - m(X)),
    Var[f(x)] = k(x, x) - k(x, X) K^-1 k(X, x)                 (clipped at 0),

computed with a batched Cholesky factor ``K = L L^T``: ``Var = k(x, x) - |L^-1 k(X, x)|^2``.
Padded training points (mask False) contribute nothing: their rows and columns of ``K`` are those
of the identity, their residuals and cross-covariances are 0, so any values they hold (NaN
included) are ignored. Cost per element: ``O(n^3 / 3)`` for the factor and ``O(n^2 Q)`` for the
variances at ``Q`` queries, which are processed in chunks to bound the memory.

This is the direct ``O(n^3)`` counterpart of the reduced-rank approximation of Solin & Sarkka,
"Hilbert space methods for reduced-rank Gaussian process regression", Statistics and Computing
2020 (:mod:`ergosense.belief.reduced_rank`), whose kernel tends to this one inside the domain.
"""

from __future__ import annotations

import math

import numpy as np
import torch

__all__ = ["exact_grid_posterior", "exact_posterior", "kernel_matrix",
           "log_marginal_likelihood", "posterior_variance", "shared_trend"]

_KERNELS = ("se", "matern52")
_JITTER = 1e-10
_CHUNK = 1 << 22


def _as_f64(value, name: str, shape_hint: str) -> torch.Tensor:
    t = torch.as_tensor(value)
    if t.is_complex() or t.dtype == torch.bool:
        raise ValueError(f"{name} must be a real tensor {shape_hint}, got dtype {t.dtype}")
    return t.to(torch.float64)


def hyperparameter(value, B: int, name: str, *, zero_ok: bool = False) -> torch.Tensor:
    """A scalar or ``(B,)`` variance as ``(B,)`` float64, checked finite and positive."""
    t = torch.as_tensor(value, dtype=torch.float64).detach().cpu()
    if t.ndim > 1 or (t.ndim == 1 and t.shape[0] not in (1, B)):
        raise ValueError(
            f"{name} must be a scalar or have shape ({B},), got shape {tuple(t.shape)}"
        )
    bad = ~torch.isfinite(t) | ((t < 0) if zero_ok else (t <= 0))
    if bool(bad.any()):
        what = "finite numbers >= 0" if zero_ok else "positive finite numbers"
        shown = t.item() if t.ndim == 0 else t[bad][0].item()
        raise ValueError(f"{name} must be {what}, got {shown!r}")
    return t.expand(B).clone()


def _length_scale(value, B: int, F: int) -> torch.Tensor:
    """``l`` as ``(B, F)`` float64 from a scalar, ``(F,)`` or ``(B, F)``."""
    t = torch.as_tensor(value, dtype=torch.float64).detach().cpu()
    if t.ndim == 0 or (t.ndim == 1 and t.shape[0] in (1, F)):
        t = t.reshape(1, -1).expand(B, F)
    elif not (t.ndim == 2 and t.shape[0] in (1, B) and t.shape[1] in (1, F)):
        raise ValueError(
            f"length_scale must be a scalar, ({F},) or ({B}, {F}), got shape {tuple(t.shape)}"
        )
    t = t.expand(B, F)
    bad = ~torch.isfinite(t) | (t <= 0)
    if bool(bad.any()):
        raise ValueError(f"length_scale must be positive finite numbers, got {t[bad][0].item()!r}")
    return t.clone()


def _point_noise(value, B: int, n: int) -> torch.Tensor:
    """A noise variance as ``(B, n)`` float64: a scalar or ``(B,)`` (homoscedastic) or ``(B, n)``
    (one per observation), checked finite and ``>= 0``."""
    t = torch.as_tensor(value, dtype=torch.float64).detach().cpu()
    if t.ndim == 2:
        if tuple(t.shape) != (B, n):
            raise ValueError(f"noise_var must be a scalar, ({B},) or ({B}, {n}), got shape "
                             f"{tuple(t.shape)}")
        if not bool((torch.isfinite(t) & (t >= 0)).all()):
            raise ValueError("noise_var must be finite numbers >= 0")
        return t.clone()
    return hyperparameter(value, B, "noise_var", zero_ok=True)[:, None].expand(B, n).clone()


def scaled_sq_dist(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``|a_p - b_q|^2`` ``(B, P, Q)`` feature by feature (no cancellation of a Gram product)."""
    d2 = (a[:, :, None, 0] - b[:, None, :, 0]).square()
    for f in range(1, a.shape[2]):
        d2.add_((a[:, :, None, f] - b[:, None, :, f]).square())
    return d2


def _kernel(a, b, ell, sf2, kernel: str) -> torch.Tensor:
    d2 = scaled_sq_dist(a / ell[:, None, :], b / ell[:, None, :])
    if kernel == "se":
        return sf2[:, None, None] * torch.exp(-0.5 * d2)
    r5 = torch.sqrt(5.0 * d2)
    return sf2[:, None, None] * (1.0 + r5 + r5.square() / 3.0) * torch.exp(-r5)


def _check_kernel(kernel) -> str:
    if not isinstance(kernel, str) or kernel not in _KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; expected one of {list(_KERNELS)}")
    return kernel


def _masked_cholesky(K: torch.Tensor, mask: torch.Tensor, noise_var: torch.Tensor,
                     signal_var: torch.Tensor, jitter: float) -> torch.Tensor:
    """The Cholesky factor of ``K + diag(s_n^2 + eps s_f^2)`` over the real points, the
    identity's rows and columns at the padded ones (module docstring).

    Args:
        K: ``(B, n, n)`` kernel matrix of the (zeroed where padded) inputs; its padded rows and
            columns are overwritten. mask: ``(B, n)``; noise_var: ``(B,)`` or ``(B, n)``;
            signal_var: ``(B,)``.
    """
    w = mask.to(torch.float64)
    K = K * (w[:, :, None] * w[:, None, :])
    sn2 = noise_var if noise_var.ndim == 2 else noise_var[:, None]
    diag = torch.where(mask, sn2 + (jitter * signal_var)[:, None],
                       torch.ones((), dtype=torch.float64))
    K.diagonal(dim1=1, dim2=2).add_(diag)
    return torch.linalg.cholesky(K)


def kernel_matrix(a, b, *, length_scale, signal_var, kernel: str = "se") -> torch.Tensor:
    """Batched kernel matrix ``k(a_p, b_q)`` (SE-ARD or Matern-5/2-ARD, module docstring).

    Args:
        a: ``(B, P, F)``; b: ``(B, Q, F)`` inputs.
        length_scale: ``l``, a scalar, ``(F,)`` or ``(B, F)``.
        signal_var: ``s_f^2``, a scalar or ``(B,)``.
        kernel: ``"se"`` or ``"matern52"``.

    Returns:
        ``(B, P, Q)`` float64.
    """
    _check_kernel(kernel)
    a = _as_f64(a, "a", "(B, P, F)")
    b = _as_f64(b, "b", "(B, Q, F)")
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[2] != b.shape[2]:
        raise ValueError(
            f"a and b must have shapes (B, P, F) and (B, Q, F), got {tuple(a.shape)} and "
            f"{tuple(b.shape)}"
        )
    B, _, F = a.shape
    ell = _length_scale(length_scale, B, F).to(a.device)
    sf2 = hyperparameter(signal_var, B, "signal_var").to(a.device)
    return _kernel(a, b, ell, sf2, kernel)


def exact_posterior(train_x, train_y, train_mask, query_x, *, length_scale, signal_var,
                    noise_var, mean_train=None, mean_query=None, kernel: str = "se",
                    jitter: float = _JITTER) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched exact GP posterior mean and latent variance (module docstring), float64.

    Args:
        train_x: ``(B, n, F)`` training inputs (``n`` may be 0).
        train_y: ``(B, n)`` targets.
        train_mask: ``(B, n)`` bool, True for real training points; ``None``: all real.
        query_x: ``(B, Q, F)`` query inputs.
        length_scale: ``l``, a scalar, ``(F,)`` or ``(B, F)``.
        signal_var: ``s_f^2``, a scalar or ``(B,)``.
        noise_var: ``s_n^2 >= 0``, a scalar or ``(B,)``.
        mean_train: ``(B, n)`` prior mean at the training inputs, or ``None`` for 0.
        mean_query: ``(B, Q)`` prior mean at the queries, or ``None`` for 0.
        kernel: ``"se"`` (default) or ``"matern52"``.
        jitter: ``eps``, added as ``eps s_f^2`` to the diagonal of ``K``.

    Returns:
        ``(mean (B, Q), var (B, Q))`` float64 on the device of ``train_x``; ``var`` is the
        latent variance (add ``s_n^2`` for the predictive variance of an observation).
    """
    _check_kernel(kernel)
    tx = _as_f64(train_x, "train_x", "(B, n, F)")
    qx = _as_f64(query_x, "query_x", "(B, Q, F)")
    if tx.ndim != 3:
        raise ValueError(f"train_x must have shape (B, n, F), got {tuple(tx.shape)}")
    B, n, F = tx.shape
    device = tx.device
    if qx.ndim != 3 or qx.shape[0] != B or qx.shape[2] != F:
        raise ValueError(
            f"query_x must have shape ({B}, Q, {F}) to match train_x, got {tuple(qx.shape)}"
        )
    qx = qx.to(device)
    Q = qx.shape[1]
    ty = _as_f64(train_y, "train_y", "(B, n)").to(device)
    if tuple(ty.shape) != (B, n):
        raise ValueError(f"train_y must have shape ({B}, {n}), got {tuple(ty.shape)}")
    if train_mask is None:
        mask = torch.ones(B, n, dtype=torch.bool, device=device)
    else:
        mask = torch.as_tensor(train_mask)
        if mask.dtype != torch.bool:
            raise ValueError(
                f"train_mask must be a bool tensor (True = real point), got dtype {mask.dtype}"
            )
        if tuple(mask.shape) != (B, n):
            raise ValueError(f"train_mask must have shape ({B}, {n}), got {tuple(mask.shape)}")
        mask = mask.to(device)
    mt = None
    if mean_train is not None:
        mt = _as_f64(mean_train, "mean_train", "(B, n)").to(device)
        if tuple(mt.shape) != (B, n):
            raise ValueError(f"mean_train must have shape ({B}, {n}), got {tuple(mt.shape)}")
    mq = torch.zeros(B, Q, dtype=torch.float64, device=device)
    if mean_query is not None:
        mq = _as_f64(mean_query, "mean_query", "(B, Q)").to(device)
        if tuple(mq.shape) != (B, Q):
            raise ValueError(f"mean_query must have shape ({B}, {Q}), got {tuple(mq.shape)}")
        if not bool(torch.isfinite(mq).all()):
            raise ValueError("mean_query contains NaN/inf; expected finite values")
    ell = _length_scale(length_scale, B, F).to(device)
    sf2 = hyperparameter(signal_var, B, "signal_var").to(device)
    sn2 = hyperparameter(noise_var, B, "noise_var", zero_ok=True).to(device)
    if not (isinstance(jitter, int | float) and math.isfinite(jitter) and jitter >= 0):
        raise ValueError(f"jitter must be a finite number >= 0, got {jitter!r}")
    if not bool(torch.isfinite(qx).all()):
        raise ValueError("query_x contains NaN/inf; expected finite inputs")
    live = tx[mask]
    if not bool(torch.isfinite(live).all()):
        raise ValueError("train_x contains NaN/inf at unmasked points; expected finite inputs")
    if not bool(torch.isfinite(ty[mask]).all()):
        raise ValueError("train_y contains NaN/inf at unmasked points; expected finite targets")
    if mt is not None and not bool(torch.isfinite(mt[mask]).all()):
        raise ValueError("mean_train contains NaN/inf at unmasked points; expected finite values")

    var = sf2[:, None].expand(B, Q).clone()
    if n == 0 or Q == 0 or not bool(mask.any()):
        return mq.clone(), var
    zero = torch.zeros((), dtype=torch.float64, device=device)
    tx = torch.where(mask[..., None], tx, zero)
    resid = torch.where(mask, ty - (mt if mt is not None else zero), zero)
    w = mask.to(torch.float64)
    L = _masked_cholesky(_kernel(tx, tx, ell, sf2, kernel), mask, sn2, sf2, jitter)
    alpha = torch.cholesky_solve(resid[..., None], L)  # (B, n, 1)
    mean = mq.clone()
    step = max(1, _CHUNK // max(1, B * n))
    for q0 in range(0, Q, step):
        kq = _kernel(tx, qx[:, q0 : q0 + step], ell, sf2, kernel) * w[..., None]  # (B, n, q)
        mean[:, q0 : q0 + step] += (kq * alpha).sum(dim=1)
        v = torch.linalg.solve_triangular(L, kq, upper=False)
        var[:, q0 : q0 + step] -= v.square().sum(dim=1)
    return mean, var.clamp_min_(0.0)


def posterior_variance(query, train, *, length_scale, signal_var: float = 1.0,
                       noise_var: float = 1e-2) -> np.ndarray:
    """Latent posterior variance of a zero-mean GP with an SE (RBF) kernel, one input set.

    ``k(a, b) = s_f^2 exp(-|(a - b) / l|^2 / 2)``;
    ``var(x) = k(x, x) - k_x^T (K + (s_n^2 + 1e-10 s_f^2) I)^-1 k_x`` with ``K = k(X, X)`` over
    the training inputs, clipped at 0. It does not depend on the observed values, so no targets
    are needed. :func:`exact_posterior` with ``B = 1``.

    Args:
        query: ``(Q, F)`` inputs (a single point may be given as ``(F,)``).
        train: ``(n, F)`` training inputs (``n`` may be 0).
        length_scale: scalar or ``(F,)`` kernel length scales ``l``.
        signal_var: ``s_f^2``; noise_var: observation noise ``s_n^2``.

    Returns:
        ``(Q,)`` float64 numpy variances in ``[0, s_f^2]``.
    """
    q = np.atleast_2d(np.asarray(query, dtype=np.float64))
    if q.ndim != 2:
        raise ValueError(f"query must have shape (Q, F), got {q.shape}")
    F = q.shape[1]
    x = np.asarray(train, dtype=np.float64)
    if x.size % max(F, 1) or (x.ndim == 2 and x.shape[1] != F):
        raise ValueError(f"train must have shape (n, {F}) to match query, got {x.shape}")
    x = x.reshape(-1, F)
    ell = np.asarray(length_scale, dtype=np.float64)
    if ell.ndim > 1 or (ell.ndim == 1 and ell.shape[0] not in (1, F)):
        raise ValueError(f"length_scale must be a scalar or ({F},), got shape {ell.shape}")
    ell = np.broadcast_to(ell, (F,))
    if not np.all(np.isfinite(ell) & (ell > 0)):
        raise ValueError(f"length_scale must be positive, got {length_scale!r}")
    if not (math.isfinite(float(signal_var)) and float(signal_var) > 0):
        raise ValueError(f"signal_var must be positive, got {signal_var!r}")
    if not (math.isfinite(float(noise_var)) and float(noise_var) >= 0):
        raise ValueError(f"noise_var must be >= 0, got {noise_var!r}")
    if x.shape[0] == 0:
        return np.full(q.shape[0], float(signal_var))
    _, var = exact_posterior(
        torch.from_numpy(x)[None], torch.zeros(1, x.shape[0], dtype=torch.float64), None,
        torch.from_numpy(q)[None], length_scale=torch.from_numpy(ell.copy()),
        signal_var=float(signal_var), noise_var=float(noise_var),
    )
    return var[0].numpy()


def log_marginal_likelihood(train_x, train_y, train_mask, *, length_scale, signal_var,
                            noise_var, mean_train=None, kernel: str = "se",
                            jitter: float = _JITTER, correlation=None) -> torch.Tensor:
    """``log p(y | X)`` per batch element, ``(B,)`` float64 (the evidence of the hyperparameters):

        log p(y) = -1/2 r^T K^-1 r - sum_i log L_ii - n/2 log(2 pi),   r = y - m(X),

    with ``K = L L^T`` as in :func:`exact_posterior` and only the unmasked points counted (a
    padded point's row of ``K`` is the identity's and its residual 0, so it adds nothing).
    ``correlation``: the ``(B, n, n)`` unit-variance kernel matrix of the inputs,
    ``K = s_f^2 correlation + ...`` (reused across signal variances; ``length_scale`` and
    ``kernel`` are then not used).
    """
    _check_kernel(kernel)
    tx = _as_f64(train_x, "train_x", "(B, n, F)")
    if tx.ndim != 3:
        raise ValueError(f"train_x must have shape (B, n, F), got {tuple(tx.shape)}")
    B, n, F = tx.shape
    ty = _as_f64(train_y, "train_y", "(B, n)")
    mask = (torch.ones(B, n, dtype=torch.bool) if train_mask is None
            else torch.as_tensor(train_mask).to(torch.bool))
    if n == 0:
        return torch.zeros(B, dtype=torch.float64)
    ell = _length_scale(length_scale, B, F)
    sf2 = hyperparameter(signal_var, B, "signal_var")
    sn2 = hyperparameter(noise_var, B, "noise_var", zero_ok=True)
    zero = torch.zeros((), dtype=torch.float64)
    tx = torch.where(mask[..., None], tx, zero)
    mt = zero if mean_train is None else _as_f64(mean_train, "mean_train", "(B, n)")
    resid = torch.where(mask, ty - mt, zero)
    w = mask.to(torch.float64)
    K = (sf2[:, None, None] * _as_f64(correlation, "correlation", "(B, n, n)")
         if correlation is not None else _kernel(tx, tx, ell, sf2, kernel))
    L = _masked_cholesky(K, mask, sn2, sf2, jitter)
    z = torch.linalg.solve_triangular(L, resid[..., None], upper=False)[..., 0]
    logdet = torch.log(L.diagonal(dim1=1, dim2=2)).sum(-1)  # padded rows: log 1 = 0
    return -0.5 * z.square().sum(-1) - logdet - 0.5 * w.sum(-1) * math.log(2 * math.pi)


def exact_grid_posterior(train_x, train_y, train_mask, centres, *, length_scale, signal_var,
                         noise_var, mean_train, prior_map, trend=None,
                         trend_information: bool = False, jitter: float = _JITTER):
    """:func:`exact_posterior` with the SE kernel at every cell centre of a grid, separably.

    On a grid the SE kernel factors over the axes, ``k(x, c_ij) = s_f^2 e_1[x, i] e_2[x, j]``
    with ``e_d[x, i] = exp(-(x_d - c_{d,i})^2 / (2 l^2))``, so the posterior mean is
    ``prior + s_f^2 e_1^T diag(alpha) e_2`` (one ``(G1, n) x (n, G2)`` product per element) and
    the kernel between the training points and the ``G1 G2`` cells costs ``n (G1 + G2)``
    exponentials instead of ``n G1 G2``. Same numbers as :func:`exact_posterior`.

    ``trend``: ``(H (B, n, P), H_grid (B, P, G1, G2), b (B, P))``, a linear trend
    ``f = prior + H beta + g`` with Gaussian coefficients ``beta ~ N(0, diag(b))`` marginalised
    (Rasmussen & Williams 2006, sec. 2.7; the GP with kernel ``k + H diag(b) H^T``): with
    ``K0 = k(X, X) + noise``, ``A = diag(b)^-1 + H^T K0^-1 H``,
    ``beta_bar = A^-1 H^T K0^-1 r``,

        E[f(x)]   = prior(x) + h(x)^T beta_bar + k(x, X) K0^-1 (r - H beta_bar),
        Var[f(x)] = k(x, x) - k(x, X) K0^-1 k(X, x) + R(x)^T A^-1 R(x),
        R(x)      = h(x) - H^T K0^-1 k(X, x).

    ``trend_information`` (with a trend): also what a shared part of the coefficients needs
    (:func:`shared_trend`). If the coefficients' prior mean is itself ``beta_0`` (here 0), the
    posterior mean is linear in it, ``E[f(x) | beta_0] = E[f(x) | 0] + G(x)^T beta_0`` with
    ``G(x) = (I + C diag(b))^-1 R(x)``, ``C = H^T K0^-1 H``, and what the data say about
    ``beta_0`` (``r ~ N(H beta_0, K0 + H diag(b) H^T)``) is the information matrix
    ``J = H^T (K0 + H diag(b) H^T)^-1 H = C (I + diag(b) C)^-1`` and vector
    ``j = H^T (K0 + H diag(b) H^T)^-1 r = (I + C diag(b))^-1 H^T K0^-1 r`` (Woodbury; both
    written without ``diag(b)^-1``, so they hold as ``b -> 0``). The coefficients' posterior
    mean is ``beta_bar + (I + diag(b) C)^-1 beta_0`` (``beta_bar`` at ``beta_0 = 0``).

    Args:
        train_x: ``(B, n, 2)``; train_y, train_mask, mean_train: ``(B, n)``.
        centres: ``(c1 (G1,), c2 (G2,))`` cell centres.
        length_scale, signal_var: ``(B,)`` (or scalars); noise_var: ``(B,)``, a scalar, or
            ``(B, n)`` one variance per observation (heteroscedastic noise).
        prior_map: ``(B, G1, G2)`` the prior mean on the grid.
        trend: ``None`` (no trend) or the triple above.
    Returns:
        ``(mean, var)``, each ``(B, G1, G2)`` float64 (latent variance); with
        ``trend_information`` also ``(G (B, P, G1, G2), J (B, P, P), j (B, P), beta_bar
        (B, P), (I + diag(b) C)^-1 (B, P, P))``.
    """
    tx = _as_f64(train_x, "train_x", "(B, n, 2)")
    B, n, _ = tx.shape
    c1, c2 = (_as_f64(c, "centres", "(G,)") for c in centres)
    prior = _as_f64(prior_map, "prior_map", "(B, G1, G2)")
    G1, G2 = c1.shape[0], c2.shape[0]
    ell = torch.as_tensor(length_scale, dtype=torch.float64).reshape(-1).expand(B)
    sf2 = hyperparameter(signal_var, B, "signal_var")
    sn2 = _point_noise(noise_var, B, n)
    mask = torch.as_tensor(train_mask).to(torch.bool)
    var = sf2[:, None, None].expand(B, G1, G2).clone()
    if trend is not None:
        H, H_grid, b = (_as_f64(t, "trend", "(H, H_grid, b)") for t in trend)
    if trend_information and trend is None:
        raise ValueError("trend_information needs a trend")
    if n == 0 or not bool(mask.any()):
        if trend is not None:  # R = h, A = diag(b)^-1
            var += (b[:, :, None, None] * H_grid.square()).sum(1)
        if trend_information:  # C = 0
            P = H_grid.shape[1]
            zero = torch.zeros(B, P, dtype=torch.float64)
            return prior.clone(), var, (H_grid.clone(), torch.zeros(B, P, P, dtype=torch.float64),
                                        zero, zero.clone(),
                                        torch.eye(P, dtype=torch.float64).expand(B, P, P).clone())
        return prior.clone(), var
    zero = torch.zeros((), dtype=torch.float64)
    tx = torch.where(mask[..., None], tx, zero)
    resid = torch.where(mask, _as_f64(train_y, "train_y", "(B, n)")
                        - _as_f64(mean_train, "mean_train", "(B, n)"), zero)
    w = mask.to(torch.float64)
    ell2 = (2.0 * ell.square())[:, None, None]
    L = _masked_cholesky(sf2[:, None, None] * torch.exp(-scaled_sq_dist(tx, tx) / ell2), mask,
                         sn2, sf2, jitter)
    e1 = torch.exp(-(tx[..., 0, None] - c1).square() / ell2) * w[..., None]  # (B, n, G1)
    e2 = torch.exp(-(tx[..., 1, None] - c2).square() / ell2) * w[..., None]  # (B, n, G2)

    def at_grid(u):  # k(x, X) u on the grid for u (B, n): (B, G1, G2)
        return sf2[:, None, None] * torch.bmm(e1.transpose(1, 2), u[..., None] * e2)

    alpha = torch.cholesky_solve(resid[..., None], L)[..., 0]  # (B, n)
    mean = prior.clone()
    if trend is not None:
        H = H * w[..., None]
        aH = torch.cholesky_solve(H, L)  # (B, n, P) K0^-1 H
        A = torch.diag_embed(1.0 / b) + H.transpose(1, 2) @ aH
        A_chol = torch.linalg.cholesky(A)
        beta = torch.cholesky_solve(aH.transpose(1, 2) @ resid[..., None], A_chol)[..., 0]
        alpha = alpha - (aH @ beta[..., None])[..., 0]
        mean += (beta[:, :, None, None] * H_grid).sum(1)
        R = H_grid - torch.stack([at_grid(aH[..., p]) for p in range(H.shape[-1])], dim=1)
        Rv = torch.linalg.solve_triangular(A_chol, R.reshape(B, R.shape[1], -1), upper=False)
        var += Rv.square().sum(1).reshape(B, G1, G2)
        if trend_information:
            P = H.shape[-1]
            C = H.transpose(1, 2) @ aH
            eye = torch.eye(P, dtype=torch.float64)
            d = (aH.transpose(1, 2) @ resid[..., None])[..., 0]
            shrink = torch.linalg.inv(eye + b[:, :, None] * C)  # (I + diag(b) C)^-1
            J = C @ shrink
            j = torch.linalg.solve(eye + C * b[:, None, :], d[..., None])[..., 0]
            G = torch.linalg.solve(eye + C * b[:, None, :], R.reshape(B, P, -1))
            info = (G.reshape(B, P, G1, G2), 0.5 * (J + J.transpose(1, 2)), j, beta, shrink)
    mean += at_grid(alpha)
    se1 = sf2[:, None, None] * e1
    for i in range(G1):  # one grid row at a time: (B, n, G2) cross-covariances
        kq = se1[:, :, i, None] * e2
        v = torch.linalg.solve_triangular(L, kq, upper=False)
        var[:, i] -= v.square().sum(dim=1)
    if trend_information:
        return mean, var.clamp_min_(0.0), info
    return mean, var.clamp_min_(0.0)


def shared_trend(G: torch.Tensor, J: torch.Tensor, j: torch.Tensor, members: torch.Tensor,
                 shared_var: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The correction of :func:`exact_grid_posterior` for trend coefficients shared by a set of
    batch elements (the sensors of one robot mission, say), ``beta_b = beta_0 + e_b`` with
    ``beta_0 ~ N(0, diag(b_0))`` common to a set and ``e_b ~ N(0, diag(b))`` each element's own
    (the ``b`` of the elements' posteriors). Given ``beta_0`` the elements are independent, so
    with ``beta_0``'s posterior from every element of its set,

        S_0 = (diag(b_0)^-1 + sum_b J_b)^-1,      m_0 = S_0 sum_b j_b,

    each element's posterior moves by ``E[f(x)] += G_b(x)^T m_0``, ``Var[f(x)] += G_b(x)^T S_0
    G_b(x)`` (exact: the mean is linear in ``beta_0``).

    Args:
        G: ``(B, P, G1, G2)``; J: ``(B, P, P)``; j: ``(B, P)``, from
            :func:`exact_grid_posterior` with ``trend_information``.
        members: ``(B,)`` int, each element's set (``-1``: in none, no correction).
        shared_var: ``(P,)`` ``b_0``, positive.
    Returns:
        ``(mean_shift, var_shift, m_0)``: ``(B, G1, G2)`` each, and each element's ``m_0``
        ``(B, P)`` (0 outside every set).
    """
    B, P = j.shape
    members = torch.as_tensor(members)
    inside = members >= 0
    sets = int(members.max()) + 1 if bool(inside.any()) else 0
    index = members.clamp_min(0)
    w = inside.to(torch.float64)
    precision = torch.diag_embed(1.0 / shared_var.to(torch.float64)).expand(sets, P, P).clone()
    precision.index_add_(0, index, J * w[:, None, None])
    vector = torch.zeros(sets, P, dtype=torch.float64).index_add_(0, index, j * w[:, None])
    chol = torch.linalg.cholesky(precision)
    m0 = torch.cholesky_solve(vector[..., None], chol)[..., 0][index] * w[:, None]  # (B, P)
    mean_shift = (G * m0[:, :, None, None]).sum(1)
    half = torch.linalg.solve_triangular(chol[index], G.reshape(B, P, -1), upper=False)
    var_shift = half.square().sum(1).reshape(mean_shift.shape) * w[:, None, None]
    return mean_shift, var_shift, m0
