"""End-to-end: the ``ergosense`` Hydra app through its CLI (basic, joblib and submitit_local
launchers), skip-on-rerun, a single run, and ``ergosense-collect`` on the resulting sweep.

The sweeps are tiny and start together (one module fixture) so that their process start-ups
overlap; each test then checks one of them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from ergosense.cli.collect import main as collect_main

pytestmark = pytest.mark.slow

TINY = ["setups=2", "iterations=5", "problem.T=10", "problem.K=4", "dataset.grid=16",
        "team_sizes=[2,3]", "budget=[0.25,0.5]", "progress=false"]
ROWS = 2 * 2 * 3  # setups x budgets x objectives, every cell
DATASETS = ("synthetic", "terrain")
SCENARIOS = ("single", "homogeneous", "heterogeneous")
METHODS = ("uniform", "mosse_free")
TIMEOUT = 400


def _env() -> dict:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", HYDRA_FULL_ERROR="1",
               MPLBACKEND="Agg")
    return env


def quick_command(sweep: Path) -> list[str]:
    # a comma inside a hydra.* value must be quoted: unquoted, Hydra reads it as a sweep over
    # its own config and refuses ("Sweeping over Hydra's configuration is not supported")
    return [sys.executable, "-m", "ergosense", "experiment=quick", f"hydra.sweep.dir={sweep}",
            *TINY, "hydra.sweeper.params.method='uniform,mosse_free'"]


def two_job_command(sweep: Path, *launcher: str) -> list[str]:
    return [sys.executable, "-m", "ergosense", "-m", "method=uniform,mosse_free",
            "combine.strategy=equal", f"hydra.sweep.dir={sweep}", *TINY, *launcher]


class Run:
    def __init__(self, name: str, cmd: list[str], cwd: Path):
        self.name, self.cmd, self.cwd = name, cmd, cwd
        self.log = cwd / f"{name}.log"
        self._fh = open(self.log, "w")  # noqa: SIM115 - closed in wait()
        self.proc = subprocess.Popen(cmd, cwd=cwd, stdout=self._fh, stderr=subprocess.STDOUT,
                                     env=_env())
        self.returncode = None

    def wait(self) -> Run:
        try:
            self.returncode = self.proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise
        finally:
            self._fh.close()
        return self

    @property
    def output(self) -> str:
        return self.log.read_text()

    def check(self):
        assert self.returncode == 0, f"{self.name} failed:\n{self.output[-4000:]}"


def run_now(name: str, cmd: list[str], cwd: Path) -> Run:
    return Run(name, cmd, cwd).wait()


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    paths = {"quick": root / "quick", "joblib": root / "joblib", "submitit": root / "submitit",
             "run": root / "single_run" / "job"}
    runs = {
        "quick": Run("quick", quick_command(paths["quick"]), root),
        "joblib": Run("joblib", two_job_command(
            paths["joblib"], "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"), root),
        "submitit": Run("submitit", two_job_command(
            paths["submitit"], "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5"),
            root),
        "run": Run("run", [sys.executable, "-m", "ergosense", *TINY, "method=uniform",
                           "combine.strategy=equal", f"hydra.run.dir={paths['run']}"], root),
    }
    for r in runs.values():
        r.wait()
    return {"root": root, "paths": paths, "runs": runs}


def finished_dirs(sweep: Path) -> list[Path]:
    return sorted(p.parent for p in sweep.rglob("results.parquet"))


def test_quick_sweep_one_job_per_cell(cli):
    cli["runs"]["quick"].check()
    sweep = cli["paths"]["quick"]
    dirs = finished_dirs(sweep)
    assert len(dirs) == len(DATASETS) * len(SCENARIOS) * len(METHODS)
    assert (sweep / "multirun.yaml").exists()
    cells = set()
    for d in dirs:
        assert d.parent == sweep
        rows = pd.read_parquet(d / "results.parquet")
        assert len(rows) == ROWS
        (dataset,), (scenario,), (method,) = (rows[c].unique() for c in
                                              ("dataset", "scenario", "method"))
        cells.add((dataset, scenario, method))
        # the folder is named by the cell's overrides (and not by excluded keys)
        for key, value in (("dataset", dataset), ("scenario", scenario), ("method", method)):
            assert f"{key}={value}" in d.name.split(","), d.name
        assert "experiment=" not in d.name and "progress=" not in d.name
        assert rows["metric"].notna().all() and not rows["diverged"].any()
        sizes = sorted(rows["team_size"].unique())
        assert sizes == ([1] if scenario == "single" else [2, 3])
        assert (rows["T"] == 10).all() and (rows["iterations"] == 5).all()
        for name in ("plan.npz", "moes.npz", "job.json", "results.csv", ".hydra"):
            assert (d / name).exists(), (d, name)
    assert cells == {(a, b, c) for a in DATASETS for b in SCENARIOS for c in METHODS}
    # the shared cache of the sweep (MO-ES once per (dataset, scenario) cell)
    assert len(list((sweep / "cache").glob("moes-*.npz"))) == len(DATASETS) * len(SCENARIOS)


def test_quick_sweep_rerun_skips_every_cell(cli):
    cli["runs"]["quick"].check()
    sweep = cli["paths"]["quick"]
    dirs = finished_dirs(sweep)
    before = {d: ((d / "results.parquet").stat().st_mtime_ns,
                  (d / "results.parquet").read_bytes()) for d in dirs}
    rerun = run_now("quick_rerun", quick_command(sweep), cli["root"])
    rerun.check()
    out = rerun.output
    assert out.count("skipped") == len(dirs), out[-3000:]
    assert ": 12 rows in" not in out  # nothing recomputed
    after = {d: ((d / "results.parquet").stat().st_mtime_ns,
                 (d / "results.parquet").read_bytes()) for d in finished_dirs(sweep)}
    assert after == before


@pytest.mark.parametrize("launcher", ["joblib", "submitit"])
def test_two_job_sweep_with_launcher(cli, launcher):
    run = cli["runs"][launcher]
    run.check()
    dirs = finished_dirs(cli["paths"][launcher])
    assert len(dirs) == 2, run.output[-3000:]
    methods = set()
    for d in dirs:
        rows = pd.read_parquet(d / "results.parquet")
        assert len(rows) == ROWS and rows["metric"].notna().all()
        methods |= set(rows["method"])
        assert f"method={rows['method'].iloc[0]}" in d.name.split(",")
        assert "hydra" not in d.name  # launcher keys are excluded from the job folder name
    assert methods == set(METHODS)
    if launcher == "submitit":
        logs = list((cli["paths"]["submitit"] / ".submitit").rglob("*_log.out"))
        assert len(logs) == 2


def test_single_run(cli):
    cli["runs"]["run"].check()
    d = cli["paths"]["run"]
    rows = pd.read_parquet(d / "results.parquet")
    assert len(rows) == ROWS and set(rows["method"]) == {"uniform"}
    assert set(rows["scenario"]) == {"single"}
    assert (d / ".hydra" / "config.yaml").exists()
    assert (d.parent / "cache").is_dir()  # default cache: <run dir>/../cache


def test_collect_quick_sweep(cli, tmp_path, capsys):
    cli["runs"]["quick"].check()
    out = tmp_path / "collected"
    t0 = time.perf_counter()
    assert collect_main([str(cli["paths"]["quick"]), "--out", str(out)]) == 0
    assert time.perf_counter() - t0 < 120
    for name in ("tables.md", "tables.tex", "comparisons.csv", "results.parquet", "results.csv",
                 "metric_vs_budget.png"):
        assert (out / name).stat().st_size > 0, name
    for dataset in DATASETS:
        for name in (f"maps_{dataset}.png", f"pareto_{dataset}.png",
                     f"trajectories_{dataset}_mosse_free.png"):
            assert (out / name).stat().st_size > 0, name
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == len(DATASETS) * len(SCENARIOS) * len(METHODS) * ROWS
    md = (out / "tables.md").read_text()
    assert md.count("| method |") == len(DATASETS) * len(SCENARIOS)
    for dataset in DATASETS:
        for scenario in SCENARIOS:
            assert f"{scenario} / {dataset}" in md
    tex = (out / "tables.tex").read_text()
    assert tex.count(r"\begin{table}") == len(DATASETS) * len(SCENARIOS)
    assert r"\textbf" in tex and r"\pm" in tex
    comp = pd.read_csv(out / "comparisons.csv")
    assert set(zip(comp["method_a"], comp["method_b"], strict=True)) == {("mosse_free",
                                                                          "uniform")}
    assert len(comp) == len(DATASETS) * len(SCENARIOS) * 2 * 3  # cells x budgets x objectives
    assert comp["p_value"].between(0, 1).all()
    assert "tables_md" in capsys.readouterr().out
