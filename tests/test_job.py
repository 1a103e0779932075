"""One job: its files, recomputing every metric from plan.npz, skip and resume, crash
safety (kills mid-write). Every job here is tiny (2 setups, 5 steps, T=10, K=4, 16x16 maps)."""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import shutil
import signal
import time
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _jobs import FINAL_NAMES, METRIC_COLS, N_OBJ, ROWS, file_bytes, job_cfg

import ergosense
from ergosense import score_trajectory
from ergosense.experiment import io, job
from ergosense.experiment.job import finished, job_hash, run_job

# =========================================================================== jobs


def test_job_files(jobs):
    for method in ("mosse_free", "uniform"):
        names = {p.name for p in jobs[method]["dir"].iterdir()}
        assert names == FINAL_NAMES, names  # no temp file left behind either
        moes = io.read_npz(jobs[method]["dir"] / "moes.npz")
        assert {"chosen", "candidates", "costs", "pareto", "closeness", "chosen_index"} <= set(moes)
        assert moes["chosen"].shape == (2, N_OBJ)
        np.testing.assert_allclose(moes["chosen"].sum(-1), 1.0, rtol=1e-6)


def test_job_json(jobs):
    for method in ("mosse_free", "uniform"):
        meta = json.loads((jobs[method]["dir"] / "job.json").read_text())
        assert meta["config"] == jobs[method]["cfg"]
        assert meta["config_hash"] == job_hash(jobs[method]["cfg"])
        assert set(jobs[method]["rows"]["config_hash"]) == {meta["config_hash"]}
        assert meta["code_version"].startswith(ergosense.__version__)


def test_job_columns_and_rows(jobs):
    expected = {"dataset", "scenario", "team_size", "method", "budget", "setup", "objective",
                "objective_index", "metric", "n_samples", "total_samples", "budget_samples",
                "combined_metric", "max_excursion", "final_loss", "diverged", "combine_weights",
                "K", "T", "dt", "u_max", "dynamics", "iterations", "seed", "code_version",
                "config_hash",
                "wall_time_s", "torch_version", "host", "dtype", "device"}
    for method in ("mosse_free", "uniform"):
        rows = jobs[method]["rows"]
        assert expected <= set(rows.columns), expected - set(rows.columns)
        assert len(rows) == ROWS
        assert set(rows["method"]) == {method}
        assert set(rows["dataset"]) == {"synthetic"} and set(rows["scenario"]) == {"heterogeneous"}
        assert sorted(rows["budget"].unique()) == [0.25, 0.5]
        assert sorted(rows["setup"].unique()) == [0, 1]
        assert sorted(rows["objective_index"].unique()) == [0, 1, 2]
        assert rows.groupby(["setup", "budget", "objective_index"]).size().eq(1).all()
        assert (rows["K"] == 4).all() and (rows["T"] == 10).all() and (rows["seed"] == 0).all()
        assert (rows["iterations"] == 5).all()
        assert rows.set_index("setup")["team_size"].groupby(level=0).first().to_dict() == {0: 2,
                                                                                         1: 3}
        for col in ("metric", "combined_metric", "max_excursion", "wall_time_s"):
            assert rows[col].notna().all() and np.isfinite(rows[col]).all(), col
        assert (rows["metric"] > 0).all()
        assert not rows["diverged"].any()
        csv = pd.read_csv(jobs[method]["dir"] / "results.csv")
        assert len(csv) == ROWS and list(csv.columns) == list(rows.columns)
        np.testing.assert_allclose(csv["metric"], rows["metric"], rtol=1e-12)


def test_job_sample_counts(jobs):
    T = 10
    for method in ("mosse_free", "uniform"):
        rows = jobs[method]["rows"]
        for (_, b), g in rows.groupby(["setup", "budget"]):
            n = max(1, round(b * int(g["team_size"].iloc[0]) * T))
            assert int(g["n_samples"].sum()) == n
            assert (g["total_samples"] == n).all() and (g["budget_samples"] == n).all()
            assert (g["n_samples"] >= 0).all()


