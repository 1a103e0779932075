"""Scores of GP hyperparameters over a candidate grid: the evidence and the leave-one-out fit.

For an SE kernel with a candidate length scale ``l``, signal sd ``s`` and noise sd ``sigma``,

    K = s^2 C_l + sigma^2 D,      C_l[p, q] = exp(-|x_p - x_q|^2 / (2 l^2)),

(``D = diag(noise_weight)``, per-observation noise weights, default 1) and optionally a linear
trend ``H beta``, ``beta ~ N(0, diag(b))``, marginalised (``K_y = K + H diag(b) H^T``), two
scores of the residuals ``r``:

* :func:`evidence_grid`, the log marginal likelihood ``log p(r | X)`` (Rasmussen & Williams,
  "Gaussian Processes for Machine Learning", 2006, eq. 5.8);
* :func:`loo_grid`, the leave-one-out log predictive density ``sum_p log p(r_p | r_-p, X)``
  (ibid. eq. 5.10-5.12): with ``alpha = K_y^-1 r`` and ``d_p = [K_y^-1]_pp``, the prediction
  of ``r_p`` from the other points has mean ``r_p - alpha_p / d_p`` and variance ``1 / d_p``,
  so ``log p(r_p | r_-p) = log(d_p) / 2 - alpha_p^2 / (2 d_p) - log(2 pi) / 2``. It scores
  how well each point is predicted by the others, so a residual that does not carry from one
  sample to the next (an error that flips sign within the samples' spacing, say) gets a small
  kernel rather than one the evidence would accept.

Both from one symmetric eigendecomposition per length scale, ``D^-1/2 C_l D^-1/2 = Q diag(lambda)
Q^T``, which gives every ``(s, sigma)``: ``K^-1 = D^-1/2 Q diag(1 / (s^2 lambda + sigma^2)) Q^T
D^-1/2``. Padded points (mask False) have zero rows in ``C``, so they add eigenvalues 0 whose
contribution is taken out again: they add nothing.
"""

from __future__ import annotations

import math

import torch

from .exact import _as_f64, scaled_sq_dist

__all__ = ["evidence_grid", "loo_grid"]


def _eigen_candidates(train_x, resid, train_mask, length_scales, signal_sds, noise_sds,
                      noise_weight, trend):
    """The shared preparation of both scores: per length scale the eigenbasis quantities.

    Returns ``(common, per_length_scale)``: ``common`` a dict (``w``, ``dw``, ``n``, ``n_real``,
    ``v2``, ``b``), and a generator of dicts (``Q`` ``(B, n, n)``, ``rh`` ``(B, n)``, ``den``
    ``(B, S, V, n)``, ``inv = 1 / den``, and with a trend ``Hh = Q^T H`` ``(B, n, P)``, ``u =
    H^T K^-1 r`` ``(B, S, V, P)`` and the Cholesky factor of ``A = diag(b)^-1 + H^T K^-1 H``
    ``(B, S, V, P, P)``) in the order of ``length_scales``."""
    tx = _as_f64(train_x, "train_x", "(B, n, F)")
    B, n, _ = tx.shape
    mask = torch.as_tensor(train_mask).to(torch.bool)
    w = mask.to(torch.float64)
    zero = torch.zeros((), dtype=torch.float64)
    tx = torch.where(mask[..., None], tx, zero)
    r = torch.where(mask, _as_f64(resid, "resid", "(B, n)"), zero)
    dw = (torch.ones(B, n, dtype=torch.float64) if noise_weight is None
          else torch.where(mask, _as_f64(noise_weight, "noise_weight", "(B, n)"), 1.0))
    dh = dw.sqrt()
    s2 = torch.as_tensor(signal_sds, dtype=torch.float64).square().expand(B, -1)  # (B, S)
    v2 = torch.as_tensor(noise_sds, dtype=torch.float64).square().expand(B, -1)   # (B, V)
    sq = scaled_sq_dist(tx, tx)
    outer = (w / dh)[:, :, None] * (w / dh)[:, None, :]
    rs = r / dh
    H = b = None
    if trend is not None:
        H = _as_f64(trend[0], "trend", "(B, n, P)") * (w / dh)[..., None]
        b = torch.as_tensor(trend[1], dtype=torch.float64).expand(B, H.shape[-1])
    common = {"w": w, "dw": dw, "n": n, "n_real": w.sum(-1), "v2": v2, "b": b}

    def per_length_scale():
        for ell in torch.as_tensor(length_scales, dtype=torch.float64).tolist():
            lam, Q = torch.linalg.eigh(torch.exp(-sq / (2.0 * ell * ell)) * outer)
            lam = lam.clamp_min(0.0)
            rh = (Q.transpose(1, 2) @ rs[..., None])[..., 0]
            den = s2[:, :, None, None] * lam[:, None, None, :] + v2[:, None, :, None]
            out = {"Q": Q, "rh": rh, "den": den, "inv": 1.0 / den}
            if H is not None:
                Hh = Q.transpose(1, 2) @ H
                inv = out["inv"]
                A = (torch.diag_embed(1.0 / b)[:, None, None]
                     + torch.einsum("bnp,bnq,bsvn->bsvpq", Hh, Hh, inv))
                out.update(Hh=Hh, u=torch.einsum("bnp,bn,bsvn->bsvp", Hh, rh, inv),
                           A_chol=torch.linalg.cholesky(A))
            yield out

    return common, per_length_scale()


