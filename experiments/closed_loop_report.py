"""Analyse the collected `experiment=closed_loop` sweep and write results/closed_loop/README.md.

Reads ``results/closed_loop/results.parquet`` (``ergosense-collect``; every round of every
mission and control) and one mission's ``plan.npz`` from the sweep folder for the figures, and
answers, with numbers: does the closed loop beat the offline plan on the prior, is that the value
of information (against ``replan_prior``, the same rounds without learning), how much of the
wrong-prior gap it closes (the floor: the offline plan on the true maps), does replanning cost
anything by itself (``oracle`` vs the offline plan on the truth), does MO-SS-E beat uniform
sampling, does the belief learn, and at what compute cost.

Statistics: every comparison is a two-sided paired Wilcoxon signed-rank test over the setups'
mean metric (mean over the sensors), and the significance counts use Holm's correction within
each family (one method x one comparison: its 36 (cell, noise, budget) tests); a significant
comparison counts as better or worse by the sign of the difference of the setups' means (the
tables' own figure); :func:`count_bootstrap` also counts by the sign of the signed-rank sums
(the test's own direction), and :func:`direction_line` says where the two disagree.

    python experiments/closed_loop_report.py [--results results/closed_loop]
        [--sweep multirun/closed_loop] [--wall "8 min 10 s"] [--study]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from _compare import (
    holm,
    holm_significance,
    paired,
    paired_frames,
    wilcoxon,
    wilcoxon_rows,
)
from scipy.stats import rankdata

from ergosense.experiment.io import read_npz
from ergosense.report.mission import animate_mission, plot_mission_rounds

BEST = "mosse_systematic_polish"
SCENARIOS = ("single", "homogeneous", "heterogeneous")
CELL = ["dataset", "scenario", "prior_noise", "budget"]
MODES = ("offline", "closed_loop", "replan_prior", "oracle", "offline_truth")
GAP_REPS, GAP_SEED = 2000, 0  # the gap's bootstrap: resamples and the seed of their draws
POWER_REPS, POWER_SEED = 1000, 0  # the significance counts' bootstrap: draws and their seed
HOLM = ("paired Wilcoxon over setups, Holm-corrected within each family (method x comparison), "
        "p < 0.05; better or worse by the sign of the difference of the setups' mean metrics")


def setup_means(final: pd.DataFrame) -> pd.DataFrame:
    """Per (cell, method, mode, setup): the mean over the sensors of the final metric."""
    keys = ["dataset", "scenario", "method", "mode", "prior_noise", "budget", "setup"]
    return final.groupby(keys, as_index=False)["metric"].mean()


def compare(sm: pd.DataFrame, new: str, old: str) -> pd.DataFrame:
    """``paired`` of mode ``new`` vs ``old`` per method and (cell, noise, budget), with the Holm
    p-values of each method's family."""
    comp = paired(sm[sm["mode"].isin([new, old])], "mode", new, old, ["method", *CELL])
    comp["p_holm"] = comp.groupby("method")["p_value"].transform(lambda p: holm(p.to_numpy()))
    return comp


def verdicts(comp: pd.DataFrame, label: str) -> str:
    lines = [f"| method | comparisons | {label}: significantly better | significantly worse | "
             "median relative change | mean win rate |", "|---|---|---|---|---|---|"]
    for m, g in comp.groupby("method"):
        better, worse = holm_significance(g)
        lines.append(f"| {m} | {len(g)} | {better} | {worse} | {g.rel_change.median():+.1%} | "
                     f"{g.win_rate.mean():.2f} |")
    return "\n".join(lines)


def mode_means(sm: pd.DataFrame) -> str:
    t = sm.groupby(["method", "prior_noise", "mode"])["metric"].mean().unstack("mode")
    cols = [m for m in MODES if m in t]
    lines = ["| method | prior noise | " + " | ".join(cols) + " |", "|---" * (len(cols) + 2) + "|"]
    for (m, pn), row in t.iterrows():
        lines.append(f"| {m} | {pn} | " + " | ".join(f"{row[c]:.4f}" for c in cols) + " |")
    return "\n".join(lines)


