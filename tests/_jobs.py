"""Shared helpers of the experiment-layer tests: tiny job configs and their constants."""

from __future__ import annotations

from pathlib import Path

from _config import resolved

TINY = ["setups=2", "iterations=5", "problem.T=10", "problem.K=4", "dataset.grid=16",
        "team_sizes=[2,3]", "budget=[0.25,0.5]", "progress=false"]
N_OBJ = 3
ROWS = 2 * 2 * N_OBJ  # setups x budgets x objectives
METRIC_COLS = ["metric", "n_samples", "total_samples", "budget_samples", "combined_metric",
               "max_excursion"]
FINAL_NAMES = {"plan.npz", "moes.npz", "job.json", "results.csv", "results.parquet"}
PNG = b"\x89PNG\r\n\x1a\n"


def job_cfg(*overrides: str) -> dict:
    return resolved([*TINY, *overrides])


def file_bytes(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}