def test_plan_samples_only_on_carried_sensors_of_real_agents(jobs):
    for method in ("mosse_free", "uniform"):
        plan = jobs[method]["plan"]
        E = len(plan["element_setup"])
        assert E == 4 and plan["positions"].shape[:1] == (E,)
        assert plan["samples"].shape[:3] == plan["positions"].shape[:3]
        for e in range(E):
            s = plan["element_setup"][e]
            carried = plan["sensor_mask"][s] & plan["agent_mask"][s][:, None]  # (M, N)
            taken = plan["samples"][e].astype(bool).any(axis=1)  # (M, N)
            assert not (taken & ~carried).any()
        if jobs[method]["cfg"]["problem"].get("one_sensor_at_a_time", True):
            assert plan["samples"].sum(axis=-1).max() <= 1  # one sensor per agent and step


def _recompute(plan: dict, element: int) -> tuple[list[float], float, float]:
    """Per-objective and combined metrics and max excursion of one element, from plan arrays."""
    s = int(plan["element_setup"][element])
    agents = plan["agent_mask"][s].astype(bool)
    pos = plan["positions"][element][agents].astype(np.float64)  # (M_s, T, 2)
    smp = plan["samples"][element][agents].astype(np.float64)  # (M_s, T, N)
    pts = pos.reshape(-1, 2)
    domain = tuple(float(x) for x in plan["domain"])
    K = int(plan["K"])
    maps = plan["maps"][s].astype(np.float64)
    metrics = [score_trajectory(pts, maps[i], domain=domain, K=K,
                                weights=smp[..., i].reshape(-1)) for i in range(maps.shape[0])]
    density = maps / maps.sum(axis=(-2, -1), keepdims=True)
    combined_map = np.tensordot(np.asarray(plan["combine_weights"][s], np.float64), density, 1)
    combined = score_trajectory(pts, combined_map, domain=domain, K=K)
    lengths = np.asarray(domain)
    out = np.linalg.norm(np.maximum(-pos, 0) + np.maximum(pos - lengths, 0), axis=-1)
    return metrics, combined, float(out.max())


def assert_rows_recompute(rows: pd.DataFrame, plan: dict) -> pd.DataFrame:
    """Every row's metric and combined metric equal their recomputation from ``plan``'s arrays
    (against its saved TRUE maps); returns the rows indexed by (setup, budget, objective)."""
    rows = rows.set_index(["setup", "budget", "objective_index"]).sort_index()
    for e in range(len(plan["element_setup"])):
        setup = int(plan["setup_ids"][plan["element_setup"][e]])
        budget = round(float(plan["element_budget"][e]), 6)
        metrics, combined, _ = _recompute(plan, e)
        for i, value in enumerate(metrics):
            np.testing.assert_allclose(rows.loc[(setup, budget, i), "metric"], value, rtol=1e-6)
            np.testing.assert_allclose(rows.loc[(setup, budget, i), "combined_metric"], combined,
                                       rtol=1e-6)
    return rows


@pytest.mark.parametrize("method", ["mosse_free", "uniform"])
def test_every_metric_recomputes_from_plan_npz(jobs, method):
    plan = io.read_npz(jobs[method]["dir"] / "plan.npz")
    rows = jobs[method]["rows"].set_index(["setup", "budget", "objective_index"]).sort_index()
    checked = 0
    for e in range(len(plan["element_setup"])):
        setup = int(plan["setup_ids"][plan["element_setup"][e]])
        budget = round(float(plan["element_budget"][e]), 6)
        metrics, combined, excursion = _recompute(plan, e)
        for i, value in enumerate(metrics):
            row = rows.loc[(setup, budget, i)]
            np.testing.assert_allclose(row["metric"], value, rtol=1e-6)
            np.testing.assert_allclose(row["combined_metric"], combined, rtol=1e-6)
            np.testing.assert_allclose(row["max_excursion"], excursion, rtol=1e-6, atol=1e-9)
            checked += 1
    assert checked == ROWS