def gap_closed(sm: pd.DataFrame) -> pd.DataFrame:
    """Per method and (cell, noise, budget): ``(offline - closed) / (offline - offline_truth)`` of
    the setups' mean metrics (NaN where the offline plan on the prior is no worse than the one on
    the truth: no gap to close)."""
    t = sm.groupby(["method", *CELL, "mode"])["metric"].mean().unstack("mode")
    gap = t["offline"] - t["offline_truth"]
    out = pd.DataFrame({"gap": gap, "closed": share_closed(t["offline"], t["closed_loop"],
                                                           t["offline_truth"])})
    return out.reset_index()


def share_closed(offline, closed, truth):
    """``(offline - closed) / (offline - truth)``, NaN where ``offline <= truth`` (no gap);
    pandas or numpy arrays alike."""
    gap = offline - truth
    return (offline - closed) / np.where(gap > 0, gap, np.nan)


def gap_intervals(sm: pd.DataFrame, method: str, reps: int = GAP_REPS, seed: int = GAP_SEED
                  ) -> dict:
    """A 95 % percentile bootstrap interval of the median gap closed per scenario for
    ``method``: the setups (shared by a scenario's cells) resampled with replacement, the same
    draw for every cell and mode, each cell's gap recomputed from the resampled setups' means
    and the median taken over the cells with a gap. ``{scenario: (low, high)}``."""
    out = {}
    m = sm[(sm.method == method) & sm["mode"].isin(["offline", "closed_loop", "offline_truth"])]
    for scenario, g in m.groupby("scenario"):
        t = g.pivot_table(index=[*CELL, "setup"], columns="mode", values="metric")
        t = t.unstack("setup")  # (cell, (mode, setup))
        setups = t["offline"].columns
        values = {k: t[k][setups].to_numpy() for k in ("offline", "closed_loop", "offline_truth")}
        # one draw per scenario from the seed: its interval does not depend on the others
        draws = np.random.default_rng(seed).integers(0, len(setups), size=(reps, len(setups)))
        means = {k: v[:, draws].mean(-1) for k, v in values.items()}  # (cell, reps)
        closed = share_closed(means["offline"], means["closed_loop"], means["offline_truth"])
        with warnings.catch_warnings():  # a resample can leave no cell with a gap: NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            medians = np.nanmedian(closed, axis=0)
        out[scenario] = tuple(np.nanpercentile(medians, [2.5, 97.5]))
    return out


def gap_table(gaps: pd.DataFrame) -> str:
    t = gaps.groupby(["method", "scenario"])["closed"].median().unstack("scenario")
    cols = [s for s in SCENARIOS if s in t]
    lines = ["| method | " + " | ".join(cols) + " | all |", "|---" * (len(cols) + 2) + "|"]
    for m, row in t.iterrows():
        allm = gaps[gaps.method == m]["closed"].median()
        lines.append(f"| {m} | " + " | ".join(f"{row[c]:.0%}" for c in cols)
                     + f" | {allm:.0%} |")
    return "\n".join(lines)


