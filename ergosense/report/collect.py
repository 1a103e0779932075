"""Gather the jobs of one or more sweeps into one table, tables and figures.

Works on partial sweeps: only finished jobs (``results.parquet`` present) are read; temporary files
of an interrupted write are never read.
"""

from __future__ import annotations

import json
import warnings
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
# the columns every job's rows have (``round`` and ``mode`` default to an offline plan's)
REQUIRED_COLUMNS = tuple(c for c in dict.fromkeys(ROW_KEY + DEDUP_KEY)
                         if c not in ("round", "mode"))
# study factors: when one varies across the collected jobs, the tables label methods with it.
# ``seed`` is one: the setups of two seeds are different setups that share their indices, so
# pooling them would pair setup 0 of one seed with setup 0 of the other.
FACTORS = ("prior_noise", "one_sensor_at_a_time", "normalisation", "beta", "combine_candidates",
           "rounds", "mode", "seed")
# the values that tell two copies of a row apart
RESULT_COLUMNS = ("metric", "combined_metric")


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


def gather(sweep_dirs, factors=FACTORS) -> pd.DataFrame:
    """All finished jobs' rows; a cell found twice keeps its newest copy.

    A ``results.parquet`` that cannot be read is left out with a warning (the job runner treats
    it as unfinished; re-running the sweep redoes that job). Rows of different jobs (configs)
    for the same cell, budget, setup, objective, round and ``factors`` values must agree (the
    same computation in two jobs, e.g. the offline plan of missions that differ only in their
    rounds: one copy is kept); where they differ, a config key that no factor names varies,
    and a ``ValueError`` names it (collect those jobs apart, or name the key as a factor).
    """
    dirs = job_dirs(sweep_dirs)
    if not dirs:
        raise FileNotFoundError(f"no finished job (results.parquet) under {list(sweep_dirs)}")
    frames = []
    for d in dirs:
        try:
            df = pd.read_parquet(d / "results.parquet")
        except Exception as err:  # noqa: BLE001 - a damaged file: that job is not finished
            warnings.warn(f"left out {d / 'results.parquet'}: unreadable ({err}); re-run the "
                          "sweep to redo that job", stacklevel=2)
            continue
        missing = [c for c in REQUIRED_COLUMNS if c not in df]
        if missing:
            raise ValueError(f"{d / 'results.parquet'} is not an ergosense results table: it "
                             f"has no column {missing} (expected {list(REQUIRED_COLUMNS)})")
        df["job_dir"] = str(d)
        df["_mtime"] = (d / "results.parquet").stat().st_mtime
        frames.append(df)
    if not frames:
        raise FileNotFoundError(f"no readable results.parquet under {list(sweep_dirs)}")
    df = pd.concat(frames, ignore_index=True).sort_values("_mtime", kind="stable")
    unknown = [f for f in factors if f not in FACTORS and f not in df]  # asked for by name
    if unknown:
        columns = sorted(c for c in df.columns if c not in ("job_dir", "_mtime"))
        raise ValueError(f"factor {unknown[0]!r} is not a column of the rows; expected one of "
                         f"{columns}")
    if "round" not in df:  # files written before missions existed: one offline round
        df["round"] = 0
    df["round"] = df["round"].fillna(0).astype(int)
    if "mode" not in df:  # files written before the closed-loop controls: offline plans
        df["mode"] = "offline"
    df["mode"] = df["mode"].fillna("offline")
    df = df.drop_duplicates(DEDUP_KEY, keep="last").drop(columns="_mtime")
    df = _one_copy_per_row(df, factors)
    return df.sort_values(ROW_KEY).reset_index(drop=True)


def _one_copy_per_row(df: pd.DataFrame, factors) -> pd.DataFrame:
    """Drop the copies of a row that other jobs computed alike; raise where they disagree."""
    identity = ROW_KEY + [f for f in factors if f in df and f not in ROW_KEY]
    copies = df[df.duplicated(identity, keep=False)]
    if copies.empty:
        return df
    values = [c for c in RESULT_COLUMNS if c in df]
    groups = copies.groupby(identity, dropna=False)
    differ = (groups[values].nunique(dropna=False) > 1).any(axis=1).to_numpy()
    if differ.any():
        first = copies[groups.ngroup().to_numpy() == np.flatnonzero(differ)[0]]
        key = first.iloc[0][identity].to_dict()
        jobs = list(first["job_dir"].unique())[:2]
        raise ValueError(
            f"jobs {' and '.join(jobs)} give different results for the same row {key} "
            f"({int(differ.sum())} such rows); their configs differ in "
            f"{_config_difference(jobs)}, which no study factor names: collect them apart, or "
            "name that key as a factor (ergosense-collect --factor KEY, a column of the rows)")
    return df.drop_duplicates(identity, keep="last")


def _config_difference(jobs) -> list[str]:
    """The config keys (dotted) whose values differ between two jobs' ``job.json``."""
    if len(jobs) < 2:
        return ["(one job)"]
    configs = []
    for job in jobs:
        try:
            configs.append(_flat(json.loads((Path(job) / "job.json").read_text())["config"]))
        except (OSError, ValueError, KeyError, TypeError):
            return ["(unknown: a job.json without its config)"]
    a, b = configs
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def _flat(cfg, prefix: str = "") -> dict:
    if not isinstance(cfg, dict):
        return {prefix[:-1]: cfg}
    out = {}
    for k, v in cfg.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def label_factors(df: pd.DataFrame, factors=FACTORS) -> pd.DataFrame:
    """Append ``[factor=value]`` to method names for every study factor that varies."""
    varying = [f for f in factors if f in df and df[f].nunique() > 1]
    if not varying:
        return df
    out = df.copy()
    text = out[varying].astype(str).fillna("nan")  # missing values read nan, as str() does
    suffix = f" [{varying[0]}=" + text[varying[0]]
    for k in varying[1:]:
        suffix = suffix + f", {k}=" + text[k]
    out["method"] = out["method"] + suffix + "]"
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


def collect(sweep_dirs, out_dir, *, figures: bool = True, factors=()) -> dict[str, Path]:
    """Write ``results.*``, ``tables.md``, ``tables.tex``, ``comparisons.csv`` and figures.

    ``factors``: columns of the rows to treat as study factors beside :data:`FACTORS` (a name
    that is not a column is a ``ValueError``)."""
    out = Path(out_dir)
    factors = FACTORS + tuple(f for f in factors if f not in FACTORS)
    df = gather(sweep_dirs, factors)
    written = {}
    pq, csv = write_table(df.drop(columns="job_dir"), out / "results")
    written.update(results_parquet=pq, results_csv=csv)
    # a mission reports every round; the tables and comparisons are of the whole mission
    final = df[df["final"].astype(bool)] if "final" in df else df
    labelled = label_factors(final, factors)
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
        # the middle budget, drawn from a job that planned it (a sweep may run one job per budget)
        budget = float(np.sort(sub["budget"].unique())[len(sub["budget"].unique()) // 2])
        for scenario in SCENARIOS:
            jobs = sub[(sub["scenario"] == scenario) & (sub["method"] == featured)
                       & np.isclose(sub["budget"], budget)]["job_dir"]
            if len(jobs) and (Path(jobs.iloc[0]) / "plan.npz").exists():
                plans[scenario] = read_npz(Path(jobs.iloc[0]) / "plan.npz")
        if plans:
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