def test_inaccurate_prior_metrics_recompute_from_true_maps(tmp_path):
    """With a perturbed prior the plan is scored against the true maps saved in plan.npz."""
    base = job_cfg()
    if "prior" not in base:
        pytest.skip("no prior config")
    overrides = ["scenario=heterogeneous", "method=mosse_free", "prior.noise=0.5"]
    if "one_sensor_at_a_time" in base["problem"]:
        overrides.append("problem.one_sensor_at_a_time=false")
    cfg = job_cfg(*overrides)
    d = tmp_path / "job"
    assert run_job(cfg, d, cache_dir=tmp_path / "cache") == "done"
    plan = io.read_npz(d / "plan.npz")
    assert "prior_maps" in plan and not np.allclose(plan["prior_maps"], plan["maps"])
    rows = pd.read_parquet(d / "results.parquet")
    assert len(rows) == ROWS and (rows["prior_noise"] == 0.5).all()
    rows = assert_rows_recompute(rows, plan)
    for (_, b), g in rows.groupby(level=["setup", "budget"]):
        assert int(g["n_samples"].sum()) == round(b * int(g["team_size"].iloc[0]) * 10)


def test_same_setups_for_every_method_in_saved_plans(jobs):
    a, b = jobs["mosse_free"]["plan"], jobs["uniform"]["plan"]
    for key in ("maps", "setup_ids", "team_sizes", "starts", "sensor_mask", "agent_mask",
                "combine_weights", "element_setup", "element_budget"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # every trajectory starts at its setup's start
    for plan in (a, b):
        starts = plan["starts"][plan["element_setup"]]
        mask = plan["agent_mask"][plan["element_setup"]]
        np.testing.assert_allclose(plan["positions"][:, :, 0][mask], starts[mask], atol=1e-5)


def test_same_config_twice_gives_identical_metrics(jobs, tmp_path):
    cfg = jobs["mosse_free"]["cfg"]
    assert run_job(cfg, tmp_path / "again", cache_dir=tmp_path / "fresh_cache") == "done"
    again = pd.read_parquet(tmp_path / "again" / "results.parquet")
    first = jobs["mosse_free"]["rows"]
    key = ["setup", "budget", "objective_index"]
    pd.testing.assert_frame_equal(first.sort_values(key)[key + METRIC_COLS].reset_index(drop=True),
                                  again.sort_values(key)[key + METRIC_COLS].reset_index(drop=True))
    np.testing.assert_array_equal(io.read_npz(tmp_path / "again" / "plan.npz")["samples"],
                                  jobs["mosse_free"]["plan"]["samples"])


def test_second_run_in_same_dir_is_skipped_and_touches_nothing(jobs, tmp_path):
    d = tmp_path / "job"
    shutil.copytree(jobs["mosse_free"]["dir"], d)
    before = file_bytes(d)
    mtimes = {p.name: p.stat().st_mtime_ns for p in d.iterdir()}
    cfg = jobs["mosse_free"]["cfg"]
    assert finished(d, job_hash(cfg))
    assert run_job(cfg, d, cache_dir=jobs["cache"]) == "skipped"
    # keys that do not change results do not make a job unfinished
    cosmetic = {**cfg, "name": "renamed", "progress": True, "threads": 2}
    assert run_job(cosmetic, d, cache_dir=jobs["cache"]) == "skipped"
    assert file_bytes(d) == before
    assert {p.name: p.stat().st_mtime_ns for p in d.iterdir()} == mtimes


def test_changed_config_in_same_dir_is_not_skipped(jobs, tmp_path):
    d = tmp_path / "job"
    shutil.copytree(jobs["uniform"]["dir"], d)
    cfg = {**jobs["uniform"]["cfg"], "budget": [0.25]}
    assert not finished(d, job_hash(cfg))
    assert run_job(cfg, d, cache_dir=jobs["cache"]) == "done"
    rows = pd.read_parquet(d / "results.parquet")
    assert len(rows) == ROWS // 2 and set(rows["budget"]) == {0.25}
    assert set(rows["config_hash"]) == {job_hash(cfg)} != {job_hash(jobs["uniform"]["cfg"])}
    meta = json.loads((d / "job.json").read_text())
    assert meta["config"]["budget"] == [0.25]
    # the budget-0.25 rows equal the original job's (same setups, same shared trajectory)
    old = jobs["uniform"]["rows"]
    old = old[old["budget"] == 0.25].sort_values(["setup", "objective_index"])
    new = rows.sort_values(["setup", "objective_index"])
    np.testing.assert_allclose(new["metric"].to_numpy(), old["metric"].to_numpy(), rtol=1e-6)


def _rows_of(cfg: dict, d: Path) -> pd.DataFrame:
    assert run_job(cfg, d, cache_dir=d / "cache") == "done"
    key = ["setup", "budget", "objective_index"]
    return pd.read_parquet(d / "results.parquet").sort_values(key).reset_index(drop=True)


@pytest.mark.parametrize("method", ["uniform", "heuristic", "mosse_free"])
def test_bucketed_by_team_size_matches_unbucketed(tmp_path, method):
    """Per-team-size batches give the numbers of one padded batch (several budgets, sizes 2, 3).

    Regression: uniform/heuristic once crashed here with IndexError (per-setup record terms
    indexed by element)."""
    cfg = job_cfg("scenario=heterogeneous", f"method={method}", "combine.strategy=equal",
                  "solver.pack_points=0")  # one batch per team size, even tiny ones
    assert cfg["solver"]["grouped"] is True  # the default
    from ergosense.core.solver import Solver

    agents = []  # padded team size of every batch the optimiser runs
    original = Solver.init

    def spy(self, params, lr):
        agents.append(params["v"].shape[1])
        return original(self, params, lr)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Solver, "init", spy)
        bucketed = _rows_of(cfg, tmp_path / "bucketed")
        split_sizes, agents[:] = sorted(set(agents)), []
        plain = _rows_of(job_cfg("scenario=heterogeneous", f"method={method}",
                                 "combine.strategy=equal", "solver.grouped=false"),
                         tmp_path / "plain")
    assert split_sizes == [2, 3] and set(agents) == {3}  # the switch really pads to M = 3
    assert len(bucketed) == ROWS and sorted(bucketed["team_size"].unique()) == [2, 3]
    pd.testing.assert_frame_equal(bucketed[METRIC_COLS], plain[METRIC_COLS])


