"""Paired comparisons over setups, shared by the report scripts of this folder."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ergosense.report.significance import holm, wilcoxon, wilcoxon_rows

__all__ = ["holm", "holm_significance", "paired", "paired_frames", "significance", "wilcoxon",
           "wilcoxon_rows"]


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
