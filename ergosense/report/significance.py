"""Significance of paired comparisons over setups: the Wilcoxon signed-rank test, one row or
many at once, and Holm's correction of a family of tests.

**Wilcoxon signed-rank** (``scipy.stats.wilcoxon``, two-sided, scipy's ``method="auto"``): the
differences ``d_j = a_j - b_j`` of ``n`` paired setups, ranked by ``|d_j|``; a setup where both
methods score alike carries no evidence, so identical samples give ``p = 1``.
:func:`wilcoxon_rows` tests many comparisons of the same ``n`` in a few vectorised calls and gives
every row the p-value of its own call.

**Holm's step-down correction** (Holm 1979): with the ``m`` p-values of one family sorted
ascending, ``p_(1) <= ... <= p_(m)``, the adjusted p-values are

    p~_(j) = max_{i <= j} min(1, (m - i + 1) p_(i)),

and rejecting every hypothesis with ``p~ < alpha`` controls the family-wise error rate (the
chance of any false rejection in the family) at ``alpha``, under any dependence between the
tests. (scipy offers Benjamini-Hochberg, ``scipy.stats.false_discovery_control``, which controls
the false discovery rate instead; Holm is what the result reports state.)
"""

from __future__ import annotations

import numpy as np
from scipy import stats


def wilcoxon(a, b) -> float:
    """Two-sided Wilcoxon signed-rank p-value of the pairs ``(a, b)``; 1 for fewer than two
    pairs or identical samples (no evidence of a difference)."""
    d = np.asarray(a) - np.asarray(b)
    if len(d) < 2 or np.all(d == 0):
        return 1.0
    return float(stats.wilcoxon(a, b).pvalue)


def wilcoxon_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`wilcoxon` of every row of ``a``, ``b`` ``(R, n)``, ``(R,)`` p-values equal to one
    call per row: scipy's ``method="auto"`` decides per call (exact without ties or zeros up to
    50 pairs, else a permutation test up to 13 pairs, else the normal approximation), so the
    rows are grouped by that decision and each group is tested in one vectorised call."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = a - b
    p = np.ones(len(d))
    n = d.shape[1]
    if n < 2:
        return p
    some = ~np.all(d == 0, axis=1)
    magnitude = np.sort(np.abs(d), axis=1)
    # equal neighbours (not a zero difference: two infinite ones tie as well)
    ties = (magnitude[:, 1:] == magnitude[:, :-1]) & (magnitude[:, 1:] > 0)
    plain = ~(ties.any(1) | (d == 0).any(1))  # no ties, no zeros
    exact = some & plain & (n <= 50)
    for rows, method in ((exact, "exact"), (some & ~exact, "asymptotic")):
        if not rows.any():
            continue
        if method == "asymptotic" and n <= 13:  # scipy's permutation test: one row at a time
            p[rows] = [wilcoxon(x, y) for x, y in zip(a[rows], b[rows], strict=True)]
        else:
            p[rows] = stats.wilcoxon(a[rows], b[rows], axis=1, method=method).pvalue
    return p


def holm(p_values) -> np.ndarray:
    """Holm-adjusted p-values of one family, in the input's order (module docstring).

    Args:
        p_values: ``(P,)`` p-values in ``[0, 1]``; NaN entries (a comparison with no test, e.g.
            fewer than two pairs) are left NaN, and ``m`` counts the others.
    Returns:
        ``(P,)`` float array, each entry ``>=`` its raw p-value and ``<= 1``.
    """
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"p-values must be one family of shape (P,), got shape {p.shape}")
    bad = ~np.isnan(p) & ((p < 0) | (p > 1))
    if bad.any():
        raise ValueError(f"p-values must lie in [0, 1] (or be NaN), got {p[bad][:5].tolist()}")
    out = np.full(p.shape, np.nan)
    tested = np.flatnonzero(~np.isnan(p))
    m = len(tested)
    if m == 0:
        return out
    order = tested[np.argsort(p[tested], kind="stable")]
    adjusted = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adjusted)
    return out