def test_unreadable_results_file_means_not_finished(jobs, tmp_path):
    d = tmp_path / "job"
    shutil.copytree(jobs["uniform"]["dir"], d)
    (d / "results.parquet").write_bytes(b"PAR1 not really")
    assert not finished(d, job_hash(jobs["uniform"]["cfg"]))


def test_a_rerun_removes_the_temporary_files_a_killed_write_left(jobs, tmp_path):
    d = tmp_path / "job"
    shutil.copytree(jobs["uniform"]["dir"], d)
    (d / "results.parquet").unlink()  # the kill came before the job finished
    left = [d / ".plan.npz.k1l2.tmp", d / ".results.parquet.x9.tmp"]
    for p in left:
        p.write_bytes(b"half a file")
    assert run_job(jobs["uniform"]["cfg"], d, cache_dir=jobs["cache"]) == "done"
    assert not any(p.exists() for p in left) and not list(d.glob(".*.tmp"))


def _damage_the_deflate_stream(path: Path):
    """Rewrite the ``.npz`` at ``path`` deflated, then overwrite 8 of its bytes where that makes
    reading it raise ``zlib.error`` (a zip whose directory is intact, its data not)."""
    arrays = io.read_npz(path)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    data = path.read_bytes()
    for offset in range(64, len(data) - 64, 5):
        path.write_bytes(data[:offset] + b"\xff" * 8 + data[offset + 8:])
        try:
            io.read_npz(path)
        except zlib.error:
            return
        except Exception:  # noqa: BLE001 - another damage: try the next offset
            continue
    raise AssertionError(f"no offset of {path} gives a zlib error")


