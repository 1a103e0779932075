"""Result tables in the layout of the paper's Tables I-III, and paired comparisons.

Input is the tidy long table of :mod:`ergosense.experiment.runner` (one row per dataset, scenario,
method, budget, setup, objective). Means are over setups (and so over team sizes, as in the paper);
the interval is the 95 % Student-t interval of the mean, ``mean +- t_{0.975, n-1} s / sqrt(n)``.
The paired comparison of two methods in a cell pairs their metrics by setup (the setups, starts and
budgets are identical across methods) and applies the Wilcoxon signed-rank test
(``scipy.stats.wilcoxon``, two-sided); the win rate is the fraction of setups where the first method
has the lower metric. Each pair of methods is one family of tests (all its cells, budgets and
objectives), and ``p_holm`` is Holm's correction within it (:mod:`ergosense.report.
significance`): a comparison is significant at 5 % family-wise when ``p_holm < 0.05``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from .significance import holm, wilcoxon_rows

CELL = ["dataset", "scenario"]
KEY = ["dataset", "scenario", "method", "budget", "objective_index", "objective"]
MEAN_OBJECTIVE = "mean"


def with_objective_mean(df: pd.DataFrame) -> pd.DataFrame:
    """Add rows ``objective = "mean"`` holding each setup's mean metric over its objectives."""
    keys = ["dataset", "scenario", "method", "budget", "setup"]
    mean = df.groupby(keys, as_index=False)["metric"].mean()
    mean["objective"] = MEAN_OBJECTIVE
    mean["objective_index"] = int(df["objective_index"].max()) + 1
    return pd.concat([df, mean], ignore_index=True)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Mean, std, count and 95 % interval of ``metric`` per (cell, method, budget, objective)."""
    g = df.groupby(KEY, sort=True)["metric"]
    out = g.agg(mean="mean", std="std", n="count").reset_index()
    t = stats.t.ppf(0.975, np.maximum(out["n"] - 1, 1))
    half = np.where(out["n"] > 1, t * out["std"] / np.sqrt(out["n"]), np.nan)
    out["ci_low"], out["ci_high"] = out["mean"] - half, out["mean"] + half
    out["ci_half"] = half
    return out


def paper_table(summary: pd.DataFrame, dataset: str, scenario: str, methods=None):
    """Wide tables ``(mean, ci_half)`` for one cell: rows methods, columns (objective, budget %)."""
    sub = summary[(summary["dataset"] == dataset) & (summary["scenario"] == scenario)].copy()
    if sub.empty:
        raise ValueError(f"no results for dataset {dataset!r}, scenario {scenario!r}")
    sub["budget_pct"] = (sub["budget"] * 100).round().astype(int)
    order = sub.drop_duplicates("objective").sort_values("objective_index")["objective"].tolist()
    mean = sub.pivot_table(index="method", columns=["objective", "budget_pct"], values="mean")
    half = sub.pivot_table(index="method", columns=["objective", "budget_pct"], values="ci_half",
                           dropna=False)
    cols = [c for o in order for c in mean.columns if c[0] == o]
    methods = [m for m in (methods or sorted(mean.index)) if m in mean.index]
    return mean.loc[methods, cols], half.reindex(index=methods, columns=cols)


def _cell_text(m: float, h: float, digits: int) -> str:
    return f"{m:.{digits}f}" if not np.isfinite(h) else f"{m:.{digits}f} ± {h:.{digits}f}"


def to_markdown(mean: pd.DataFrame, half: pd.DataFrame, title: str = "", digits: int = 4) -> str:
    """Markdown table, lowest mean per column in bold."""
    best = mean.eq(mean.min(axis=0), axis=1)
    header = ["method"] + [f"{o} {b}%" for o, b in mean.columns]
    lines = [f"**{title}**", ""] if title else []
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for method in mean.index:
        cells = []
        for col in mean.columns:
            text = _cell_text(mean.loc[method, col], half.loc[method, col], digits)
            cells.append(f"**{text}**" if best.loc[method, col] else text)
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_latex(mean: pd.DataFrame, half: pd.DataFrame, caption: str = "", digits: int = 4) -> str:
    """LaTeX table (pandas Styler), lowest mean per column in bold, cells ``mean $\\pm$ ci``."""
    text = pd.DataFrame(
        [[_cell_text(mean.iloc[r, c], half.iloc[r, c], digits).replace("±", "$\\pm$")
          for c in range(mean.shape[1])] for r in range(mean.shape[0])],
        index=mean.index, columns=pd.MultiIndex.from_tuples(
            [(o.replace("_", " "), f"{b}") for o, b in mean.columns]),
    )
    text.index = [m.replace("_", r"\_") for m in text.index]
    best = mean.eq(mean.min(axis=0), axis=1).to_numpy()
    styler = text.style.apply(
        lambda _: np.where(best, "textbf:--rwrap;", ""), axis=None
    )
    return styler.to_latex(caption=caption or None, hrules=True, multicol_align="c",
                           column_format="l" + "r" * mean.shape[1])


def paired_comparisons(df: pd.DataFrame, pairs) -> pd.DataFrame:
    """Wilcoxon signed-rank test and win rate for each ``(method_a, method_b)`` in ``pairs``.

    Returns one row per cell, budget, objective and pair: ``n`` paired setups, mean difference
    ``a - b`` (negative: ``a`` better), ``win_rate_a``, ``p_value`` (NaN if fewer than 2
    pairs; 1.0 if all differences are zero) and ``p_holm``, Holm's correction of ``p_value``
    within the pair's family (every row of that ``(method_a, method_b)``; module docstring).
    """
    keys = ["dataset", "scenario", "budget", "objective_index", "objective"]
    # one table of every group's setups by method (the per-group means of duplicates, as a
    # pivot per group would take them); the tests of each pair in a few vectorised calls
    wide = df.pivot_table(index=[*keys, "setup"], columns="method", values="metric")
    present = wide.notna().groupby(level=keys, sort=True).any()  # (group, method)
    parts = []
    for order, (a, b) in enumerate(pairs):
        if a not in wide or b not in wide:
            continue
        both = wide[[a, b]].dropna()  # sorted by group, then setup
        x_all, y_all = both[a].to_numpy(), both[b].to_numpy()
        group_id = both.groupby(level=keys, sort=True).ngroup().to_numpy()
        sizes = np.bincount(group_id) if len(group_id) else np.zeros(0, int)
        starts = np.cumsum(sizes) - sizes
        labels = both.index.droplevel("setup")[starts]
        stats_of = {}
        for n in np.unique(sizes):  # the groups of n paired setups, as (groups, n) arrays
            members = np.flatnonzero(sizes == n)
            at = starts[members, None] + np.arange(n)
            x, y = x_all[at], y_all[at]
            d = x - y
            p = wilcoxon_rows(x, y) if n >= 2 else np.full(len(members), np.nan)
            for j, g in enumerate(members):
                stats_of[labels[g]] = (n, d[j].mean(), (d[j] < 0).mean(), p[j])
        groups = present.index[present[a] & present[b]]  # both methods ran there
        if not len(groups):
            continue
        empty = (0, np.nan, np.nan, np.nan)  # no setup of the group has both
        part = pd.DataFrame([stats_of.get(k, empty) for k in groups], index=groups,
                            columns=["n", "mean_diff", "win_rate_a", "p_value"])
        parts.append(part.assign(method_a=a, method_b=b, order=order))
    columns = [*keys, "method_a", "method_b", "n", "mean_diff", "win_rate_a", "p_value"]
    if not parts:
        numbers = {"n": "int64", "mean_diff": float, "win_rate_a": float, "p_value": float,
                   "p_holm": float}
        return pd.DataFrame({c: pd.Series(dtype=numbers.get(c, object))
                             for c in [*columns, "p_holm"]})
    comp = (pd.concat(parts).reset_index().sort_values([*keys, "order"], kind="stable")
            .reset_index(drop=True)[columns])
    for c in keys:  # a categorical key comes back as its categories' values
        if isinstance(comp[c].dtype, pd.CategoricalDtype):
            comp[c] = comp[c].astype(comp[c].cat.categories.dtype)
    comp["p_holm"] = comp.groupby(["method_a", "method_b"], sort=False)["p_value"].transform(
        lambda p: holm(p.to_numpy()))
    return comp


def render_all(df: pd.DataFrame, methods=None, digits: int = 4) -> tuple[str, str]:
    """Markdown and LaTeX for every (dataset, scenario) cell, with the objective-mean block."""
    summary = summarise(with_objective_mean(df))
    md, tex = [], []
    for (dataset, scenario), _ in summary.groupby(CELL, sort=True):
        mean, half = paper_table(summary, dataset, scenario, methods)
        title = f"{scenario} / {dataset}: mean ergodic metric (95 % CI) by objective and budget"
        md.append(to_markdown(mean, half, title, digits))
        tex.append(to_latex(mean, half, title, digits))
    return "\n".join(md), "\n".join(tex)
