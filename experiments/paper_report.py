"""Compare the collected `experiment=paper` results with the paper's Tables I-III.

Reads ``results/paper/results.parquet`` (from ``ergosense-collect``), the paper's reported numbers
(``experiments/paper_reported.csv``, transcribed from the paper's tables) and, when present, the
collected extra studies (``results/paper/inaccurate_prior``, ``results/paper/simultaneous``), and
writes ``results/paper/analysis.md``: winners per cell (paper vs ours), the paper's qualitative
findings checked with paired Wilcoxon tests, a map-correlation check, and the extra studies.

    python experiments/paper_report.py [--results results/paper]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from _common import BASELINES, DATASETS, EXTRA_BASELINES, PAPER_MOSSE, SCENARIOS, setup_means
from _compare import wilcoxon
from scipy import stats

from ergosense.experiment.setups import make_setups

HERE = Path(__file__).resolve().parent


def best_mosse(df: pd.DataFrame) -> str:
    ranked = df[df["method"].str.startswith("mosse")].groupby("method")["metric"].mean()
    return str(ranked.idxmin())


def winners(df: pd.DataFrame, paper: pd.DataFrame, best: str) -> tuple[str, dict]:
    mean = df.groupby(["scenario", "dataset", "objective", "budget", "method"])["metric"].mean()
    mean = mean.unstack("method")
    pw = paper.pivot_table(index=["scenario", "dataset", "objective", "budget"],
                           columns="method", values="metric")
    lines = ["| scenario | dataset | objective | budget | paper winner | ours (paper's three) | "
             f"ours ({best} vs baselines) | ours (all methods) |", "|---" * 8 + "|"]
    agree = {"paper_three": 0, "best_vs_baselines": 0, "cells": 0}
    for key in pw.index:
        if key not in mean.index:
            continue
        paper_win = pw.loc[key].idxmin()
        three = mean.loc[key, [*BASELINES, PAPER_MOSSE]].idxmin()
        three = "mosse" if three == PAPER_MOSSE else three
        vs = mean.loc[key, [*BASELINES, best]].idxmin()
        vs_label = "mosse" if vs == best else vs
        allm = mean.loc[key].idxmin()
        agree["cells"] += 1
        agree["paper_three"] += int(three == paper_win)
        agree["best_vs_baselines"] += int(vs_label == paper_win)
        s, d, o, b = key
        lines.append(f"| {s} | {d} | {o} | {b:.0%} | {paper_win} | {three} | {vs} | {allm} |")
    return "\n".join(lines), agree


def findings(sm: pd.DataFrame, best: str) -> str:
    out = ["| scenario | dataset | budget | uniform | heuristic | lawnmower | random | "
           f"mosse_free | {best} | {best} vs uniform (p) | {best} vs heuristic (p) | "
           f"{best} vs lawnmower (p) | "
           f"{best} vs random (p) | mosse_free vs heuristic (p) |", "|---" * 14 + "|"]
    for scen in SCENARIOS:
        for data in DATASETS:
            cell = sm[(sm["scenario"] == scen) & (sm["dataset"] == data)]
            if cell.empty:
                continue
            for b in sorted(cell["budget"].unique()):
                w = cell[cell["budget"] == b].pivot_table(index="setup", columns="method",
                                                         values="metric")
                row = [f"{w[m].mean():.4f}" if m in w else "-"
                       for m in (*BASELINES, *EXTRA_BASELINES, PAPER_MOSSE, best)]
                tests = []
                for a, c in ((best, "uniform"), (best, "heuristic"), (best, "lawnmower"),
                             (best, "random"), (PAPER_MOSSE, "heuristic")):
                    if a in w and c in w:
                        diff = (w[a] - w[c]).mean()
                        tests.append(f"{'-' if diff < 0 else '+'}{abs(diff):.4f} "
                                     f"(p={wilcoxon(w[a].to_numpy(), w[c].to_numpy()):.2g})")
                    else:
                        tests.append("-")
                out.append(f"| {scen} | {data} | {b:.0%} | " + " | ".join(row + tests) + " |")
    return "\n".join(out)


def significance(comp: pd.DataFrame) -> str:
    """Per (method, baseline) family of (cell, budget, objective) comparisons: the counts of
    significantly better / worse comparisons, raw (p < 0.05) and with Holm's correction within
    the family (``comparisons.csv``'s ``p_holm``, whose family is this one: the claim a reader
    should take), and the mean win rate."""
    lines = ["| method | vs | cells | significantly better (p<0.05) | significantly worse | "
             "better, Holm | worse, Holm | mean win rate |", "|---" * 8 + "|"]
    for (a, b), g in comp.groupby(["method_a", "method_b"]):
        lower, higher = g["mean_diff"].to_numpy() < 0, g["mean_diff"].to_numpy() > 0
        raw = g["p_value"].to_numpy() < 0.05
        corrected = g["p_holm"].to_numpy() < 0.05
        win = g["win_rate_a"].mean()
        lines.append(f"| {a} | {b} | {len(g)} | {int((raw & lower).sum())} | "
                     f"{int((raw & higher).sum())} | {int((corrected & lower).sum())} | "
                     f"{int((corrected & higher).sum())} | {win:.2f} |")
    return "\n".join(lines)


def consistency(sm: pd.DataFrame) -> str:
    lines = ["| dataset | team scenario | Spearman rho of method means vs single (per budget) |",
             "|---|---|---|"]
    for data in DATASETS:
        base = sm[(sm["dataset"] == data) & (sm["scenario"] == "single")]
        for scen in ("homogeneous", "heterogeneous"):
            team = sm[(sm["dataset"] == data) & (sm["scenario"] == scen)]
            rhos = []
            for b in sorted(base["budget"].unique()):
                x = base[base["budget"] == b].groupby("method")["metric"].mean()
                y = team[team["budget"] == b].groupby("method")["metric"].mean()
                common = x.index.intersection(y.index)
                rhos.append(f"{b:.0%}: {stats.spearmanr(x[common], y[common]).statistic:.2f}")
            lines.append(f"| {data} | {scen} | " + ", ".join(rhos) + " |")
    return "\n".join(lines)


def map_correlations(sm: pd.DataFrame, best: str, setups: int) -> str:
    """Pairwise Pearson correlation of each setup's objective maps, and whether setups with more
    similar maps show a smaller advantage of MO-SS-E over the uniform baseline (single agent)."""
    lines = ["| dataset | pair | mean correlation over setups |", "|---|---|---|"]
    extra = []
    for data in DATASETS:
        cfg = {"name": data, "grid": 64, "n_maps": 3, "n_peaks": [1, 3], "width": [0.05, 0.15],
               "margin": 0.1, "window": 0.5, "sun_azimuth": [90.0, 270.0],
               "sun_elevation": [15.0, 45.0], "n_entropy_samples": 15}
        st = make_setups(cfg, {"name": "single", "team_sizes": [1]}, setups=setups, seed=0,
                         domain=[1.0, 1.0])
        flat = st.maps.reshape(st.maps.shape[0], st.maps.shape[1], -1)
        names = st.objective_names
        per_setup = []
        constant = (flat.std(axis=-1) == 0)  # a map with one value everywhere (e.g. no shadow)
        for i in range(3):
            for j in range(i + 1, 3):
                ok = ~(constant[:, i] | constant[:, j])
                r = np.full(len(flat), np.nan)
                r[ok] = [np.corrcoef(f[i], f[j])[0, 1] for f in flat[ok]]
                per_setup.append(r)
                lines.append(f"| {data} | {names[i]}-{names[j]} | {np.nanmean(r):.2f} "
                             f"({int(ok.sum())} of {len(ok)} setups; the others have a constant "
                             "map) |" if not ok.all() else
                             f"| {data} | {names[i]}-{names[j]} | {r.mean():.2f} |")
        similarity = np.nanmean(per_setup, axis=0)  # (setups,)
        cell = sm[(sm["dataset"] == data) & (sm["scenario"] == "single")]
        for b in (0.25, 0.5):
            w = cell[np.isclose(cell["budget"], b)].pivot_table(index="setup", columns="method",
                                                               values="metric")
            if best not in w or "uniform" not in w:
                continue
            adv = (w["uniform"] - w[best]) / w["uniform"]  # relative advantage of MO-SS-E
            sim = similarity[w.index.to_numpy()]
            ok = np.isfinite(sim)
            adv = adv[ok]
            rho = stats.spearmanr(sim[ok], adv.to_numpy())
            extra.append(f"- {data}, budget {b:.0%}: Spearman rho between a setup's mean map "
                         f"correlation and the relative advantage of {best} over uniform = "
                         f"{rho.statistic:.2f} (p = {rho.pvalue:.2g}, {len(adv)} setups)")
    return "\n".join(lines) + "\n\n" + "\n".join(extra)


def extra_study(path: Path, factor: str, label: str) -> str:
    pq = path / "results.parquet"
    if not pq.exists():
        return f"(not run: {pq} missing)\n"
    df = pd.read_parquet(pq)
    sm = df.groupby(["dataset", "scenario", "method", factor, "budget", "setup"],
                    as_index=False)["metric"].mean()
    table = sm.groupby(["dataset", "scenario", "method", factor, "budget"])["metric"].mean()
    table = table.unstack("budget")
    table.columns = [f"{b:.0%}" for b in table.columns]
    text = [f"Mean metric over objectives and setups by {label} and budget:", "",
            "| dataset | scenario | method | " + label + " | " + " | ".join(table.columns) + " |",
            "|---" * (4 + len(table.columns)) + "|"]
    for key, row in table.iterrows():
        text.append("| " + " | ".join(str(k) for k in key) + " | "
                    + " | ".join(f"{v:.4f}" for v in row) + " |")
    return "\n".join(text) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--results", default="results/paper")
    parser.add_argument("--setups", type=int, default=25)
    args = parser.parse_args()
    root = Path(args.results)
    df = pd.read_parquet(root / "results.parquet")
    paper = pd.read_csv(HERE / "paper_reported.csv")
    comp = pd.read_csv(root / "comparisons.csv")
    best = best_mosse(df)
    sm = setup_means(df)
    table, agree = winners(df, paper, best)
    text = [
        "# Paper comparison (generated by experiments/paper_report.py)", "",
        f"Best MO-SS-E variant overall (lowest mean metric): **{best}**; the paper's own method "
        f"corresponds to **{PAPER_MOSSE}** (projection by lambda value).", "",
        "## Winner of each cell (lowest mean ergodic metric)", "",
        f"Agreement with the paper's winner: paper's three methods {agree['paper_three']}/"
        f"{agree['cells']} cells; {best} vs the baselines {agree['best_vs_baselines']}/"
        f"{agree['cells']} cells.", "", table, "",
        "## The paper's findings, per cell and budget (mean over objectives; differences "
        "a - b, Wilcoxon signed-rank across setups)", "", findings(sm, best), "",
        "## Significance over all (cell, budget, objective) comparisons", "",
        "Two-sided Wilcoxon signed-rank tests over the setups; each (method, baseline) pair "
        "is one family of its comparisons, and the Holm columns correct within it (better or "
        "worse by the sign of the difference of the setups' means).", "",
        significance(comp), "",
        "## Team results vs single-agent results (method ordering)", "", consistency(sm), "",
        "## Correlation between objective maps", "",
        map_correlations(sm, best, args.setups), "",
        "## Extra study: inaccurate prior", "",
        extra_study(root / "inaccurate_prior", "prior_noise", "prior noise"),
        "## Extra study: several sensors at once", "",
        extra_study(root / "simultaneous", "one_sensor_at_a_time", "one sensor at a time"),
    ]
    (root / "analysis.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
