"""The planning maps compared (README, "Choosing the planning map"): the closed loop's final
metric with ``closed_loop.map`` = ``mean`` (the first 12 setups of ``results/closed_loop`` at prior
noise 1.0), ``explore`` and ``ucb`` (the studies ``results/closed_loop/map_explore``,
``map_ucb``: the same setups, design and seeds), paired over setups against ``mean`` with Holm's
correction over the (cell, budget) comparisons of each map.

    python experiments/planning_maps.py [--results results/closed_loop]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import _compare
import pandas as pd
from _common import setup_means

METHODS = ("mosse_systematic_polish", "uniform")


def final_rows(df: pd.DataFrame, mode: str, setups: int) -> pd.DataFrame:
    """The final rows of ``mode`` at prior noise 1.0 for the first ``setups`` setups."""
    keep = df.final & (df["mode"] == mode) & (df.prior_noise == 1.0) & (df.setup < setups)
    return df[keep & df.method.isin(METHODS)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results/closed_loop"))
    args = parser.parse_args(argv)
    study = {m: pd.read_parquet(args.results / f"map_{m}" / "results.parquet")
             for m in ("ucb", "explore")}
    main_rows = pd.read_parquet(args.results / "results.parquet")
    setups = int(study["ucb"].setup.max()) + 1
    frames = [final_rows(main_rows, "closed_loop", setups).assign(map="mean")]
    frames += [final_rows(df, "closed_loop", setups).assign(map=m) for m, df in study.items()]
    offline = final_rows(main_rows, "offline", setups)
    rows = pd.concat(frames, ignore_index=True)
    cell = ["method", "dataset", "scenario", "budget"]
    sm = setup_means(rows, "map")
    print(f"{setups} setups, prior noise 1.0; mean final metric (offline on the prior: "
          + ", ".join(f"{m} {offline[offline.method == m].metric.mean():.3f}" for m in METHODS)
          + ")")
    print("| method | mean | explore | ucb |")
    print("|---|---|---|---|")
    for m in METHODS:
        means = rows[rows.method == m].groupby("map").metric.mean()
        print(f"| {m} | {means['mean']:.3f} | {means['explore']:.3f} | {means['ucb']:.3f} |")
    print("\nAgainst `mean` (paired Wilcoxon over setups, Holm within each method x map):")
    print("| method | map | comparisons | better | worse | median relative change |")
    print("|---|---|---|---|---|---|")
    for m in METHODS:
        for other in ("explore", "ucb"):
            comp = _compare.paired(sm[sm.method == m], "map", other, "mean", by=cell)
            better, worse = _compare.holm_significance(comp)
            print(f"| {m} | {other} | {len(comp)} | {better} | {worse} | "
                  f"{comp.rel_change.median():+.1%} |")


if __name__ == "__main__":
    main()
