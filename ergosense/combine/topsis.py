"""TOPSIS selection of one weight vector from the Pareto set (SPEC section 6).

TOPSIS (Technique for Order Preference by Similarity to Ideal Solution; Hwang & Yoon, *Multiple
Attribute Decision Making*, Springer 1981). For a decision matrix ``x`` of ``P`` alternatives
(rows) by ``N`` criteria (columns), all criteria being costs (lower is better):

1. vector normalisation ``r_ij = x_ij / sqrt(sum_i x_ij^2)`` (sum over valid rows);
2. weighting ``v_ij = w_j r_ij`` with criteria weights ``w_j >= 0``, ``sum_j w_j = 1``
   (SPEC 6: equal weights ``w_j = 1 / N``);
3. ideal best ``A+_j = min_i v_ij`` and ideal worst ``A-_j = max_i v_ij`` (valid rows);
4. distances ``S+_i = ||v_i - A+||_2`` and ``S-_i = ||v_i - A-||_2``;
5. relative closeness ``C_i = S-_i / (S+_i + S-_i)`` in ``[0, 1]``; the highest ``C`` wins.

Conventions (documented decisions):

* a criterion column that is zero on every valid row has normaliser 0; it carries no
  information and is treated as ``r_ij = 0`` (no division, no warning);
* if ``S+_i + S-_i == 0`` -- which happens exactly when all valid alternatives coincide in every
  positively weighted criterion -- ``C_i = 1`` (every alternative is then ideal);
* invalid (padded) rows get ``C = NaN`` and take no part in the normalisation or the ideals;
* ties in :func:`topsis_select` go to the lowest index among the rows with
  ``C >= C_max - 1e-12 * C_max`` (relative tolerance ``1e-12``).

All functions are NumPy, float64, batched over leading setup axes ``...``.
"""

from __future__ import annotations

import numpy as np

from .pareto import check_costs_valid, pareto_mask

__all__ = ["TIE_RTOL", "select_weights", "topsis_closeness", "topsis_select"]

TIE_RTOL = 1e-12
"""Relative tolerance under which two closeness values count as a tie (lowest index wins)."""


def _check_criteria_weights(criteria_weights, n: int) -> np.ndarray:
    if criteria_weights is None:
        return np.full(n, 1.0 / n)
    w = np.asarray(criteria_weights)
    if w.dtype == object or not np.issubdtype(w.dtype, np.number):
        raise ValueError(
            f"criteria_weights must be a numeric array of shape ({n},), got dtype {w.dtype}"
        )
    w = w.astype(np.float64, copy=False)
    if w.shape != (n,):
        raise ValueError(
            f"criteria_weights must have shape ({n},) (one per criterion), "
            f"got shape {tuple(w.shape)}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise ValueError(f"criteria_weights must be finite and >= 0, got {w.tolist()}")
    total = float(w.sum())
    if total <= 0.0:
        raise ValueError(f"criteria_weights must not all be zero, got {w.tolist()}")
    return w / total


def topsis_closeness(costs, criteria_weights=None, valid=None) -> np.ndarray:
    """TOPSIS relative closeness ``C_i = S-_i / (S+_i + S-_i)``, all criteria costs (SPEC 6).

    See the module docstring for the full method and conventions (zero columns are treated as
    0, ``S+ + S- == 0`` gives 1, invalid rows get NaN).

    Args:
        costs: ``(..., P, N)`` decision matrix, lower is better in every column. Must be finite on
            valid rows; invalid rows may hold anything (NaN included).
        criteria_weights: optional ``(N,)`` non-negative weights, normalised to sum 1 here
            (default: equal, ``1 / N``). Shared by every setup.
        valid: optional boolean ``(..., P)`` padding mask (default: all valid).

    Returns:
        ``(..., P)`` float64 closeness in ``[0, 1]``, NaN on invalid rows (and on every row of a
        setup without valid rows).

    Raises:
        ValueError: bad shapes/dtypes, non-finite costs on a valid row, or bad criteria weights.
    """
    arr, mask = check_costs_valid(costs, valid)
    n = arr.shape[-1]
    w = _check_criteria_weights(criteria_weights, n)
    bad = ~np.isfinite(arr).all(axis=-1) & mask
    if np.any(bad):
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"costs must be finite at valid candidates, got inf at index {where}")

    m = mask[..., :, None]  # (..., P, 1)
    x = np.where(m, arr, 0.0)
    # Pre-scale each column by its largest magnitude (r is unchanged) so x^2 cannot overflow.
    scale = np.max(np.abs(x), axis=-2, keepdims=True)  # (..., 1, N)
    nonzero = scale > 0.0
    xs = x / np.where(nonzero, scale, 1.0)
    norm = np.sqrt(np.sum(xs * xs, axis=-2, keepdims=True))  # > 0 wherever nonzero
    r = np.where(nonzero, xs / np.where(nonzero, norm, 1.0), 0.0)
    v = r * w

    any_valid = np.any(mask, axis=-1)[..., None, None]  # (..., 1, 1)
    best = np.where(any_valid, np.min(np.where(m, v, np.inf), axis=-2, keepdims=True), 0.0)
    worst = np.where(any_valid, np.max(np.where(m, v, -np.inf), axis=-2, keepdims=True), 0.0)
    s_plus = np.sqrt(np.sum((v - best) ** 2, axis=-1))
    s_minus = np.sqrt(np.sum((v - worst) ** 2, axis=-1))
    denom = s_plus + s_minus
    positive = denom > 0.0
    closeness = np.where(positive, s_minus / np.where(positive, denom, 1.0), 1.0)
    return np.where(mask, closeness, np.nan)


