"""Analyse the collected `experiment=closed_loop` sweep and write results/closed_loop/README.md.

Reads ``results/closed_loop/results.parquet`` (``ergosense-collect``; every round of every
mission) and one mission's ``plan.npz`` from the sweep folder for the figures, and answers, with
numbers: does replanning (R = 4 rounds) recover MO-SS-E's lead under a wrong prior, for which
methods, budgets and scenarios, and at what compute cost.

    python experiments/closed_loop_report.py [--results results/closed_loop]
        [--sweep multirun/closed_loop]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from _compare import paired, significance, wilcoxon

from ergosense.experiment.io import read_npz
from ergosense.report.mission import animate_mission, plot_mission_rounds

BEST = "mosse_systematic_polish"
PAPER = "mosse_free"
BASELINES = ("uniform", "heuristic")
SCENARIOS = ("single", "homogeneous", "heterogeneous")


def setup_means(df: pd.DataFrame) -> pd.DataFrame:
    keys = ["dataset", "scenario", "method", "prior_noise", "rounds", "budget", "setup"]
    return df.groupby(keys, as_index=False)[["metric", "belief_rmse", "posterior_sd"]].mean()


def overview(sm: pd.DataFrame) -> str:
    t = sm.groupby(["method", "prior_noise", "rounds"])["metric"].mean().unstack("rounds")
    lines = ["| method | prior noise | offline (R = 1) | closed loop (R = 4) | change |",
             "|---|---|---|---|---|"]
    for (m, pn), row in t.iterrows():
        lines.append(f"| {m} | {pn} | {row[1]:.4f} | {row[4]:.4f} | "
                     f"{(row[4] - row[1]) / row[1]:+.0%} |")
    return "\n".join(lines)


def closed_vs_offline(sm: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """Paired Wilcoxon (over setups) of R = 4 vs R = 1, per method, cell, noise and budget."""
    comp = paired(sm, "rounds", 4, 1, ["method", "dataset", "scenario", "prior_noise", "budget"])
    comp = comp.drop(columns="max_abs_rel").rename(columns={"old": "offline",
                                                            "new": "closed_loop"})
    lines = ["| method | comparisons | closed loop significantly better (p < 0.05) | "
             "significantly worse | median relative change | mean win rate |",
             "|---|---|---|---|---|---|"]
    for m, g in comp.groupby("method"):
        better, worse = significance(g)
        lines.append(f"| {m} | {len(g)} | {better} | {worse} | {g.rel_change.median():+.0%} | "
                     f"{g.win_rate.mean():.2f} |")
    return "\n".join(lines), comp


def by_factor(comp: pd.DataFrame, factor: str) -> str:
    t = comp.groupby(["method", factor])["rel_change"].median().unstack(factor)
    cols = list(t.columns)
    lines = ["| method | " + " | ".join(str(c) for c in cols) + " |",
             "|---" * (len(cols) + 1) + "|"]
    for m, row in t.iterrows():
        lines.append(f"| {m} | " + " | ".join(f"{v:+.0%}" for v in row) + " |")
    return "\n".join(lines)


def uniform_wins(sm: pd.DataFrame, pn: float, R: int) -> list[str]:
    """The (dataset/scenario/budget) cells where uniform sampling is significantly better."""
    out = []
    g = sm[(sm["prior_noise"] == pn) & (sm["rounds"] == R)]
    for (d, sc, b), c in g.groupby(["dataset", "scenario", "budget"]):
        w = c.pivot_table(index="setup", columns="method", values="metric")
        if BEST in w and "uniform" in w and wilcoxon(w[BEST], w["uniform"]) < 0.05 \
                and w[BEST].mean() > w["uniform"].mean():
            out.append(f"{d} {sc} {b:.0%}")
    return out


def lead(sm: pd.DataFrame) -> tuple[str, dict]:
    """Is MO-SS-E (the best variant) better than each baseline, offline and closed loop?"""
    lines = ["| prior noise | rounds | vs | cells x budgets | MO-SS-E significantly better | "
             "significantly worse | mean ratio MO-SS-E / baseline |", "|---" * 7 + "|"]
    counts = {}
    for (pn, R), g in sm.groupby(["prior_noise", "rounds"]):
        for base in BASELINES:
            better = worse = n = 0
            ratios = []
            for _, c in g.groupby(["dataset", "scenario", "budget"]):
                w = c.pivot_table(index="setup", columns="method", values="metric")
                if BEST not in w or base not in w:
                    continue
                n += 1
                p = wilcoxon(w[BEST], w[base])
                better += int(p < 0.05 and w[BEST].mean() < w[base].mean())
                worse += int(p < 0.05 and w[BEST].mean() > w[base].mean())
                ratios.append(w[BEST].mean() / w[base].mean())
            counts[(pn, R, base)] = (better, worse, n)
            lines.append(f"| {pn} | {R} | {base} | {n} | {better} | {worse} | "
                         f"{np.mean(ratios):.2f} |")
    return "\n".join(lines), counts


def belief_table(df: pd.DataFrame) -> str:
    g = df[df["rounds"] == 4].groupby(["prior_noise", "round"])[["belief_rmse", "posterior_sd"]]
    t = g.mean()
    lines = ["| prior noise | after round | belief RMSE (relative) | "
             "mean posterior sd (relative) |", "|---|---|---|---|"]
    for (pn, r), row in t.iterrows():
        lines.append(f"| {pn} | {r + 1} | {row.belief_rmse:.4f} | {row.posterior_sd:.4f} |")
    off = df[df["rounds"] == 1].groupby("prior_noise")[["belief_rmse", "posterior_sd"]].mean()
    for pn, row in off.iterrows():
        lines.append(f"| {pn} | offline, after the mission | {row.belief_rmse:.4f} | "
                     f"{row.posterior_sd:.4f} |")
    return "\n".join(lines)


JOB = ["dataset", "scenario", "method", "prior_noise"]


def round_costs(df: pd.DataFrame) -> pd.DataFrame:
    """Per method: the offline solve (round 0's plan, from the job that computed it rather than
    read it from the cache), a replanning round of R = 4 (its rounds after the first: plan,
    execute, measure, belief update, evaluate) and, of it, everything but obtaining the plan;
    the missions' costs as if each job had planned its own round 0. Every (cell, noise,
    method) needs one job that computed round 0 (a sweep run from an empty cache)."""
    rounds = df.drop_duplicates([*JOB, "rounds", "round"])
    first = rounds[rounds["round"] == 0]
    computed = first[~first["round0_cached"].astype(bool)]
    missing = first.set_index(JOB).index.unique().difference(computed.set_index(JOB).index)
    if len(missing):
        raise ValueError(f"no job computed round 0 for {list(missing)[:3]} (of {len(missing)}); "
                         "rerun the sweep with an empty cache to measure the costs")
    solve = computed.groupby(JOB)["round_plan_s"].first()
    rest0 = (first["round_wall_s"] - first["round_plan_s"]).set_axis(
        pd.MultiIndex.from_frame(first[[*JOB, "rounds"]]))
    later = rounds[(rounds["rounds"] == 4) & (rounds["round"] > 0)]
    missions = pd.DataFrame({
        "offline_solve": solve,
        "offline_mission": solve + rest0.xs(1, level="rounds"),
        "closed_loop_mission": solve + rest0.xs(4, level="rounds")
        + later.groupby(JOB)["round_wall_s"].sum()})
    per_method = missions.groupby("method").mean()
    per_method["round"] = later.groupby("method")["round_wall_s"].mean()
    per_method["round_rest"] = (later["round_wall_s"] - later["round_plan_s"]).groupby(
        later["method"]).mean()
    per_method["elements"] = int(df.drop_duplicates([*JOB, "setup", "budget"]).groupby(JOB)
                                 .size().median())
    return per_method


def cost(df: pd.DataFrame) -> str:
    c = round_costs(df)
    lines = ["| method | offline solve (s) | replanning round (s) | of it, all but the plan "
             "(s) | round / offline solve | offline mission (s) | 4-round mission (s) | "
             "ratio |", "|---|---|---|---|---|---|---|---|"]
    for m, row in c.iterrows():
        lines.append(f"| {m} | {row.offline_solve:.2f} | {row['round']:.2f} | "
                     f"{row.round_rest:.2f} | {row['round'] / row.offline_solve:.2f} | "
                     f"{row.offline_mission:.2f} | {row.closed_loop_mission:.2f} | "
                     f"{row.closed_loop_mission / row.offline_mission:.2f} |")
    return "\n".join(lines)


def figures(sweep: Path, out: Path) -> list[str]:
    """The round-by-round figure and the GIF of one MO-SS-E mission (terrain, homogeneous)."""
    pattern = ("closed_loop.rounds=4,dataset=terrain,method=" + BEST
               + ",prior.noise=1.0,scenario=homogeneous")
    job = sweep / pattern
    if not (job / "plan.npz").exists():
        return [f"(figure not drawn: {job / 'plan.npz'} missing)"]
    plan = read_npz(job / "plan.npz")
    element = int(np.flatnonzero(np.isclose(plan["element_budget"], 0.25))[0])
    plot_mission_rounds(plan, element, out / "mission_rounds.png")
    animate_mission(plan, element, out / "mission.gif")
    return ["![mission round by round](mission_rounds.png)", "",
            "![the same mission, step by step](mission.gif)"]


def answer(comp: pd.DataFrame, counts: dict, df: pd.DataFrame, sm: pd.DataFrame) -> str:
    """The README's answer, in numbers taken from the tables above."""
    med = comp.groupby("method")["rel_change"].median()
    sig = pd.DataFrame({m: significance(g) for m, g in comp.groupby("method")},
                       index=["better", "worse"]).T
    by_scen = comp.groupby(["method", "scenario"])["rel_change"].median().unstack()
    by_budget = comp.groupby(["method", "budget"])["rel_change"].median().unstack()
    lines = ["**Does replanning recover MO-SS-E's lead under a wrong prior? Not where it had lost "
             "it:** replanning helps most the methods that fit the prior worst, and it does not "
             "win back the near-uniform terrain cells where spreading samples evenly beats "
             "fitting a wrong prior.", "",
             "- **Which methods gain.** Median change of the final metric, closed loop vs offline "
             "(negative = better), over the 36 (cell, noise, budget) comparisons: "
             + "; ".join(f"{m} {med[m]:+.0%} (significantly better in {int(sig.better[m])}, "
                         f"worse in {int(sig.worse[m])})" for m in med.index) + "."]
    if BEST in by_scen.index:
        lines.append(
            f"- **{BEST}** gains in teams ({by_scen.loc[BEST, 'homogeneous']:+.0%} homogeneous, "
            f"{by_scen.loc[BEST, 'heterogeneous']:+.0%} heterogeneous) and at higher budgets "
            f"({', '.join(f'{b:.0%}: {v:+.0%}' for b, v in by_budget.loc[BEST].items())}), "
            f"but not for a single agent ({by_scen.loc[BEST, 'single']:+.0%}).")
    for pn in sorted({k[0] for k in counts}):
        off, cl = counts.get((pn, 1, "uniform")), counts.get((pn, 4, "uniform"))
        if off and cl:
            lines.append(
                f"- **MO-SS-E's lead under prior noise {pn}.** {BEST} is significantly better "
                f"than uniform sampling in {off[0]} and worse in {off[1]} of {off[2]} (cell, "
                f"budget) comparisons offline, and in {cl[0]} / {cl[1]} with replanning; against "
                f"the heuristic in {counts[(pn, 1, 'heuristic')][0]} and "
                f"{counts[(pn, 4, 'heuristic')][0]} of {off[2]}. Uniform sampling stays "
                f"better offline in {', '.join(uniform_wins(sm, pn, 1)) or 'no cell'} and with "
                f"replanning in {', '.join(uniform_wins(sm, pn, 4)) or 'no cell'}.")
    c = round_costs(df)
    if BEST in c.index:
        b = c.loc[BEST]
        lines.append(
            f"- **Cost.** For {BEST} a replanning round took {b['round']:.2f} s, "
            f"{b['round'] / b.offline_solve:.2f} of the offline solve ({b.offline_solve:.2f} s; "
            f"shorter horizons with 100 warm-started steps, plus {b.round_rest:.2f} s to "
            f"execute, measure, update the belief with its evidence fit and evaluate), so a "
            f"4-round mission costs {b.closed_loop_mission / b.offline_mission:.1f}x the offline "
            f"one ({b.closed_loop_mission:.1f} s vs {b.offline_mission:.1f} s per cell of "
            f"{int(b.elements)} elements). The cell's MO-ES, shared by every job of the cell, "
            "is not included.")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--results", default="results/closed_loop")
    parser.add_argument("--sweep", default="multirun/closed_loop")
    parser.add_argument("--wall", help="the sweep's wall time, to quote (e.g. '23 min 08 s')")
    args = parser.parse_args()
    out = Path(args.results)
    df = pd.read_parquet(out / "results.parquet")
    final = df[df["final"].astype(bool)]
    sm = setup_means(final)
    table, comp = closed_vs_offline(sm)
    comp.to_csv(out / "closed_vs_offline.csv", index=False)
    lead_table, counts = lead(sm)
    text = [
        "# Closed loop: measure, update the belief, replan (generated by "
        "experiments/closed_loop_report.py)", "",
        "Regenerate with `bash experiments/reproduce_closed_loop.sh`. Design: "
        "`experiment=closed_loop` — methods uniform, heuristic, mosse_free, "
        f"{BEST}; prior noise 0.5 and 1.0 (the planner starts from the perturbed maps); R = 1 "
        "(the offline plan on the prior) and R = 4 rounds; synthetic and terrain maps; single, "
        "homogeneous and heterogeneous teams; budgets 10/25/50 %; 25 setups; sensor noise 5 % "
        "of the prior map's maximum; exact GP belief with the prior as mean and empirical-Bayes "
        "hyperparameters per (element, sensor) and round; later rounds warm-started with 100 Adam "
        "steps (the first round: 300). "
        "Every metric is the ergodic metric of each sensor's executed samples against its TRUE "
        "map (lower is better).", "",
        *([f"The sweep (96 jobs, 2 parallel) took {args.wall} wall on the 2-core development "
           "machine."] if args.wall else []), "",
        "## Mean metric, offline vs closed loop", "", overview(sm), "",
        "## Closed loop vs offline, paired over setups (Wilcoxon), per method, cell, noise and "
        "budget", "", table, "",
        "Median relative change by budget:", "", by_factor(comp, "budget"), "",
        "Median relative change by scenario:", "", by_factor(comp, "scenario"), "",
        "Median relative change by dataset:", "", by_factor(comp, "dataset"), "",
        f"## Does replanning recover MO-SS-E's lead? ({BEST} vs each baseline, per cell and "
        "budget)", "", lead_table, "",
        "## Answer", "", answer(comp, counts, df, sm), "",
        "## The belief, round by round (R = 4)", "", belief_table(df), "",
        "## Compute cost", "", cost(df), "",
        "## One mission", "", *figures(Path(args.sweep), out), "",
    ]
    (out / "README.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))
    return counts


if __name__ == "__main__":
    main()