def test_equal_combination_writes_no_moes(tmp_path):
    cfg = job_cfg("method=uniform", "combine.strategy=equal")
    assert run_job(cfg, tmp_path / "job", cache_dir=tmp_path / "cache") == "done"
    names = {p.name for p in (tmp_path / "job").iterdir()}
    assert names == FINAL_NAMES - {"moes.npz"}
    rows = pd.read_parquet(tmp_path / "job" / "results.parquet")
    assert set(rows["combine_weights"]) == {"0.3333,0.3333,0.3333"}
    assert set(rows["combine_strategy"]) == {"equal"}


def test_a_cache_entry_of_other_code_is_never_served(tmp_path, monkeypatch):
    from ergosense.core import artifacts
    from ergosense.experiment.cache import cached

    calls = []

    def compute():
        calls.append(1)
        return {"x": np.arange(3) + len(calls)}

    key = {"a": 1}
    first = cached(tmp_path, "entry", key, compute)
    assert cached(tmp_path, "entry", key, compute)["x"].tolist() == first["x"].tolist()
    assert len(calls) == 1  # the same code: served
    monkeypatch.setattr(artifacts, "source_hash", lambda: "another engine")
    other = cached(tmp_path, "entry", key, compute)
    assert len(calls) == 2 and other["x"].tolist() != first["x"].tolist()