def evidence_grid(train_x, resid, train_mask, *, length_scales, signal_sds, noise_sds,
                  noise_weight=None, trend=None, with_and_without: bool = False) -> torch.Tensor:
    """``log p(r | X)`` for every candidate of a grid of SE hyperparameters, ``(B, L, S, V)``
    (module docstring):

        log p(r) = -1/2 r^T K^-1 r - 1/2 log det K - n/2 log(2 pi),

    over ``l`` in ``length_scales`` ``(L,)``, ``s`` in ``signal_sds`` ``(B, S)`` or ``(S,)`` and
    ``sigma`` in ``noise_sds`` ``(B, V)`` or ``(V,)``; in the eigenbasis every ``(s, sigma)``
    costs ``O(n)``: ``r^T K^-1 r = sum_p (Q^T D^-1/2 r)_p^2 / (s^2 lambda_p + sigma^2)`` and
    ``log det K = sum_p log(s^2 lambda_p + sigma^2) + sum_p log D_p``. Same numbers as
    :func:`ergosense.belief.exact.log_marginal_likelihood` (test).

    ``trend``: ``(H (B, n, P), b (B, P))``, a linear trend with coefficients ``~ N(0, diag(b))``
    marginalised (:func:`ergosense.belief.exact_grid_posterior`): ``K_y = K + H diag(b) H^T``,
    by Woodbury and the determinant lemma with ``A = diag(b)^-1 + H^T K^-1 H``, ``u = H^T K^-1
    r``: ``r^T K_y^-1 r = r^T K^-1 r - u^T A^-1 u``, ``log det K_y = log det K + log det A +
    sum log b``; every ``K^-1`` again in the eigenbasis, ``O(n P^2)`` per candidate.
    ``with_and_without``: a last axis of the evidences, ``(B, L, S, V, 2)`` without the trend
    and with it from the same eigendecompositions (``(B, L, S, V, 1)`` without a trend).

    Args:
        train_x: ``(B, n, 2)``; resid, train_mask: ``(B, n)`` residuals ``y - m(X)`` and the
            mask of the real points.
    """
    c, grid = _eigen_candidates(train_x, resid, train_mask, length_scales, signal_sds,
                                noise_sds, noise_weight, trend)
    w, dw, n, n_real, v2, b = c["w"], c["dw"], c["n"], c["n_real"], c["v2"], c["b"]
    out = []
    for g in grid:
        rh, den = g["rh"], g["den"]
        quad = (rh.square()[:, None, None, :] / den).sum(-1)
        logdet = (torch.log(den).sum(-1) - (n - n_real)[:, None, None] * torch.log(v2)[:, None]
                  + (torch.log(dw) * w).sum(-1)[:, None, None])
        if trend is not None:
            A_chol = g["A_chol"]
            z = torch.linalg.solve_triangular(A_chol, g["u"][..., None], upper=False)[..., 0]
            quad_t = quad - z.square().sum(-1)
            logdet_t = (logdet + 2 * torch.log(A_chol.diagonal(dim1=-2, dim2=-1)).sum(-1)
                        + torch.log(b).sum(-1)[:, None, None])
            pairs = [(quad_t, logdet_t)]
            if with_and_without:
                pairs.insert(0, (quad, logdet))
        else:
            pairs = [(quad, logdet)]
        const = 0.5 * n_real[:, None, None] * math.log(2 * math.pi)
        scores = [-0.5 * q - 0.5 * ld - const for q, ld in pairs]
        out.append(torch.stack(scores, -1) if with_and_without else scores[0])
    return torch.stack(out, dim=1)