def _argmax_closeness(closeness: np.ndarray) -> np.ndarray:
    """Index of the highest closeness per setup; ties (``TIE_RTOL`` relative) to lowest index."""
    finite = ~np.isnan(closeness)
    empty = ~np.any(finite, axis=-1)
    if np.any(empty):
        where = tuple(int(i) for i in np.argwhere(empty)[0])
        raise ValueError(f"no valid candidate to select from in setup {where} (valid all False)")
    filled = np.where(finite, closeness, -np.inf)
    top = np.max(filled, axis=-1, keepdims=True)
    winners = filled >= top - TIE_RTOL * np.abs(top)
    return np.asarray(np.argmax(winners, axis=-1), dtype=np.int64)


def topsis_select(costs, criteria_weights=None, valid=None) -> tuple[np.ndarray, np.ndarray]:
    """Pick the alternative with the highest TOPSIS closeness in every setup (SPEC 6).

    Ties: every row with ``C_i >= C_max (1 - 1e-12)`` counts as tied and the lowest index wins,
    so the choice is deterministic under floating-point noise.

    Args:
        costs: ``(..., P, N)`` decision matrix (all criteria costs).
        criteria_weights: optional ``(N,)`` non-negative weights (default equal).
        valid: optional boolean ``(..., P)`` padding mask; each setup needs a valid row.

    Returns:
        ``(index, closeness)``: ``index`` int64 ``(...)`` (a 0-d array for an unbatched input) and
        ``closeness`` float64 ``(..., P)`` as from :func:`topsis_closeness`.

    Raises:
        ValueError: as :func:`topsis_closeness`, or a setup with no valid row.
    """
    closeness = topsis_closeness(costs, criteria_weights, valid)
    return _argmax_closeness(closeness), closeness


def select_weights(weights, costs, criteria_weights=None, valid=None) -> dict:
    """Pareto filter, then TOPSIS among the non-dominated candidates: the MO-ES ``w*`` (SPEC 6).

    ``pareto = pareto_mask(costs, valid)``; the closeness is computed with the Pareto set as the
    only valid rows (normalisation and ideals over the front), and ``w* = weights[argmax C]``
    with ties to the lowest index.

    Args:
        weights: ``(P, N)`` candidate weights shared by all setups, or ``(..., P, N)`` per setup
            (must broadcast against ``costs``); row ``p`` produced ``costs[..., p, :]``.
        costs: ``(..., P, N)`` objective vectors (all costs, lower is better).
        criteria_weights: optional ``(N,)`` TOPSIS criteria weights (default equal).
        valid: optional boolean ``(..., P)`` padding mask.

    Returns:
        dict with ``"chosen"`` float64 ``(..., N)`` (the selected weight vector), ``"chosen_index"``
        int64 ``(...)``, ``"pareto"`` bool ``(..., P)`` and ``"closeness"`` float64 ``(..., P)``
        (NaN off the front and on invalid rows).

    Raises:
        ValueError: shape mismatches, NaN costs on valid rows, bad criteria weights, or a setup
            without valid rows.
    """
    arr, mask = check_costs_valid(costs, valid)
    wts = np.asarray(weights)
    if wts.dtype == object or not np.issubdtype(wts.dtype, np.number):
        raise ValueError(f"weights must be a numeric array of shape (..., P, N), got {wts.dtype}")
    wts = wts.astype(np.float64, copy=False)
    if wts.ndim < 2 or wts.shape[-2:] != arr.shape[-2:]:
        raise ValueError(
            f"weights must have shape (P, N) = {tuple(arr.shape[-2:])} or (..., P, N) matching "
            f"costs, got shape {tuple(wts.shape)}"
        )
    try:
        wts = np.broadcast_to(wts, arr.shape)
    except ValueError:
        raise ValueError(
            f"weights of shape {tuple(wts.shape)} do not broadcast to costs shape "
            f"{tuple(arr.shape)}"
        ) from None
    pareto = pareto_mask(arr, mask)
    closeness = topsis_closeness(arr, criteria_weights, pareto)
    index = _argmax_closeness(closeness)
    chosen = np.take_along_axis(wts, index[..., None, None], axis=-2)[..., 0, :]
    return {
        "chosen": chosen,
        "chosen_index": index,
        "pareto": pareto,
        "closeness": closeness,
    }