@pytest.mark.parametrize("damage", ["empty", "truncated", "deflate"])
def test_damaged_cache_entry_is_recomputed(jobs, tmp_path, damage):
    cache = tmp_path / "cache"
    shutil.copytree(jobs["cache"], cache)
    entries = sorted(cache.glob("*.npz"))
    assert entries
    for p in entries:
        data = p.read_bytes()
        if damage == "deflate":
            _damage_the_deflate_stream(p)
        else:
            p.write_bytes(b"" if damage == "empty" else data[: len(data) // 2])
    cfg = jobs["uniform"]["cfg"]
    assert run_job(cfg, tmp_path / "job", cache_dir=cache) == "done"
    rows = pd.read_parquet(tmp_path / "job" / "results.parquet")
    np.testing.assert_allclose(rows["metric"], jobs["uniform"]["rows"]["metric"], rtol=1e-6)


def test_interrupted_rerun_with_changed_config_leaves_consistent_dir(jobs, tmp_path,
                                                                     monkeypatch):
    d = tmp_path / "job"
    shutil.copytree(jobs["uniform"]["dir"], d)
    old_cfg = jobs["uniform"]["cfg"]
    new_cfg = {**old_cfg, "seed": 1}

    def crash(*_args, **_kwargs):
        raise KeyboardInterrupt  # stands in for a kill between the plan and the results writes

    monkeypatch.setattr(job, "write_table", crash)
    with pytest.raises(KeyboardInterrupt):
        run_job(new_cfg, d, cache_dir=tmp_path / "cache")
    monkeypatch.undo()
    meta = json.loads((d / "job.json").read_text())
    if finished(d, job_hash(old_cfg)):
        # the directory still claims the old config finished: its other files must be the old
        assert meta["config_hash"] == job_hash(old_cfg)
        np.testing.assert_array_equal(io.read_npz(d / "plan.npz")["maps"],
                                      jobs["uniform"]["plan"]["maps"])


# =========================================================================== kills


def _child(cfg: dict, out: str):
    os.environ["OMP_NUM_THREADS"] = "1"
    run_job(cfg, Path(out), cache_dir=Path(out) / "cache")


def _check_dir_after_kill(d: Path, digest: str):
    """Every final-named file is whole; a results.parquet is complete and of this config."""
    for p in d.rglob("*"):
        if not p.is_file() or p.name.startswith(".") or p.suffix == ".lock":
            continue  # temp files of an interrupted write (ignored by readers), cache locks
        if p.suffix == ".npz":
            assert io.read_npz(p), p
        elif p.name == "job.json":
            assert json.loads(p.read_text())["config_hash"] == digest
        elif p.name == "results.csv":
            assert len(pd.read_csv(p)) == ROWS
        elif p.name == "results.parquet":
            rows = pd.read_parquet(p)
            assert len(rows) == ROWS and set(rows["config_hash"]) == {digest}
            assert rows["metric"].notna().all()
            assert (d / "plan.npz").exists() and (d / "job.json").exists()
        else:
            raise AssertionError(f"unexpected file {p}")


def _wait_for_first_write(proc, d: Path, timeout: float = 60.0) -> bool:
    """Poll until the job's folder holds something besides its cache (its first write began)."""
    deadline = time.monotonic() + timeout
    while proc.is_alive() and time.monotonic() < deadline:
        try:
            if any(p.name != "cache" for p in d.iterdir()):
                return True
        except FileNotFoundError:
            pass
        time.sleep(0.0005)
    return False


@pytest.mark.slow
def test_killed_job_leaves_no_corrupt_file(tmp_path):
    # equal weights (no MO-ES) keep every attempt short
    cfg = job_cfg("scenario=heterogeneous", "method=mosse_free", "combine.strategy=equal")
    digest = job_hash(cfg)
    # a first run here is the reference and warms this process up: the forked children
    # inherit its imports and initialised state, so every attempt is short
    assert run_job(cfg, tmp_path / "reference", cache_dir=tmp_path / "reference" / "cache")
    reference = pd.read_parquet(tmp_path / "reference" / "results.parquet")
    ctx = multiprocessing.get_context("fork")
    # calibrate: how long one job takes in a child and how long its writing phase lasts
    t0 = time.perf_counter()
    calib = ctx.Process(target=_child, args=(cfg, str(tmp_path / "calib")))
    calib.start()
    _wait_for_first_write(calib, tmp_path / "calib")
    t1 = time.perf_counter()
    calib.join(timeout=120)
    duration, writing = time.perf_counter() - t0, time.perf_counter() - t1
    assert calib.exitcode == 0
    rng = random.Random(1234)
    dirs, mid_write = [], 0
    for k in range(10):
        d = tmp_path / f"kill{k}"
        dirs.append(d)
        proc = ctx.Process(target=_child, args=(cfg, str(d)))
        proc.start()
        if k < 3:  # anywhere in the job
            time.sleep(duration * rng.uniform(0.05, 0.95))
        else:  # in the writing phase
            _wait_for_first_write(proc, d)
            time.sleep(writing * rng.uniform(0.0, 0.9))
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(timeout=30)
        assert proc.exitcode in (0, -signal.SIGKILL)
        if d.exists():
            _check_dir_after_kill(d, digest)
            written = {p.name for p in d.iterdir()} - {"cache"}
            mid_write += proc.exitcode == -signal.SIGKILL and bool(written)
    assert mid_write >= 1, "no kill landed in a job's writing phase"
    for d in dirs:
        assert run_job(cfg, d, cache_dir=d / "cache") in ("done", "skipped")
        _check_dir_after_kill(d, digest)
        names = {p.name for p in d.iterdir() if not p.name.startswith(".")} - {"cache"}
        assert names == FINAL_NAMES - {"moes.npz"}
        rows = pd.read_parquet(d / "results.parquet")
        np.testing.assert_array_equal(rows["metric"], reference["metric"])




def test_methods_with_the_same_joint_problem_share_one_solve(tmp_path):
    """mosse_equal and mosse_systematic solve the same joint problem (equal per-sensor targets,
    all iterations): the second reuses the first's cached solve and its rows equal a solve from
    scratch."""
    cache = tmp_path / "cache"
    for method in ("mosse_equal", "mosse_systematic"):
        cfg = job_cfg("scenario=heterogeneous", f"method={method}", "combine.strategy=equal")
        assert run_job(cfg, tmp_path / method, cache_dir=cache) == "done"
    assert len(list(cache.glob("joint-*.npz"))) == 1
    fresh = job_cfg("scenario=heterogeneous", "method=mosse_systematic", "combine.strategy=equal")
    assert run_job(fresh, tmp_path / "fresh", cache_dir=None) == "done"
    a = pd.read_parquet(tmp_path / "mosse_systematic" / "results.parquet")
    b = pd.read_parquet(tmp_path / "fresh" / "results.parquet")
    pd.testing.assert_frame_equal(a[METRIC_COLS], b[METRIC_COLS])
    cfg = job_cfg("scenario=heterogeneous", "method=mosse_systematic_polish",
                  "combine.strategy=equal")
    assert run_job(cfg, tmp_path / "polish", cache_dir=cache) == "done"
    assert len(list(cache.glob("joint-*.npz"))) == 2  # fewer joint steps: its own solve


def test_source_version_names_the_commit_and_what_it_does_not_hold(tmp_path):
    """``.dirty`` for a modified tracked file anywhere in the tree but the top-level
    ``results/`` outputs, or an untracked file in the package folder (a new module the commit
    would not reproduce); untracked or ignored files elsewhere do not count; outside a git tree
    the version alone."""
    import shutil
    import subprocess

    from ergosense.experiment.job import source_version

    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    repo, pkg = tmp_path / "repo", tmp_path / "repo" / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (repo / ".gitignore").write_text("outputs/\n")
    (repo / "results").mkdir()
    (repo / "results" / "t.md").write_text("| a |\n")  # committed outputs
    (repo / "results" / "odd name.md").write_text("| a |\n")

    def git(*args):
        return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
                              cwd=repo, capture_output=True, text=True, check=True).stdout.strip()

    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "one")
    commit = git("rev-parse", "--short", "HEAD")
    assert source_version(pkg, "1.0") == f"1.0+{commit}"
    (repo / "notes.txt").write_text("untracked, outside the package\n")
    (repo / "outputs").mkdir()
    (repo / "outputs" / "r.csv").write_text("ignored\n")
    assert source_version(pkg, "1.0") == f"1.0+{commit}"
    (pkg / "b.py").write_text("y = 2\n")  # a new module, not committed
    assert source_version(pkg, "1.0") == f"1.0+{commit}.dirty"
    (pkg / "b.py").unlink()
    (repo / "results" / "t.md").write_text("| b |\n")  # a collected output rewritten
    (repo / "results" / "odd name.md").write_text("| b |\n")  # (quoted by git status)
    assert source_version(pkg, "1.0") == f"1.0+{commit}"
    (pkg / "results.py").write_text("x = 2\n")  # not the top-level results/ folder
    git("add", "pkg/results.py")
    git("commit", "-q", "-m", "two")
    commit = git("rev-parse", "--short", "HEAD")
    (pkg / "results.py").write_text("x = 3\n")
    assert source_version(pkg, "1.0") == f"1.0+{commit}.dirty"
    git("checkout", "-q", "--", "pkg/results.py")
    (repo / ".gitignore").write_text("outputs/\nmore/\n")  # a tracked file changed
    assert source_version(pkg, "1.0") == f"1.0+{commit}.dirty"
    outside = tmp_path / "plain"
    outside.mkdir()
    assert source_version(outside, "1.0") == "1.0"
