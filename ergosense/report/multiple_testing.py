"""Multiple-testing correction of a family of p-values: Holm's step-down method.

Holm (1979): with the ``m`` p-values of one family sorted ascending, ``p_(1) <= ... <= p_(m)``,
the adjusted p-values are

    p~_(j) = max_{i <= j} min(1, (m - i + 1) p_(i)),

and rejecting every hypothesis with ``p~ < alpha`` controls the family-wise error rate (the
chance of any false rejection in the family) at ``alpha``, under any dependence between the
tests. (scipy offers Benjamini-Hochberg, ``scipy.stats.false_discovery_control``, which controls
the false discovery rate instead; Holm is what the result reports state.)
"""

from __future__ import annotations

import numpy as np


def holm(p_values) -> np.ndarray:
    """Holm-adjusted p-values of one family, in the input's order (module docstring).

    Args:
        p_values: ``(m,)`` p-values in ``[0, 1]``; NaN entries (a comparison with no test, e.g.
            fewer than two pairs) are left NaN and do not count in ``m``.
    Returns:
        ``(m,)`` float array, each entry ``>=`` its raw p-value and ``<= 1``.
    """
    p = np.asarray(p_values, dtype=float).reshape(-1)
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