def replanning_cost(sm: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """Oracle (R rounds on the truth) vs offline on the truth: per method and cell (dataset,
    scenario, noise, budget), the median over setups of ``oracle / offline_truth - 1``."""
    w = sm[sm["mode"].isin(["oracle", "offline_truth"])].pivot_table(
        index=["method", *CELL, "setup"], columns="mode", values="metric")
    ratio = (w["oracle"] / w["offline_truth"] - 1).groupby(["method", *CELL]).median()
    r = ratio.rename("median_excess").reset_index()
    lines = ["| method | cells | cells > +1 % | worst cell (median over setups) | median cell |",
             "|---|---|---|---|---|"]
    for m, g in r.groupby("method"):
        lines.append(f"| {m} | {len(g)} | {int((g.median_excess > 0.01).sum())} | "
                     f"{g.median_excess.max():+.2%} | {g.median_excess.median():+.2%} |")
    return "\n".join(lines), r


def _uniform_picks(sm: pd.DataFrame):
    """Per (cell, noise, budget): ``(key, w)``, ``w`` the setups' metrics of MO-SS-E and of
    uniform sampling, each at its better mode of offline and closed loop (by the mean over
    setups)."""
    best_mode = sm[sm["mode"].isin(["offline", "closed_loop"])].groupby(
        ["method", *CELL, "mode"])["metric"].mean().unstack("mode").idxmin(axis=1)
    for key, g in sm.groupby(CELL):
        picks = {}
        for m in (BEST, "uniform"):
            mode = best_mode.get((m, *key))
            if mode is None:
                break
            picks[m] = g[(g.method == m) & (g["mode"] == mode)].set_index("setup")["metric"]
        if len(picks) == 2:
            yield key, pd.DataFrame(picks).dropna()


def versus_uniform(sm: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """Per (cell, noise, budget): each method's better mode of offline and closed loop (by the
    mean over setups), MO-SS-E against uniform sampling, paired over setups."""
    rows = [{**dict(zip(CELL, key, strict=True)), "mosse": w[BEST].mean(),
             "uniform": w["uniform"].mean(),
             "rel_change": (w[BEST].mean() - w["uniform"].mean()) / w["uniform"].mean(),
             "p_value": wilcoxon(w[BEST], w["uniform"])} for key, w in _uniform_picks(sm)]
    comp = pd.DataFrame(rows)
    better, worse = holm_significance(comp)
    lines = [f"| comparisons | {BEST} significantly better | significantly worse | "
             "median ratio MO-SS-E / uniform |", "|---|---|---|---|",
             f"| {len(comp)} | {better} | {worse} | {(1 + comp.rel_change).median():.2f} |"]
    return "\n".join(lines), comp


def mode_pairs(sm: pd.DataFrame, method: str, new: str, old: str) -> list:
    """Per (cell, noise, budget) of ``method``: ``(a, b)``, the setups' metrics at mode ``new``
    and at ``old`` (setups with both, in setup order): the family of :func:`compare`."""
    return [(w[new].to_numpy(), w[old].to_numpy()) for _, w in paired_frames(
        sm[(sm.method == method) & sm["mode"].isin([new, old])], "mode", new, old, CELL)]


def uniform_pairs(sm: pd.DataFrame) -> list:
    """The family of :func:`versus_uniform` as ``(MO-SS-E, uniform)`` metric arrays."""
    return [(w[BEST].to_numpy(), w["uniform"].to_numpy()) for _, w in _uniform_picks(sm)]


def count_bootstrap(pairs: list, size: int | None = None, reps: int = POWER_REPS,
                    seed: int = POWER_SEED) -> np.ndarray:
    """``(reps, 3)``: ``(better, worse, worse by ranks)``, the family's comparisons where the
    first of each pair is significantly lower (higher: by the means, and by the rank sums'
    sign, :func:`signed_rank_sum`) than the second (Holm within the family, as
    :func:`_compare.holm_significance`), with its setups drawn with replacement, ``size`` per
    comparison (default: as many as there are), the same draw for every comparison (the setups
    are the independent units; every comparison of a family holds the same setups). How often a
    count would reach a target at these effects and this many setups, and how it would change
    with more (the tests of all draws at once: :func:`wilcoxon_rows`)."""
    n = len(pairs[0][0])
    if any(len(a) != n or len(b) != n for a, b in pairs):
        raise ValueError("every comparison of the family must hold the same setups")
    draws = np.random.default_rng(seed).integers(0, n, size=(reps, size or n))
    p = np.ones((reps, len(pairs)))
    diff = np.empty((reps, len(pairs)))
    ranked = np.empty((reps, len(pairs)))
    for j, (a, b) in enumerate(pairs):
        x, y = a[draws], b[draws]
        p[:, j] = wilcoxon_rows(x, y)
        diff[:, j] = x.mean(1) - y.mean(1)
        ranked[:, j] = signed_rank_sum(x - y)
    significant = np.array([holm(row) for row in p]) < 0.05
    return np.stack([(significant & (diff < 0)).sum(1), (significant & (diff > 0)).sum(1),
                     (significant & (ranked > 0)).sum(1)], 1)


def signed_rank_sum(d: np.ndarray) -> np.ndarray:
    """``W+ - W-`` of each row of ``d`` ``(R, n)``: the signed-rank test's own direction (ranks
    of ``|d|`` over the non-zero differences, ties averaged)."""

    ranks = rankdata(np.where(d == 0, np.nan, np.abs(d)), axis=1, nan_policy="omit")
    return np.nansum(np.sign(d) * ranks, axis=1)


def direction_line(families: dict) -> str:
    """Where the mean's sign and the signed-rank sums' sign disagree among the significant (Holm)
    comparisons of ``families`` (name -> list of ``(a, b)`` per-setup metric pairs)."""
    found = []
    for name, pairs in families.items():
        p = np.array([wilcoxon(a, b) for a, b in pairs])
        significant = holm(p) < 0.05
        n = sum(1 for j, (a, b) in enumerate(pairs) if significant[j] and np.sign(
            np.mean(a) - np.mean(b)) != np.sign(signed_rank_sum(
                (np.asarray(a) - np.asarray(b))[None])[0]))
        if n:
            found.append(f"{n} of {name}")
    total = sum(len(p) for p in families.values())
    return (f"Direction check: among the significant comparisons of these {len(families)} "
            f"families ({total} comparisons), the sign of the means' difference and of the "
            "signed-rank sums " + ("agree in every one." if not found else
                                   "disagree in " + ", ".join(found) + "."))


POWER_MIN_SETUPS = 14  # below, scipy's test of a draw with ties is a permutation test (~1 s)


def power_line(pairs: list, target: int, held: str = "") -> str | None:
    """One line on how sure a family's count is: :func:`count_bootstrap` at the sweep's number
    of setups and at twice it, against ``target`` significantly better comparisons (``None``
    for families of fewer than :data:`POWER_MIN_SETUPS` setups; ``held``: what the draws keep
    fixed besides, said in the line)."""
    n = len(pairs[0][0]) if pairs else 0
    if n < POWER_MIN_SETUPS:
        return None
    here, double = count_bootstrap(pairs), count_bootstrap(pairs, 2 * n)
    lo, hi = np.percentile(here[:, 0], [5, 95])
    return (f"How sure the count is (the {n} setups drawn with replacement, {POWER_REPS} draws, "
            f"the same draw for every comparison, seed {POWER_SEED}{held}): "
            f"significantly better in a median {np.median(here[:, 0]):.0f} of {len(pairs)} "
            f"[5-95 %: {lo:.0f}-{hi:.0f}], at least {target} in {(here[:, 0] >= target).mean():.0%}"
            f" of the draws, any significantly worse in {(here[:, 1] > 0).mean():.0%} "
            f"({(here[:, 2] > 0).mean():.1%} by the rank sums' sign); with "
            f"{2 * n} setups a comparison: median {np.median(double[:, 0]):.0f}, at least "
            f"{target} in {(double[:, 0] >= target).mean():.0%}, any worse in "
            f"{(double[:, 1] > 0).mean():.0%} ({(double[:, 2] > 0).mean():.1%} by the rank "
            "sums' sign).")


def belief_groups(df: pd.DataFrame, method: str) -> pd.DataFrame:
    """Per (dataset, scenario, noise, budget): the closed loop's mean belief RMSE after each
    round (mean over setups and sensors), the prior's RMSE, whether every round is no worse than
    the one before, and the final / prior ratio."""
    d = df[(df["mode"] == "closed_loop") & (df["method"] == method)]
    t = d.groupby([*CELL, "round"])["belief_rmse"].mean().unstack("round")
    out = t.copy()
    out.columns = [f"round {c + 1}" for c in t.columns]
    out["prior_rmse"] = d.groupby(CELL)["prior_rmse"].mean()
    out["monotone"] = (t.diff(axis=1).iloc[:, 1:] <= 1e-12).all(axis=1)
    # the belief before any sample is the trend-flattened prior, whose RMSE no row holds: the
    # stricter reading compares round 1 with the prior map's own RMSE as well
    out["from_prior"] = out["monotone"] & (t.iloc[:, 0] <= out["prior_rmse"] + 1e-12)
    out["final_over_prior"] = t.iloc[:, -1] / out["prior_rmse"]
    return out


def belief_rises(df: pd.DataFrame, method: str) -> pd.DataFrame:
    """Every round whose mean belief RMSE is above the previous round's, for ``method``: the two
    means, and the two-sided paired Wilcoxon p-value over the setups (each setup's RMSE the
    mean over its sensors), raw and Holm-corrected within the method's family of every
    round-to-round comparison (groups x (rounds - 1))."""
    d = df[(df["mode"] == "closed_loop") & (df["method"] == method)]
    per_setup = d.groupby([*CELL, "round", "setup"])["belief_rmse"].mean().unstack("round")
    rows = []
    for key, t in per_setup.groupby(level=list(range(len(CELL)))):
        for r in t.columns[1:]:
            before, after = t[r - 1].to_numpy(), t[r].to_numpy()
            rows.append({**dict(zip(CELL, key, strict=True)), "round": r + 1,
                         "before": before.mean(), "after": after.mean(),
                         "p_value": wilcoxon(after, before)})
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["p_holm"] = holm(out["p_value"].to_numpy())
    return out[out["after"] > out["before"] + 1e-12].reset_index(drop=True)


def belief_rise_lines(df: pd.DataFrame) -> str:
    """One sentence per method on its rising rounds (:func:`belief_rises`)."""
    lines = []
    for m in sorted(df["method"].unique()):
        r = belief_rises(df, m)
        if r.empty:
            continue
        items = "; ".join(
            f"{row.dataset} {row.scenario} {row.prior_noise} {row.budget}, round {row['round']}: "
            f"{row.before:.5f} -> {row.after:.5f} (p = {row.p_value:.2g}, Holm {row.p_holm:.2g})"
            for _, row in r.iterrows())
        lines.append(f"- {m}: {items}.")
    if not lines:
        return ""
    return ("Rounds whose belief RMSE rose, with the paired Wilcoxon test of the rise over the "
            "setups (Holm within each method's round-to-round comparisons):\n\n"
            + "\n".join(lines))


def belief_table(groups: pd.DataFrame) -> str:
    cols = [c for c in groups.columns if c.startswith("round")]
    lines = ["| dataset | scenario | prior noise | budget | prior RMSE | "
             + " | ".join(cols) + " | final / prior | every round <= the last |",
             "|---" * (len(cols) + 7) + "|"]
    for key, row in groups.iterrows():
        lines.append("| " + " | ".join(str(k) for k in key) + f" | {row.prior_rmse:.4f} | "
                     + " | ".join(f"{row[c]:.4f}" for c in cols)
                     + f" | {row.final_over_prior:.2f} | {'yes' if row.monotone else 'NO'} |")
    return "\n".join(lines)


def _at_half(g: pd.DataFrame) -> pd.DataFrame:
    """The belief groups at 50 % budget (none when the sweep has no 50 % budget)."""
    if 0.5 not in g.index.get_level_values("budget"):
        return g.iloc[:0].droplevel("budget")
    return g.xs(0.5, level="budget")


def belief_summary(df: pd.DataFrame) -> str:
    lines = ["| method | groups | every round <= the previous | and round 1 <= the prior | "
             "groups at 50 % | final <= 0.6 x prior at 50 % | worst final / prior at 50 % |",
             "|---|---|---|---|---|---|---|"]
    for m in sorted(df["method"].unique()):
        g = belief_groups(df, m)
        half = _at_half(g)
        lines.append(f"| {m} | {len(g)} | {int(g.monotone.sum())} | {int(g.from_prior.sum())} "
                     f"| {len(half)} | "
                     f"{int((half.final_over_prior <= 0.6).sum())} | "
                     f"{half.final_over_prior.max():.2f} |")
    return "\n".join(lines)


def hyperparameter_table(df: pd.DataFrame) -> str:
    d = df[(df["mode"] == "closed_loop") & df["final"].astype(bool)]
    keys = ["dataset", "prior_noise", "objective"]
    t = d.groupby(keys)[["length_scale", "kernel_sd", "noise_sd"]].median()
    trend = (d.groupby(keys)["trend"].mean() if "trend" in d
             else pd.Series(np.nan, index=t.index))
    lines = ["| dataset | prior noise | objective | length scale | kernel sd (log units) | "
             "noise sd (relative) | share with the trend |", "|---|---|---|---|---|---|---|"]
    for key, row in t.iterrows():
        lines.append("| " + " | ".join(str(k) for k in key) + f" | {row.length_scale:.3f} | "
                     f"{row.kernel_sd:.3f} | {row.noise_sd:.3f} | {trend[key]:.2f} |")
    return "\n".join(lines)


def cost_table(df: pd.DataFrame) -> str:
    """Per method: round 0's plan (where the job computed it), a later closed-loop round, the
    missions' walls (sum of their rounds) and the job's wall."""
    r = df.drop_duplicates(["dataset", "scenario", "method", "prior_noise", "mode", "round"])
    cl = r[r["mode"] == "closed_loop"]
    first = cl[(cl["round"] == 0) & ~cl["round0_cached"].astype(bool)]
    miss = r.groupby(["dataset", "scenario", "method", "prior_noise", "mode"])[
        "round_wall_s"].sum().unstack("mode")
    jobs = r.groupby(["dataset", "scenario", "method", "prior_noise"])["wall_time_s"].first()
    lines = ["| method | round 0 of the closed loop (s) | later round (s) | "
             "closed-loop mission (s) | replan_prior (s) | oracle (s) | job (s) | "
             "Adam steps: mission / offline |",
             "|---|---|---|---|---|---|---|---|"]
    steps = df.groupby(["method", "mode"])["adam_steps"].max().unstack("mode")
    for m in sorted(r["method"].unique()):
        mm = miss.xs(m, level="method").reindex(columns=list(MODES))
        lines.append(
            f"| {m} | {first[first.method == m]['round_plan_s'].mean():.2f} | "
            f"{cl[(cl.method == m) & (cl['round'] > 0)]['round_wall_s'].mean():.2f} | "
            f"{mm['closed_loop'].mean():.2f} | {mm['replan_prior'].mean():.2f} | "
            f"{mm['oracle'].mean():.2f} | "
            f"{jobs.xs(m, level='method').mean():.1f} | "
            f"{steps.loc[m, 'closed_loop']:.0f} / {steps.loc[m, 'offline']:.0f} |")
    return "\n".join(lines)


def figures(sweep: Path, out: Path, gif: bool = True) -> list[str]:
    """The round-by-round figure and the GIF of one MO-SS-E mission (terrain, homogeneous, the
    strongest prior error of the sweep)."""
    tokens = ("dataset=terrain", f"method={BEST}", "scenario=homogeneous")
    jobs = sorted(d for d in sweep.glob("*") if (d / "plan.npz").exists()
                  and all(t in d.name.split(",") for t in tokens)
                  and "prior.noise=0.5" not in d.name.split(","))
    if not jobs:
        return [f"(figure not drawn: no {', '.join(tokens)} job with a plan.npz in {sweep})"]
    job = jobs[0]
    plan = read_npz(job / "plan.npz")
    element = int(np.flatnonzero(np.isclose(plan["element_budget"], 0.25))[0])
    plot_mission_rounds(plan, element, out / "mission_rounds.png")
    if not gif:
        return ["![mission round by round](mission_rounds.png)"]
    animate_mission(plan, element, out / "mission.gif")
    return ["![mission round by round](mission_rounds.png)", "",
            "![the same mission, step by step](mission.gif)"]


def summary(df: pd.DataFrame) -> dict:
    """The must-show figures, as numbers (also returned for tests and study scripts)."""
    final = df[df["final"].astype(bool)]
    sm = setup_means(final)
    out = {}
    modes = set(sm["mode"])
    c = compare(sm, "closed_loop", "offline")
    out["closed_vs_offline"] = c
    if "replan_prior" in modes:
        out["closed_vs_replan_prior"] = compare(sm, "closed_loop", "replan_prior")
    if "offline_truth" in modes:
        out["gaps"] = gap_closed(sm)
        out["gap_intervals"] = {m: gap_intervals(sm, m) for m in sorted(set(sm.method))}
        out["replanning_cost"] = replanning_cost(sm)
    out["vs_uniform"] = versus_uniform(sm) if "uniform" in set(sm.method) else None
    out["sm"] = sm
    return out


def _minutes(wall: str | None) -> float | None:
    """``"14 min 56 s"`` -> 14.93 (``None`` if not given)."""
    if not wall:
        return None
    parts = wall.replace("min", " ").replace("s", " ").split()
    return float(parts[0]) + float(parts[1]) / 60 if len(parts) == 2 else None


def _share(num: int, den: int, n: int) -> int:
    """The smallest count that is at least ``num / den`` of ``n``."""
    return -(-num * n // den)


def targets(s: dict, df: pd.DataFrame, wall: str | None) -> str:
    """The closed loop's targets for ``BEST`` (SPEC 10 and the README), measured: met or not."""
    rows = []

    def add(what, figure, met):
        rows.append(f"| {what} | {figure} | {'met' if met else 'NOT met'} |")

    c = s["closed_vs_offline"]
    c = c[c.method == BEST]
    better, worse = holm_significance(c)
    add(f"{BEST} closed loop vs offline: significantly better (Holm) in >= 2/3 of the "
        f"comparisons ({_share(2, 3, len(c))} of {len(c)}), worse in 0",
        f"{better} better, {worse} worse of {len(c)}",
        better >= 2 * len(c) / 3 and worse == 0)
    if "gaps" in s:
        g = s["gaps"][s["gaps"].method == BEST].groupby("scenario")["closed"].median()
        ci = s["gap_intervals"][BEST]
        add("median gap closed >= 50 % in each scenario (95 % bootstrap interval over setups)",
            ", ".join(f"{k} {v:.0%} [{ci[k][0]:.0%}, {ci[k][1]:.0%}]" for k, v in g.items()),
            bool((g >= 0.5).all()))
    if "closed_vs_replan_prior" in s:
        v = s["closed_vs_replan_prior"]
        v = v[v.method == BEST]
        b, w = holm_significance(v)
        add("value of information, closed loop vs replan_prior: better in >= 2/3 "
            f"({_share(2, 3, len(v))} of {len(v)}), worse in 0",
            f"{b} better, {w} worse of {len(v)}", b >= 2 * len(v) / 3 and w == 0)
    if s["vs_uniform"] is not None:
        _, u = s["vs_uniform"]
        b, w = holm_significance(u)
        add(f"{BEST} vs uniform (each at its better mode): better in >= 5/6 "
            f"({_share(5, 6, len(u))} of {len(u)}), worse in 0",
            f"{b} better, {w} worse of {len(u)}", b >= 5 * len(u) / 6 and w == 0)
    if "replanning_cost" in s:
        _, r = s["replanning_cost"]
        add("replanning costs nothing: oracle <= 1 % worse than offline on the truth (median "
            "over setups) in every cell, every method",
            f"{int((r.median_excess > 0.01).sum())} of {len(r)} cells above +1 %; worst "
            f"{r.median_excess.max():+.2%}", bool((r.median_excess <= 0.01).all()))
    steps = df.groupby("mode")["adam_steps"].max()
    if "closed_loop" in steps and "offline" in steps:
        ratio = steps["closed_loop"] / steps["offline"]
        add("a mission's Adam steps <= 2x the offline plan's", f"{ratio:.2f}x", ratio <= 2)
    for m in sorted(df["method"].unique()):
        g = belief_groups(df, m)
        half = _at_half(g)
        add(f"belief ({m}): every round's RMSE <= the previous round's in every group",
            f"{int(g.monotone.sum())} of {len(g)} groups ({int(g.from_prior.sum())} with round "
            "1 against the prior map's RMSE too)", bool(g.monotone.all()))
        if half.empty:
            add(f"belief ({m}): final RMSE <= 0.6 x prior_rmse at 50 % in every group",
                "no 50 % budget in this sweep", False)
            continue
        missed = ", ".join(" ".join(str(k) for k in key)
                           for key in half.index[half.final_over_prior > 0.6])
        add(f"belief ({m}): final RMSE <= 0.6 x prior_rmse at 50 % in every group",
            f"{int((half.final_over_prior <= 0.6).sum())} of {len(half)}; worst "
            f"{half.final_over_prior.max():.2f}" + (f" (missed: {missed})" if missed else ""),
            bool((half.final_over_prior <= 0.6).all()))
    minutes = _minutes(wall)
    if minutes is not None:
        add("the sweep under 10 minutes (2 parallel jobs)", wall, minutes < 10)
    return "\n".join(["| target | measured | |", "|---|---|---|", *rows])


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--results", default="results/closed_loop")
    parser.add_argument("--sweep", default="multirun/closed_loop")
    parser.add_argument("--wall", help="the sweep's wall time, to quote (e.g. '8 min 08 s')")
    parser.add_argument("--title", default="Closed loop: measure, update the belief, replan")
    parser.add_argument("--design", default="", help="a line on what this folder varies")
    parser.add_argument("--notes", help="a markdown file appended (what was tried, what next)")
    parser.add_argument("--no-gif", action="store_true", help="draw no mission GIF")
    args = parser.parse_args()
    out = Path(args.results)
    df = pd.read_parquet(out / "results.parquet")
    s = summary(df)
    sm = s["sm"]
    s["closed_vs_offline"].to_csv(out / "closed_vs_offline.csv", index=False)
    offline_pairs = mode_pairs(sm, BEST, "closed_loop", "offline")
    text = [f"# {args.title} (generated by experiments/closed_loop_report.py)", "",
            "Regenerate with `bash experiments/reproduce_closed_loop.sh` (from a committed "
            "tree; the rows' `code_version` names it).", "", args.design, "",
            *([f"The sweep ({df.groupby(['dataset', 'scenario', 'method', 'prior_noise']).ngroups}"
               f" jobs, 2 parallel) took {args.wall} wall on the 2-core development machine."]
              if args.wall else []), "",
            "## Targets", "", targets(s, df, args.wall), "",
            *([Path(args.notes).read_text()] if args.notes else []),
            "## Mean final metric per mode", "",
            "Modes: `offline` (R = 1 on the prior map), `closed_loop` (R rounds, learning), "
            "`replan_prior` (R rounds on the belief before any sample, no learning; its round 0 "
            "is the closed loop's), `oracle` (R rounds on the true maps), `offline_truth` (R = 1 "
            "on the true maps, the floor). Lower is better.", "",
            mode_means(sm), "",
            f"## Closed loop vs offline ({HOLM})", "",
            verdicts(s["closed_vs_offline"], "closed loop"), "",
            *([f"{BEST}: {line}", ""] if (line := power_line(
                offline_pairs, _share(2, 3, len(offline_pairs)))) else [])]
    if "closed_vs_replan_prior" in s:
        pairs = mode_pairs(sm, BEST, "closed_loop", "replan_prior")
        text += [f"## The value of information: closed loop vs replan_prior ({HOLM})", "",
                 verdicts(s["closed_vs_replan_prior"], "closed loop"), "",
                 *([f"{BEST}: {line}", ""] if (line := power_line(
                     pairs, _share(2, 3, len(pairs)))) else [])]
    if "gaps" in s:
        table, _ = s["replanning_cost"]
        text += ["## The share of the wrong-prior gap closed", "",
                 "(offline - closed loop) / (offline - offline on the truth), of the setups' "
                 "means per (cell, noise, budget); median per method and scenario (cells "
                 "without a gap, offline <= offline on the truth, left out: "
                 f"{int(s['gaps'].closed.isna().sum())} of {len(s['gaps'])}).", "",
                 gap_table(s["gaps"]), "",
                 f"95 % bootstrap intervals of these medians ({GAP_REPS} resamples of the setups, "
                 f"seed {GAP_SEED}; the same draw for every cell and mode of a scenario): "
                 + "; ".join(f"{m} " + ", ".join(f"{k} [{lo:.0%}, {hi:.0%}]" for k, (lo, hi)
                                                 in intervals.items())
                             for m, intervals in s["gap_intervals"].items()) + ".", "",
                 "## Does replanning cost anything by itself? oracle (R rounds on the true maps) "
                 "vs the offline plan on the true maps", "",
                 "Per (cell, noise, budget): median over setups of oracle / offline_truth - 1.",
                 "", table, ""]
    if s["vs_uniform"] is not None:
        table, _ = s["vs_uniform"]
        pairs = uniform_pairs(sm)
        text += [f"## {BEST} vs uniform sampling, each at its better mode of offline and closed "
                 f"loop per comparison ({HOLM.replace('(method x comparison)', '(one family)')})",
                 "", table, "",
                 *([line, ""] if (line := power_line(pairs, _share(5, 6, len(pairs)),
                                                     "; each method's mode held as chosen above"))
                   else [])]
    families = {f"{m}: closed loop vs {old}": mode_pairs(sm, m, "closed_loop", old)
                for m in sorted(sm.method.unique()) for old in ("offline", "replan_prior")
                if old in set(sm["mode"])}
    if s["vs_uniform"] is not None:
        families[f"{BEST} vs uniform"] = uniform_pairs(sm)
    text += [direction_line(families), ""]
    text += ["## The belief (closed loop)", "",
             "Belief RMSE of the posterior map against the true map, relative to the prior "
             "map's maximum, mean over setups and sensors.", "", belief_summary(df), "",
             *([rises, ""] if (rises := belief_rise_lines(df)) else []),
             f"Round by round, {BEST}:", "", belief_table(belief_groups(df, BEST)), "",
             "Fitted hyperparameters after the last round (median over the closed-loop missions "
             "of every method together; the trend: the share of (element, sensor) pairs whose "
             "evidence chose it):", "",
             hyperparameter_table(df), "",
             "## Compute cost", "", cost_table(df), "",
             "## One mission", "", *figures(Path(args.sweep), out, not args.no_gif), ""]
    (out / "README.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
