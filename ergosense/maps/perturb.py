"""Inaccurate priors: smooth multiplicative perturbations of objective maps.

A planner that only knows an inaccurate prior plans on ``phi~ = phi * exp(a z)``, where ``z`` is
white noise smoothed by a Gaussian filter of ``length`` cells (``scipy.ndimage.gaussian_filter``,
periodic-free ``reflect`` border) and scaled to unit standard deviation, and ``a`` is the
``noise`` level (standard deviation of the log-multiplier). Results are then evaluated against the
true ``phi``. Setup ``s`` draws ``z`` from ``default_rng([seed, s, 3])`` only.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..core.validation import check_maps, check_non_negative


def perturb_maps(maps, noise: float, length: float, seed: int, setup_ids) -> np.ndarray:
    """Perturbed copies of ``maps`` ``(S, N, G1, G2)`` (module docstring); ``noise = 0``: a copy."""
    arr = check_maps(maps, name="maps", ndim=4)
    noise = check_non_negative(noise, name="prior noise")
    length = check_non_negative(length, name="prior length", unit="cells")
    ids = np.asarray(setup_ids).reshape(-1)
    if ids.shape[0] != arr.shape[0]:
        raise ValueError(f"setup_ids must have {arr.shape[0]} entries, got {ids.shape[0]}")
    if noise == 0:
        return arr.copy()
    out = np.empty_like(arr)
    for k, s in enumerate(ids):
        rng = np.random.default_rng([int(seed), int(s), 3])
        z = rng.standard_normal(arr.shape[1:])
        if length > 0:
            z = ndimage.gaussian_filter(z, sigma=(0, length, length), mode="reflect")
        z = (z - z.mean(axis=(-2, -1), keepdims=True)) / z.std(axis=(-2, -1), keepdims=True)
        out[k] = arr[k] * np.exp(noise * z)
    return out
