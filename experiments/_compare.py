"""Paired comparisons over setups, shared by the report scripts of this folder."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats


def wilcoxon(a, b) -> float:
    """Two-sided Wilcoxon signed-rank p-value of the pairs ``(a, b)``; 1 for fewer than two
    pairs or identical samples (no evidence of a difference)."""
    d = np.asarray(a) - np.asarray(b)
    if len(d) < 2 or np.all(d == 0):
        return 1.0
    return float(stats.wilcoxon(a, b).pvalue)


def paired(sm: pd.DataFrame, factor: str, new, old, by: list[str]) -> pd.DataFrame:
    """One row per group of ``by``: the setups' mean ``metric`` at ``factor == old`` and
    ``== new`` (setups with both), ``rel_change = (new - old) / old`` of the means, the largest
    per-setup ``|new - old| / old``, the win rate of ``new`` and the Wilcoxon p-value."""
    rows = []
    for key, g in sm.groupby(by):
        w = g.pivot_table(index="setup", columns=factor, values="metric").dropna()
        if new not in w or old not in w:
            continue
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
