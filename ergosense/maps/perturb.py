"""Inaccurate priors: smooth, seeded perturbations of objective maps (SPEC 10, ``prior.model``).

A planner that only knows an inaccurate prior plans on a perturbed ``phi~`` of each true map
``phi`` (one ``(G1, G2)`` map of a setup); results are then evaluated against the true ``phi``.
``z`` is white noise smoothed by a Gaussian filter of ``length`` cells
(``scipy.ndimage.gaussian_filter``, ``reflect`` border) and scaled to zero mean and unit standard
deviation over each map's grid (``length = 0``: unsmoothed white noise); ``a`` is ``noise``.

* ``multiplicative`` (the default): ``phi~ = phi * exp(a z)``; ``a`` is the standard deviation of
  the log-multiplier. Zero stays zero, the prior is biased up by ``E[exp(a z)] ~ exp(a^2 / 2)``.
* ``additive``: ``phi~ = max(0, phi + a * max(phi) * z)``: a residual of standard deviation
  ``a`` times the map's maximum, independent of ``phi``, the error a stationary residual model
  assumes. A density cannot be negative, so the perturbed map is clipped at 0 (no interest
  there, as for the NaN cells of user maps); where ``phi`` is small the clipped residual is
  therefore biased up. A map that ends zero everywhere is an error.
* ``shift``: ``phi~(x) = phi(x - d(x))``: the map's features displaced by a smooth warp ``d`` of
  at most ``shift`` cells (a misregistered prior, e.g. an orbital map on a rover's frame).
  ``d = shift * (z_1, z_2) / max_x |(z_1, z_2)|`` from two smooth unit fields, so the largest
  displacement on the grid is exactly ``shift`` cells (:func:`shift_field`); one warp per setup,
  shared by all its maps (a registration error moves every layer alike). ``phi(x - d)`` is read
  by bilinear interpolation with the border cells extended (:func:`warp_maps`), so ``phi~`` is
  non-negative and never exceeds ``max(phi)``. ``noise`` is not used.

Seeds: setup ``s`` draws from ``default_rng([seed, s, stream])`` with the model's stream in
:data:`ergosense.core.seeding.PRIOR_STREAMS` (3 multiplicative, as before; 9 additive, 10 shift),
so a setup's prior never depends on the other setups of its batch.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..core.seeding import PRIOR_STREAMS
from ..core.validation import check_choice, check_maps, check_non_negative

#: The prior error models (``prior.model``), the first the default.
PRIOR_MODELS = ("multiplicative", "additive", "shift")


def unit_noise(rng: np.random.Generator, shape, length: float) -> np.ndarray:
    """Smooth unit noise ``z`` of shape ``(..., G1, G2)``: white noise filtered over the last two
    axes by a Gaussian of ``length`` cells, then zero mean and unit std over each grid."""
    z = rng.standard_normal(tuple(shape))
    if length > 0:
        sigma = (0,) * (z.ndim - 2) + (length, length)
        z = ndimage.gaussian_filter(z, sigma=sigma, mode="reflect")
    return (z - z.mean(axis=(-2, -1), keepdims=True)) / z.std(axis=(-2, -1), keepdims=True)


def shift_field(rng: np.random.Generator, grid, length: float, shift: float) -> np.ndarray:
    """A smooth displacement field ``d`` ``(2, G1, G2)`` in cells (``d[0]`` along ``i``, ``d[1]``
    along ``j``) whose largest norm on the grid is ``shift``: ``shift * z / max_x |z(x)|`` for a
    pair ``z`` of :func:`unit_noise` fields."""
    z = unit_noise(rng, (2, *grid), length)
    return shift * z / np.sqrt((z**2).sum(axis=0)).max()


def warp_maps(maps, displacement) -> np.ndarray:
    """``out[..., i, j] = maps[..., (i, j) - d[:, i, j]]``: maps ``(..., G1, G2)`` with their
    features moved by ``d`` ``(2, G1, G2)`` cells (bilinear interpolation, border cells extended;
    ``scipy.ndimage.map_coordinates`` with ``order=1, mode="nearest"``)."""
    arr = np.asarray(maps, dtype=np.float64)
    d = np.asarray(displacement, dtype=np.float64)
    grid = arr.shape[-2:]
    if d.shape != (2, *grid):
        raise ValueError(f"displacement must have shape {(2, *grid)}, got {d.shape}")
    ii, jj = np.meshgrid(np.arange(grid[0]), np.arange(grid[1]), indexing="ij")
    coords = np.stack([ii - d[0], jj - d[1]])
    flat = arr.reshape(-1, *grid)
    out = np.stack([ndimage.map_coordinates(m, coords, order=1, mode="nearest") for m in flat])
    return out.reshape(arr.shape)


def perturb_maps(maps, noise: float, length: float, seed: int, setup_ids, *,
                 model: str = "multiplicative", shift: float = 0.0) -> np.ndarray:
    """Perturbed copies of ``maps`` ``(S, N, G1, G2)`` under ``model`` (module docstring).

    Args:
        maps: ``(S, N, G1, G2)`` valid maps (:func:`~ergosense.core.validation.check_maps`).
        noise: ``a >= 0`` (``multiplicative``, ``additive``); 0 gives a copy.
        length: smoothing length of ``z`` in cells, ``>= 0``.
        seed: the config seed.
        setup_ids: ``(S,)`` setup ids (each setup's draws come from its own id).
        model: one of :data:`PRIOR_MODELS`.
        shift: largest displacement in cells, ``>= 0`` (``shift``); 0 gives a copy.

    Returns:
        ``(S, N, G1, G2)`` float64 prior maps, valid maps again.
    """
    arr = check_maps(maps, name="maps", ndim=4)
    model = check_choice(model, PRIOR_MODELS, name="prior model")
    noise = check_non_negative(noise, name="prior noise")
    length = check_non_negative(length, name="prior length", unit="cells")
    shift = check_non_negative(shift, name="prior shift", unit="cells")
    ids = np.asarray(setup_ids).reshape(-1)
    if ids.shape[0] != arr.shape[0]:
        raise ValueError(f"setup_ids must have {arr.shape[0]} entries, got {ids.shape[0]}")
    if (shift if model == "shift" else noise) == 0:
        return arr.copy()
    stream = PRIOR_STREAMS[f"prior_{model}"]
    out = np.empty_like(arr)
    for k, s in enumerate(ids):
        rng = np.random.default_rng([int(seed), int(s), stream])
        if model == "multiplicative":
            out[k] = arr[k] * np.exp(noise * unit_noise(rng, arr.shape[1:], length))
        elif model == "additive":
            peak = arr[k].max(axis=(-2, -1), keepdims=True)
            out[k] = np.maximum(arr[k] + noise * peak * unit_noise(rng, arr.shape[1:], length),
                                0.0)
        else:
            out[k] = warp_maps(arr[k], shift_field(rng, arr.shape[2:], length, shift))
    return check_maps(out, name=f"{model} prior maps (noise {noise}, shift {shift})", ndim=4)
