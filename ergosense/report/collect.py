"""Gather the jobs of one or more sweeps into one table, tables and figures.

Works on partial sweeps: only finished jobs (``results.parquet`` present) are read; temporary files
of an interrupted write are never read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..experiment.io import atomic_write, read_npz, write_table
from ..experiment.setups import SCENARIOS
from ..maps import plot_maps
from .figures import plot_metric_vs_budget, plot_pareto, plot_plans
from .tables import paired_comparisons, render_all

ROW_KEY = ["dataset", "scenario", "method", "mode", "budget", "setup", "objective_index",
           "round"]
# a job's identity is its config hash; a cell found twice (the same config in two folders)
# keeps its newest copy
DEDUP_KEY = ["config_hash", "mode", "budget", "setup", "objective_index", "round"]
BASELINES = ("uniform", "heuristic", "lawnmower", "random")
# study factors: when one varies across the collected jobs, the tables label methods with it
FACTORS = ("prior_noise", "one_sensor_at_a_time", "normalisation", "beta", "combine_candidates",
           "rounds", "mode")


def job_dirs(sweep_dirs) -> list[Path]:
    """Folders holding a finished job (``results.parquet`` and ``job.json``), sorted, below
    ``sweep_dirs`` (one folder or several)."""
    if isinstance(sweep_dirs, (str, Path)):
        sweep_dirs = [sweep_dirs]
    found = set()
    for d in sweep_dirs:
        d = Path(d)
        if not d.exists():
            raise FileNotFoundError(f"sweep directory {d} does not exist")
        # a job folder has its job.json beside results.parquet; a collected table has none
        found.update(p.parent for p in d.rglob("results.parquet")
                     if (p.parent / "job.json").exists())
    return sorted(found)


def gather(sweep_dirs) -> pd.DataFrame:
    """All finished jobs' rows; a cell found twice keeps its newest copy."""
    dirs = job_dirs(sweep_dirs)
    if not dirs:
        raise FileNotFoundError(f"no finished job (results.parquet) under {list(sweep_dirs)}")
    frames = []
    for d in dirs:
        df = pd.read_parquet(d / "results.parquet")
        df["job_dir"] = str(d)
        df["_mtime"] = (d / "results.parquet").stat().st_mtime
        frames.append(df)
    df = pd.concat(frames, ignore_index=True).sort_values("_mtime")
    if "round" not in df:  # files written before missions existed: one offline round
        df["round"] = 0
    df["round"] = df["round"].fillna(0).astype(int)
    if "mode" not in df:  # files written before the closed-loop controls: offline plans
        df["mode"] = "offline"
    df["mode"] = df["mode"].fillna("offline")
    df = df.drop_duplicates(DEDUP_KEY, keep="last").drop(columns="_mtime")
    return df.sort_values(ROW_KEY).reset_index(drop=True)


def label_factors(df: pd.DataFrame) -> pd.DataFrame:
    """Append ``[factor=value]`` to method names for every study factor that varies."""
    varying = [f for f in FACTORS if f in df and df[f].nunique() > 1]
    if not varying:
        return df
    out = df.copy()
    suffix = out[varying].astype(str).apply(
        lambda r: " [" + ", ".join(f"{k}={v}" for k, v in r.items()) + "]", axis=1)
    out["method"] = out["method"] + suffix
    return out


def _split(label: str) -> tuple[str, str]:
    name, _, rest = label.partition(" [")
    return name, rest


def method_pairs(methods) -> list[tuple[str, str]]:
    """Every non-baseline method against each baseline with the same study-factor label."""
    pairs = []
    for a in methods:
        name, tag = _split(a)
        if name in BASELINES:
            continue
        pairs += [(a, b) for b in methods if _split(b)[0] in BASELINES and _split(b)[1] == tag]
    return pairs


def collect(sweep_dirs, out_dir, *, figures: bool = True) -> dict[str, Path]:
    """Write ``results.*``, ``tables.md``, ``tables.tex``, ``comparisons.csv`` and figures."""
    out = Path(out_dir)
    df = gather(sweep_dirs)
    written = {}
    pq, csv = write_table(df.drop(columns="job_dir"), out / "results")
    written.update(results_parquet=pq, results_csv=csv)
    # a mission reports every round; the tables and comparisons are of the whole mission
    final = df[df["final"].astype(bool)] if "final" in df else df
    labelled = label_factors(final)
    methods = sorted(labelled["method"].unique(), key=_method_order)
    md, tex = render_all(labelled, methods)
    written["tables_md"] = atomic_write(out / "tables.md", lambda p: p.write_text(md))
    written["tables_tex"] = atomic_write(out / "tables.tex", lambda p: p.write_text(tex))
    comp = paired_comparisons(labelled, method_pairs(methods))
    written["comparisons"] = atomic_write(out / "comparisons.csv",
                                          lambda p: comp.to_csv(p, index=False))
    if figures:  # of the whole mission too, each study factor a line of its own
        written.update(_figures(final, labelled, out, methods))
    return written


def _method_order(label: str):
    name, tag = _split(label)
    rank = BASELINES.index(name) if name in BASELINES else len(BASELINES)
    return (tag, rank, name)


def _figures(df: pd.DataFrame, labelled: pd.DataFrame, out: Path, methods) -> dict[str, Path]:
    """The figures of the final rows ``df``; ``labelled``: the same rows with factor-labelled
    method names (:func:`label_factors`) for the metric-vs-budget lines."""
    written = {}
    path = out / "metric_vs_budget.png"
    plot_metric_vs_budget(labelled, path)
    written["metric_vs_budget"] = path
    ranked = df[~df["method"].isin(BASELINES)].groupby("method")["metric"].mean()
    featured = ranked.idxmin() if len(ranked) else methods[-1]  # the best non-baseline method
    for dataset, sub in df.groupby("dataset"):
        plans = {}
        for scenario in SCENARIOS:
            jobs = sub[(sub["scenario"] == scenario) & (sub["method"] == featured)]["job_dir"]
            if len(jobs) and (Path(jobs.iloc[0]) / "plan.npz").exists():
                plans[scenario] = read_npz(Path(jobs.iloc[0]) / "plan.npz")
        if plans:
            budget = float(np.sort(sub["budget"].unique())[len(sub["budget"].unique()) // 2])
            path = out / f"trajectories_{dataset}_{featured}.png"
            plot_plans(plans, budget, 0, path)
            written[f"trajectories_{dataset}"] = path
            first = next(iter(plans.values()))
            path = out / f"maps_{dataset}.png"
            names = [str(n) for n in first["objective_names"]]
            plot_maps(first["maps"][0], names=names, domain=tuple(first["domain"]), path=path)
            written[f"maps_{dataset}"] = path
        moes_files = [Path(j) / "moes.npz" for j in sub["job_dir"].unique()
                      if (Path(j) / "moes.npz").exists()]
        if moes_files:
            moes = read_npz(moes_files[0])
            path = out / f"pareto_{dataset}.png"
            names = None
            if (moes_files[0].parent / "plan.npz").exists():
                plan = read_npz(moes_files[0].parent / "plan.npz", keys=["objective_names"])
                names = [str(n) for n in plan["objective_names"]]
            plot_pareto(moes, 0, names, path)
            written[f"pareto_{dataset}"] = path
    return written
