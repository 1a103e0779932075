"""Candidate weight vectors on the simplex and the Pareto (non-dominance) filter (SPEC section 6).

MO-ES scalarises the ``N`` objective maps with a weight vector ``w`` on the probability simplex
``Delta^{N-1} = {w in R^N : w_i >= 0, sum_i w_i = 1}``, optimises a plain ergodic trajectory on
``sum_i w_i xi_i`` and records its objective vector ``(Phi(c(1), xi_i))_i``. This module supplies

* the candidate weights: a regular lattice on the simplex (:func:`simplex_lattice`) or a seeded
  Dirichlet sample (:func:`dirichlet_weights`), and
* the non-dominance filter applied to the recorded objective vectors (:func:`pareto_mask`); every
  criterion is a cost (lower is better).

Everything is NumPy, float64, and batched over setups: leading axes ``...`` index setups, a padding
mask ``valid`` marks which of the ``P`` candidate slots of each setup are real.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["dirichlet_weights", "pareto_mask", "simplex_lattice"]

_STEP_TOL = 1e-9


def _check_n_objectives(n_objectives) -> int:
    if isinstance(n_objectives, bool) or not isinstance(n_objectives, (int, np.integer)):
        raise ValueError(f"n_objectives must be an integer >= 1, got {n_objectives!r}")
    if n_objectives < 1:
        raise ValueError(f"n_objectives must be an integer >= 1, got {n_objectives!r}")
    return int(n_objectives)


def simplex_lattice(n_objectives: int, step: float) -> np.ndarray:
    """All weight vectors on the simplex whose coordinates are multiples of ``step``.

    With ``m = 1 / step`` (an integer), the rows are ``k / m`` for every ``k in N^N`` with
    ``sum_j k_j = m``; there are ``C(m + N - 1, N - 1)`` of them (for ``N = 3``, ``step = 0.25``:
    15). The ``N`` vertices ``e_j`` (``k = m e_j``) are always included.

    Order (deterministic): the integer vectors ``k`` in *descending* lexicographic order, so the
    first row is ``e_1 = (1, 0, ..., 0)`` and the last is ``e_N = (0, ..., 0, 1)``.

    Args:
        n_objectives: ``N >= 1``, the number of objectives (columns).
        step: lattice spacing in ``(0, 1]``; ``1 / step`` must be an integer within ``1e-9``
            (e.g. ``0.25`` or ``0.1``, not ``0.3``).

    Returns:
        ``(P, N)`` float64 array, each row non-negative and summing to 1 (to rounding).

    Raises:
        ValueError: ``n_objectives`` not an integer ``>= 1``; ``step`` not finite, outside
            ``(0, 1]``, or ``1 / step`` not an integer.
    """
    n = _check_n_objectives(n_objectives)
    try:
        step_f = float(step)
    except (TypeError, ValueError):
        raise ValueError(f"step must be a number in (0, 1], got {step!r}") from None
    if not math.isfinite(step_f) or step_f <= 0.0 or step_f > 1.0 + _STEP_TOL:
        raise ValueError(f"step must be a number in (0, 1], got {step!r}")
    inv = 1.0 / step_f
    m = round(inv)
    if m < 1 or abs(inv - m) > _STEP_TOL:
        raise ValueError(
            f"step must divide 1 exactly (1/step an integer within {_STEP_TOL:g}), "
            f"got step={step!r} (1/step = {inv!r})"
        )
    # Stars and bars: choose the N-1 bar positions among m + N - 1 slots. Ascending bar
    # positions give k in ascending lexicographic order; reversed below to descending.
    rows = []
    for bars in itertools.combinations(range(m + n - 1), n - 1):
        edges = (-1, *bars, m + n - 1)
        rows.append([edges[j + 1] - edges[j] - 1 for j in range(n)])
    counts = np.asarray(rows[::-1], dtype=np.float64).reshape(-1, n)
    return counts / float(m)


def dirichlet_weights(
    n_objectives: int,
    count: int,
    seed,
    alpha=1.0,
    include_vertices: bool = True,
) -> np.ndarray:
    """A seeded random sample of weight vectors on the simplex.

    Rows are drawn from ``Dirichlet(alpha)`` with ``np.random.default_rng(seed)``; ``alpha = 1``
    is the uniform distribution on the simplex. With ``include_vertices`` the first ``N`` rows
    are the vertices ``e_1, ..., e_N`` (the single-objective weights) and the remaining
    ``count - N`` rows are sampled, so the total is always ``count``.

    Args:
        n_objectives: ``N >= 1``.
        count: total number of rows ``P >= 1`` (vertices included); ``>= N`` when
            ``include_vertices``.
        seed: anything ``np.random.default_rng`` accepts (int, ``SeedSequence``, ...); the same
            seed gives the same rows.
        alpha: Dirichlet concentration, a positive scalar or a length-``N`` vector of positives.
        include_vertices: put the ``N`` vertices first.

    Returns:
        ``(count, N)`` float64 array, each row non-negative and summing to 1 (to rounding).

    Raises:
        ValueError: bad ``n_objectives``/``count``, ``count < N`` with vertices, or ``alpha`` not
            positive / not of shape ``()`` or ``(N,)``.
    """
    n = _check_n_objectives(n_objectives)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be an integer >= 1, got {count!r}")
    count = int(count)
    if include_vertices and count < n:
        raise ValueError(
            f"count must be >= n_objectives={n} when include_vertices=True "
            f"(the {n} vertices are counted in), got count={count}"
        )
    alpha_arr = np.asarray(alpha, dtype=np.float64)
    if alpha_arr.ndim == 0:
        alpha_arr = np.full(n, float(alpha_arr))
    if alpha_arr.shape != (n,):
        raise ValueError(
            f"alpha must be a scalar or have shape ({n},), got shape {tuple(alpha_arr.shape)}"
        )
    if not np.all(np.isfinite(alpha_arr)) or np.any(alpha_arr <= 0.0):
        raise ValueError(f"alpha must be finite and > 0, got {alpha!r}")
    rng = np.random.default_rng(seed)
    n_vertices = n if include_vertices else 0
    sample = rng.dirichlet(alpha_arr, size=count - n_vertices)
    out = np.concatenate([np.eye(n)[:n_vertices], sample.reshape(-1, n)], axis=0)
    return out.astype(np.float64, copy=False)


def check_costs_valid(costs, valid, *, name: str = "costs") -> tuple[np.ndarray, np.ndarray]:
    """Shared argument check: ``costs`` ``(..., P, N)`` float64 and ``valid`` ``(..., P)`` bool."""
    arr = np.asarray(costs)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(
            f"{name} must be a numeric array of shape (..., P, N), got dtype {arr.dtype}"
        )
    arr = arr.astype(np.float64, copy=False)
    if arr.ndim < 2:
        raise ValueError(f"{name} must have shape (..., P, N), got shape {tuple(arr.shape)}")
    if arr.shape[-1] < 1:
        raise ValueError(
            f"{name} must have at least one criterion (N >= 1) in shape (..., P, N), "
            f"got shape {tuple(arr.shape)}"
        )
    if valid is None:
        mask = np.ones(arr.shape[:-1], dtype=bool)
    else:
        mask = np.asarray(valid)
        if mask.dtype != bool:
            raise ValueError(
                f"valid must be a boolean array of shape {tuple(arr.shape[:-1])}, "
                f"got dtype {mask.dtype}"
            )
        if mask.shape != arr.shape[:-1]:
            raise ValueError(
                f"valid must have shape {tuple(arr.shape[:-1])} (= {name}.shape[:-1]), "
                f"got shape {tuple(mask.shape)}"
            )
    bad = np.isnan(arr).any(axis=-1) & mask
    if np.any(bad):
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} contains NaN at a valid candidate, index {where} (..., P)")
    return arr, mask


def pareto_mask(costs, valid=None) -> np.ndarray:
    """Non-dominated (Pareto-optimal) candidates, all criteria being costs (SPEC section 6).

    Candidate ``j`` dominates candidate ``i`` iff both are valid and

        ``c_j[k] <= c_i[k]`` for every criterion ``k``  and  ``c_j[k] < c_i[k]`` for some ``k``.

    A valid candidate is on the front iff no valid candidate dominates it. Invalid (padded)
    candidates are never on the front and never dominate; their costs are ignored entirely and
    may hold anything, NaN included.

    Ties: exact duplicates do not dominate each other (no strict inequality), so all copies of a
    non-dominated vector are kept; a candidate equal to another in some criteria and strictly
    worse in one is dominated. ``+-inf`` compare as usual.

    Vectorised as one broadcast ``(..., P, P, N)`` comparison (memory ``O(P^2 N)`` per setup).

    Args:
        costs: ``(..., P, N)`` array of objective vectors (lower is better).
        valid: optional boolean ``(..., P)`` padding mask (default: all valid).

    Returns:
        boolean ``(..., P)`` array, ``True`` on the Pareto front.

    Raises:
        ValueError: ``costs`` not ``(..., P, N)`` numeric, ``valid`` of the wrong shape/dtype, or a
            NaN in a valid candidate.
    """
    arr, mask = check_costs_valid(costs, valid)
    # a[..., j, i, k] compares dominator j against candidate i.
    cj = arr[..., :, None, :]
    ci = arr[..., None, :, :]
    with np.errstate(invalid="ignore"):
        no_worse = np.all(cj <= ci, axis=-1)
        better = np.any(cj < ci, axis=-1)
    dominates = no_worse & better & mask[..., :, None]
    dominated = np.any(dominates, axis=-2)
    return mask & ~dominated
