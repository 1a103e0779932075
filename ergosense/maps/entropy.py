"""Entropy: Gaussian-process predictive entropy of in-situ samples given remote features
(SPEC 9)."""

from __future__ import annotations

import math

import numpy as np

from ..belief.exact import posterior_variance


def gp_posterior_variance(
    query, train, *, length_scale, signal_var: float = 1.0, noise_var: float = 1e-2
) -> np.ndarray:
    """Latent posterior variance of a zero-mean GP with an RBF kernel: the belief code's
    :func:`ergosense.belief.posterior_variance` (the same exact GP the closed loop uses).

    ``k(a, b) = s_f^2 exp(-|(a - b) / l|^2 / 2)``;
    ``var(x) = k(x, x) - k_x^T (K + s_n^2 I)^{-1} k_x`` with ``K = k(X, X)`` over the training
    inputs. It does not depend on the observed values, so no targets are needed.

    Args:
        query: ``(M, F)`` inputs; train: ``(n, F)`` training inputs (``n`` may be 0).
        length_scale: scalar or ``(F,)`` kernel length scales ``l``.
        signal_var: ``s_f^2``; noise_var: observation noise ``s_n^2``.

    Returns:
        ``(M,)`` variances in ``[0, s_f^2]``.
    """
    return posterior_variance(query, train, length_scale=length_scale, signal_var=signal_var,
                              noise_var=noise_var)


def predictive_entropy(variance, n_outputs: int = 1) -> np.ndarray:
    """Differential entropy of ``D`` independent Gaussian outputs, clipped at 0 (SPEC 9).

    ``H = max(0, D / 2 * log(2 pi e sigma^2))`` for each entry of ``variance`` (``sigma^2``, the
    predictive variance including observation noise).
    """
    var = np.asarray(variance, dtype=np.float64)
    if np.any(var <= 0):
        raise ValueError("predictive variances must be positive (add observation noise)")
    if isinstance(n_outputs, bool) or int(n_outputs) != n_outputs or n_outputs < 1:
        raise ValueError(f"n_outputs must be an integer >= 1, got {n_outputs!r}")
    return np.maximum(0.5 * int(n_outputs) * np.log(2.0 * math.pi * math.e * var), 0.0)


def threshold_entropy(entropy, threshold: float = 0.75) -> np.ndarray:
    """Scale to ``[0, 1]`` by the maximum and set values ``>= threshold`` to 1 (paper Sec. IV-B).

    ``h = H / max(H)``; ``h[h >= threshold] = 1``. If ``H`` is zero everywhere (no cell is
    uncertain) the map is uniform ones. Shape is preserved.
    """
    H = np.asarray(entropy, dtype=np.float64)
    if not 0.0 < float(threshold) <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold!r}")
    top = float(H.max())
    if top <= 0.0:
        return np.ones_like(H)
    h = H / top
    h[h >= threshold] = 1.0
    return h


def _minmax(a: np.ndarray) -> np.ndarray:
    lo, hi = float(a.min()), float(a.max())
    return np.zeros_like(a) if hi <= lo else (a - lo) / (hi - lo)


def entropy_map(
    features,
    samples,
    *,
    length_scale=(0.15, 0.5),
    signal_var: float = 1.0,
    noise_var: float = 1e-2,
    n_outputs: int = 1,
    threshold: float = 0.75,
) -> np.ndarray:
    """Entropy objective: predictive entropy of what in-situ samples would reveal (SPEC 9).

    An analogue of the paper's entropy map (Candela et al.: a model of in-situ AVIRIS-NG spectra
    given remote ASTER spectra; those data do not ship). Here a Gaussian process over the inputs
    ``[x1 / L1, x2 / L2, f_1, ..., f_F]`` (normalised cell position and remote features, each
    feature min-max scaled to ``[0, 1]`` over the grid) is conditioned on in-situ samples at the
    cells ``samples``. Each cell's predictive variance is ``sigma^2 = var(x) + s_n^2``
    (:func:`gp_posterior_variance`), its entropy for ``D = n_outputs`` independent outputs is
    ``H = max(0, D / 2 log(2 pi e sigma^2))`` (:func:`predictive_entropy`), and the map is
    ``H / max(H)`` with values ``>= threshold`` set to 1 (:func:`threshold_entropy`). Entropy is
    low near sampled cells and near cells with similar remote features, high elsewhere.

    Args:
        features: ``(F, G1, G2)`` remote features (``F`` may be 0).
        samples: ``(n, 2)`` integer cell indices ``[i, j]`` of the in-situ samples.
        length_scale: ``(l_position, l_feature)`` or one scale per input (``2 + F``), in
            normalised units.
        signal_var, noise_var: GP prior and observation-noise variances.
        n_outputs: ``D``, independent output dimensions (e.g. spectral bands).
        threshold: fraction of the maximum above which entropy is set to 1.

    Returns:
        ``(G1, G2)`` float64 map in ``[0, 1]`` with positive mass.
    """
    if not noise_var > 0:
        raise ValueError(f"noise_var must be positive (it bounds the entropy), got {noise_var!r}")
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 3 or min(f.shape[1:]) < 2:
        raise ValueError(f"features must have shape (F, G1, G2), got {f.shape}")
    F, G1, G2 = f.shape
    s = np.asarray(samples).reshape(-1, 2)
    if s.size and (
        not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or np.any(s.max(axis=0) >= (G1, G2))
    ):
        raise ValueError(f"samples must be integer cell indices [i, j] in a {G1} x {G2} grid")
    ell = np.asarray(length_scale, dtype=np.float64).reshape(-1)
    if ell.size == 2:
        ell = np.concatenate([np.full(2, ell[0]), np.full(F, ell[1])])
    if ell.size != 2 + F:
        raise ValueError(f"length_scale must have 2 or {2 + F} entries, got {length_scale!r}")
    i, j = np.meshgrid((np.arange(G1) + 0.5) / G1, (np.arange(G2) + 0.5) / G2, indexing="ij")
    cols = [i, j] + [_minmax(f[k]) for k in range(F)]
    X = np.stack([c.reshape(-1) for c in cols], axis=1)  # (G1 G2, 2 + F)
    train = X[s[:, 0] * G2 + s[:, 1]] if s.size else X[:0]
    var = gp_posterior_variance(
        X, train, length_scale=ell, signal_var=signal_var, noise_var=noise_var
    )
    H = predictive_entropy(var + noise_var, n_outputs)
    return threshold_entropy(H.reshape(G1, G2), threshold)
