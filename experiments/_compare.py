"""Paired comparisons over setups, shared by the report scripts of this folder."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from ergosense.report.multiple_testing import holm

__all__ = ["holm", "holm_significance", "paired", "paired_frames", "significance", "wilcoxon",
           "wilcoxon_rows"]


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
    ties = (np.diff(magnitude, axis=1) == 0) & (magnitude[:, 1:] > 0)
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


def paired_frames(sm: pd.DataFrame, factor: str, new, old, by: list[str]):
    """Per group of ``by`` holding both levels: ``(key, w)``, ``w`` the setups' ``metric`` with
    one column per level of ``factor`` (setups with both ``new`` and ``old``, in setup order)."""
    for key, g in sm.groupby(by):
        w = g.pivot_table(index="setup", columns=factor, values="metric").dropna()
        if new in w and old in w:
            yield key, w


def paired(sm: pd.DataFrame, factor: str, new, old, by: list[str]) -> pd.DataFrame:
    """One row per group of ``by``: the setups' mean ``metric`` at ``factor == old`` and
    ``== new`` (setups with both), ``rel_change = (new - old) / old`` of the means, the largest
    per-setup ``|new - old| / old``, the win rate of ``new`` and the Wilcoxon p-value."""
    rows = []
    for key, w in paired_frames(sm, factor, new, old, by):
        rows.append({**dict(zip(by, key, strict=True)),
                     "old": w[old].mean(), "new": w[new].mean(),
                     "rel_change": (w[new].mean() - w[old].mean()) / w[old].mean(),
                     "max_abs_rel": float((np.abs(w[new] - w[old]) / w[old]).max()),
                     "win_rate": float((w[new] < w[old]).mean()),
                     "p_value": wilcoxon(w[new], w[old])})
    return pd.DataFrame(rows)


def significance(comp: pd.DataFrame) -> tuple[int, int]:
    """``(better, worse)``: comparisons of ``paired`` where ``new`` is significantly (p < 0.05)
    lower, respectively higher, than ``old``."""
    significant = comp.p_value < 0.05
    return (int((significant & (comp.rel_change < 0)).sum()),
            int((significant & (comp.rel_change > 0)).sum()))


def holm_significance(comp: pd.DataFrame, alpha: float = 0.05) -> tuple[int, int]:
    """``(better, worse)`` of one family of ``paired`` comparisons after Holm's correction."""
    significant = holm(comp.p_value.to_numpy()) < alpha
    return (int((significant & (comp.rel_change.to_numpy() < 0)).sum()),
            int((significant & (comp.rel_change.to_numpy() > 0)).sum()))