def loo_grid(train_x, resid, train_mask, *, length_scales, signal_sds, noise_sds,
             noise_weight=None, trend=None, with_and_without: bool = False) -> torch.Tensor:
    """The leave-one-out log predictive density ``sum_p log p(r_p | r_-p, X)`` for every
    candidate of a grid of SE hyperparameters, ``(B, L, S, V)``; the same arguments and shapes
    as :func:`evidence_grid` (module docstring).

    In the eigenbasis, with ``den = s^2 lambda + sigma^2`` and ``D^-1/2`` folded into ``Q``'s
    rows, ``alpha = D^-1/2 Q (rh / den)`` and ``d_p = D_p^-1 sum_j Q_pj^2 / den_j``; with a
    trend, ``K_y^-1 = K^-1 - M A^-1 M^T`` (``M = K^-1 H``, ``A`` as in :func:`evidence_grid`),
    so ``alpha_y = alpha - M A^-1 u`` and ``d_p`` loses ``M_p A^-1 M_p^T``. ``alpha_p^2 / d_p``
    and ``log d_p`` then read the same in the whitened points, but for ``log D_p``. ``O(n^2)``
    per candidate. A point with no other real point beside it is predicted by the prior
    alone (the formula's own limit). Real points only are summed.
    """
    c, grid = _eigen_candidates(train_x, resid, train_mask, length_scales, signal_sds,
                                noise_sds, noise_weight, trend)
    w, dw, n_real = c["w"], c["dw"], c["n_real"]
    const = 0.5 * n_real[:, None, None] * math.log(2 * math.pi)
    log_dw = (torch.log(dw) * w).sum(-1)[:, None, None]
    out = []
    for g in grid:
        Q, rh, inv = g["Q"], g["rh"], g["inv"]
        alpha = torch.einsum("bpn,bsvn->bsvp", Q, rh[:, None, None, :] * inv)  # whitened
        diag = torch.einsum("bpn,bsvn->bsvp", Q.square(), inv)
        variants = [(alpha, diag)]
        if trend is not None:
            A_chol = g["A_chol"]
            M = torch.einsum("bpn,bnq,bsvn->bsvpq", Q, g["Hh"], inv)  # K^-1 H, whitened (b,s,v,n,P)
            half = torch.linalg.solve_triangular(A_chol, M.transpose(-1, -2), upper=False)
            coef = torch.cholesky_solve(g["u"][..., None], A_chol)[..., 0]  # A^-1 u
            with_trend = (alpha - (M @ coef[..., None])[..., 0], diag - half.square().sum(-2))
            variants = [with_trend] if not with_and_without else [(alpha, diag), with_trend]
        scores = []
        for a, d in variants:
            per_point = 0.5 * torch.log(d) - 0.5 * a.square() / d
            scores.append((per_point * w[:, None, None, :]).sum(-1) - 0.5 * log_dw - const)
        out.append(torch.stack(scores, -1) if with_and_without else scores[0])
    return torch.stack(out, dim=1)
