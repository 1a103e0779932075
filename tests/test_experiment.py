"""Experiment layer: setups, jobs (files, recomputation, skip/resume), atomic writes, collection,
tables and figures. Every job here is tiny (2 setups, 5 steps, T=10, K=4, 16x16 maps)."""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import random
import re
import shutil
import signal
import stat
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from scipy import stats

from ergosense import score_trajectory
from ergosense.collect import main as collect_main
from ergosense.experiment import io, job, schema, setups
from ergosense.experiment.job import finished, job_hash, run_job
from ergosense.maps import TERRAIN_OBJECTIVES
from ergosense.report import collect as report_collect
from ergosense.report import figures, tables

CONF = (Path(__file__).resolve().parents[1] / "conf").resolve()
TINY = ["setups=2", "iterations=5", "problem.T=10", "problem.K=4", "dataset.grid=16",
        "team_sizes=[2,3]", "budget=[0.25,0.5]", "progress=false"]
N_OBJ = 3
ROWS = 2 * 2 * N_OBJ  # setups x budgets x objectives
METRIC_COLS = ["metric", "n_samples", "total_samples", "budget_samples", "combined_metric",
               "max_excursion"]
FINAL_NAMES = {"plan.npz", "moes.npz", "job.json", "results.csv", "results.parquet"}
PNG = b"\x89PNG\r\n\x1a\n"

schema.register()


def job_cfg(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[*TINY, *overrides])
    return OmegaConf.to_container(cfg, resolve=True)


@functools.cache
def unbucketed() -> tuple[str, ...]:
    """The override that turns off per-team-size batching (when the switch exists)."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        solver = compose("config", overrides=list(TINY)).solver
    return ("solver.bucket_by_team_size=false",) if "bucket_by_team_size" in solver else ()


def file_bytes(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Two finished jobs of one (synthetic, heterogeneous) cell sharing a cache."""
    root = tmp_path_factory.mktemp("jobs")
    out = {}
    for method in ("mosse_free", "uniform"):
        cfg = job_cfg("scenario=heterogeneous", f"method={method}")
        d = root / "sweep" / f"method={method}"
        assert run_job(cfg, d, cache_dir=root / "cache") == "done"
        out[method] = {"cfg": cfg, "dir": d, "rows": pd.read_parquet(d / "results.parquet"),
                       "plan": io.read_npz(d / "plan.npz")}
    out["cache"] = root / "cache"
    return out


# =========================================================================== setups


@pytest.mark.parametrize("n_sensors", [1, 2, 3, 5])
def test_team_for_single_and_homogeneous(n_sensors):
    single = setups.team_for("single", 1, n_sensors, seed=0, setup=0)
    assert single.shape == (1, n_sensors) and single.dtype == bool and single.all()
    homo = setups.team_for("homogeneous", 4, n_sensors, seed=0, setup=3)
    assert homo.shape == (4, n_sensors) and homo.all()


def test_team_for_single_rejects_a_team():
    with pytest.raises(ValueError, match="single"):
        setups.team_for("single", 3, 3, seed=0, setup=0)


def test_team_for_heterogeneous_covers_every_sensor_and_agent():
    seen = set()
    for n_sensors in (1, 2, 3, 4):
        for size in (1, 2, 3, 5, 10):
            for setup in range(15):
                team = setups.team_for("heterogeneous", size, n_sensors, seed=7, setup=setup)
                assert team.shape == (size, n_sensors) and team.dtype == bool
                assert team.any(axis=1).all(), "an agent carries no sensor"
                assert team.any(axis=0).all(), "a sensor is carried by no agent"
                again = setups.team_for("heterogeneous", size, n_sensors, seed=7, setup=setup)
                np.testing.assert_array_equal(team, again)
                if n_sensors == 3 and size == 3:
                    seen.add(team.tobytes())
    assert len(seen) > 5, "heterogeneous teams should vary with the setup id"
    # the seed matters too
    a = [setups.team_for("heterogeneous", 5, 3, seed=0, setup=s).tobytes() for s in range(10)]
    b = [setups.team_for("heterogeneous", 5, 3, seed=1, setup=s).tobytes() for s in range(10)]
    assert a != b


def test_team_for_heterogeneous_is_not_always_homogeneous():
    teams = [setups.team_for("heterogeneous", 4, 3, seed=0, setup=s) for s in range(20)]
    assert any(not t.all() for t in teams)


@pytest.mark.parametrize("bad", ["nope", "Single", ""])
def test_team_for_bad_scenario_names_the_value(bad):
    with pytest.raises(ValueError, match=re.escape(repr(bad))):
        setups.team_for(bad, 2, 3, seed=0, setup=0)


def test_setup_plan_cycles_over_sizes():
    ids, sizes = setups.setup_plan(25, range(3, 11), per_size=False)
    np.testing.assert_array_equal(ids, np.arange(25))
    counts = {m: int((sizes == m).sum()) for m in range(3, 11)}
    assert set(counts) == set(range(3, 11)) and min(counts.values()) >= 3
    assert sum(counts.values()) == 25
    np.testing.assert_array_equal(sizes, [3 + s % 8 for s in range(25)])


def test_setup_plan_per_size():
    ids, sizes = setups.setup_plan(4, [2, 5, 3], per_size=True)
    assert len(ids) == 12 and len(set(ids.tolist())) == 12
    np.testing.assert_array_equal(ids, np.arange(12))
    for m in (2, 5, 3):
        assert int((sizes == m).sum()) == 4
    np.testing.assert_array_equal(sizes, [2] * 4 + [5] * 4 + [3] * 4)


@pytest.mark.parametrize("args", [(0, [3], False), (2, [], False), (2, [0], False),
                                  (-1, [3], True)])
def test_setup_plan_rejects_bad_input(args):
    with pytest.raises(ValueError):
        setups.setup_plan(*args)


@pytest.mark.parametrize("scenario", ["single", "homogeneous", "heterogeneous"])
def test_make_setups_same_for_every_method(scenario):
    made = []
    for method in ("uniform", "heuristic", "mosse_free_polish"):
        cfg = job_cfg(f"scenario={scenario}", f"method={method}")
        made.append(setups.make_setups(cfg["dataset"], cfg["scenario"], setups=cfg["setups"],
                                       seed=cfg["seed"], domain=cfg["problem"]["domain"]))
    first = made[0]
    expected_sizes = [1, 1] if scenario == "single" else [2, 3]
    np.testing.assert_array_equal(first.team_sizes, expected_sizes)
    assert first.maps.shape == (2, N_OBJ, 16, 16)
    for other in made[1:]:
        np.testing.assert_array_equal(other.ids, first.ids)
        np.testing.assert_array_equal(other.maps, first.maps)
        for a, b in zip(other.teams, first.teams, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(other.starts, first.starts, strict=True):
            np.testing.assert_array_equal(a, b)
        assert other.objective_names == first.objective_names


def test_make_setups_depends_on_seed():
    cfg = job_cfg("scenario=heterogeneous")
    a = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    b = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=1, domain=(1.0, 1.0))
    assert not np.array_equal(a.maps, b.maps)
    assert not np.array_equal(a.starts[0], b.starts[0])


def test_make_setups_terrain():
    cfg = job_cfg("dataset=terrain", "scenario=homogeneous")
    s = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    assert s.maps.shape == (2, len(TERRAIN_OBJECTIVES), 16, 16)
    assert s.objective_names == tuple(TERRAIN_OBJECTIVES)
    assert np.isfinite(s.maps).all() and (s.maps >= 0).all()
    assert {"sun_azimuth", "sun_elevation"} <= set(s.info)
    assert np.all((s.info["sun_azimuth"] >= 90) & (s.info["sun_azimuth"] <= 270))


def test_make_setups_files(tmp_path):
    rng = np.random.default_rng(0)
    grids = [rng.random((16, 16)) + 0.1 for _ in range(2)]
    paths = []
    for i, g in enumerate(grids):
        np.save(tmp_path / f"m{i}.npy", g)
        paths.append(str(tmp_path / f"m{i}.npy"))
    cfg = job_cfg("dataset=files", f"dataset.paths=[{paths[0]},{paths[1]}]",
                  "dataset.objective_names=[heat,gas]", "scenario=heterogeneous")
    s = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    assert s.maps.shape == (2, 2, 16, 16)
    for k in range(2):
        np.testing.assert_allclose(s.maps[k], np.stack(grids))
    assert s.objective_names == ("heat", "gas")
    for team in s.teams:
        assert team.shape[1] == 2 and team.any(0).all() and team.any(1).all()


def test_make_setups_files_without_paths():
    cfg = job_cfg("dataset=files")
    with pytest.raises(ValueError, match="paths"):
        setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))


def test_make_setups_bad_names():
    cfg = job_cfg()
    with pytest.raises(ValueError, match="'marsh'"):
        setups.make_setups({**cfg["dataset"], "name": "marsh"}, cfg["scenario"], setups=2, seed=0,
                           domain=(1.0, 1.0))
    with pytest.raises(ValueError, match="'crowd'"):
        setups.make_setups(cfg["dataset"], {**cfg["scenario"], "name": "crowd"}, setups=2, seed=0,
                           domain=(1.0, 1.0))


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
        assert meta["code_version"].startswith("0.1.0")


def test_job_columns_and_rows(jobs):
    expected = {"dataset", "scenario", "team_size", "method", "budget", "setup", "objective",
                "objective_index", "metric", "n_samples", "total_samples", "budget_samples",
                "combined_metric", "max_excursion", "final_loss", "diverged", "combine_weights",
                "K", "T", "dt", "u_max", "iterations", "seed", "code_version", "config_hash",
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
    assert "planning_maps" in plan and not np.allclose(plan["planning_maps"], plan["maps"])
    rows = pd.read_parquet(d / "results.parquet")
    assert len(rows) == ROWS and (rows["prior_noise"] == 0.5).all()
    rows = rows.set_index(["setup", "budget", "objective_index"]).sort_index()
    for e in range(len(plan["element_setup"])):
        setup = int(plan["setup_ids"][plan["element_setup"][e]])
        budget = round(float(plan["element_budget"][e]), 6)
        metrics, combined, _ = _recompute(plan, e)
        for i, value in enumerate(metrics):
            np.testing.assert_allclose(rows.loc[(setup, budget, i), "metric"], value, rtol=1e-6)
            np.testing.assert_allclose(rows.loc[(setup, budget, i), "combined_metric"], combined,
                                       rtol=1e-6)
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
    if not unbucketed():
        pytest.skip("no solver.bucket_by_team_size switch")
    cfg = job_cfg("scenario=heterogeneous", f"method={method}", "combine.strategy=equal")
    assert cfg["solver"]["bucket_by_team_size"] is True  # the default
    import ergosense.solver as solver

    agents = []  # padded team size of every batch the optimiser runs
    original = solver._run

    def spy(params, *args, **kwargs):
        agents.append(params[0].shape[1])
        return original(params, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(solver, "_run", spy)
        bucketed = _rows_of(cfg, tmp_path / "bucketed")
        split_sizes, agents[:] = sorted(set(agents)), []
        plain = _rows_of(job_cfg("scenario=heterogeneous", f"method={method}",
                                 "combine.strategy=equal", *unbucketed()), tmp_path / "plain")
    assert split_sizes == [2, 3] and set(agents) == {3}  # the switch really pads to M = 3
    assert len(bucketed) == ROWS and sorted(bucketed["team_size"].unique()) == [2, 3]
    pd.testing.assert_frame_equal(bucketed[METRIC_COLS], plain[METRIC_COLS])


def test_unreadable_results_file_means_not_finished(jobs, tmp_path):
    d = tmp_path / "job"
    shutil.copytree(jobs["uniform"]["dir"], d)
    (d / "results.parquet").write_bytes(b"PAR1 not really")
    assert not finished(d, job_hash(jobs["uniform"]["cfg"]))


def test_equal_combination_writes_no_moes(tmp_path):
    cfg = job_cfg("method=uniform", "combine.strategy=equal")
    assert run_job(cfg, tmp_path / "job", cache_dir=tmp_path / "cache") == "done"
    names = {p.name for p in (tmp_path / "job").iterdir()}
    assert names == FINAL_NAMES - {"moes.npz"}
    rows = pd.read_parquet(tmp_path / "job" / "results.parquet")
    assert set(rows["combine_weights"]) == {"0.3333,0.3333,0.3333"}
    assert set(rows["combine_strategy"]) == {"equal"}


@pytest.mark.parametrize("damage", ["empty", "truncated"])
def test_damaged_cache_entry_is_recomputed(jobs, tmp_path, damage):
    cache = tmp_path / "cache"
    shutil.copytree(jobs["cache"], cache)
    entries = sorted(cache.glob("*.npz"))
    assert entries
    for p in entries:
        data = p.read_bytes()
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


# =========================================================================== atomic writes


def test_atomic_write_success_leaves_only_the_final_file(tmp_path):
    target = tmp_path / "sub" / "x.txt"
    assert io.atomic_write(target, lambda p: p.write_text("hello")) == target
    assert target.read_text() == "hello"
    assert [p.name for p in target.parent.iterdir()] == ["x.txt"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_write_failure_leaves_nothing(tmp_path, exc):
    target = tmp_path / "results.parquet"

    def write(p: Path):
        p.write_bytes(b"partial" * 100)
        raise exc("disk on fire")

    with pytest.raises(exc, match="disk on fire"):
        io.atomic_write(target, write)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_failure_keeps_existing_file(tmp_path):
    target = tmp_path / "plan.npz"
    io.write_npz(target, {"a": np.arange(5)})
    before = target.read_bytes()

    def write(p: Path):
        with open(p, "wb") as fh:
            fh.write(b"PK\x03\x04 half a zip")
        raise OSError("no space left on device")

    with pytest.raises(OSError, match="no space"):
        io.atomic_write(target, write)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["plan.npz"]
    np.testing.assert_array_equal(io.read_npz(target)["a"], np.arange(5))


def test_write_table_and_npz_round_trip(tmp_path):
    df = pd.DataFrame({"a": [1, 2], "b": ["x", "y"]})
    pq, csv = io.write_table(df, tmp_path / "results")
    assert pq.name == "results.parquet" and csv.name == "results.csv"
    pd.testing.assert_frame_equal(pd.read_parquet(pq), df)
    pd.testing.assert_frame_equal(pd.read_csv(csv), df)
    io.write_json(tmp_path / "j.json", {"b": 1, "a": [1, 2]})
    assert json.loads((tmp_path / "j.json").read_text()) == {"a": [1, 2], "b": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["j.json", "results.csv",
                                                          "results.parquet"]


def test_atomic_write_honours_umask(tmp_path):
    """Regression: files were 0o600 (tempfile.mkstemp's mode kept by os.replace)."""
    target = io.atomic_write(tmp_path / "results.csv", lambda p: p.write_text("a\n1\n"))
    plain = tmp_path / "plain.csv"
    plain.write_text("a\n1\n")
    assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)


def _readonly_checks(ro: Path, cfg: dict) -> list[str]:
    """Write into read-only ``ro``; returns the error messages (run as a non-root user)."""
    messages = []
    try:
        io.atomic_write(ro / "results.csv", lambda p: p.write_text("x"))
        messages.append("NO ERROR")
    except PermissionError as err:
        messages.append(str(err))
    try:
        run_job(cfg, ro, cache_dir=None)
        messages.append("NO ERROR")
    except PermissionError as err:
        messages.append(str(err))
    messages.append(",".join(sorted(p.name for p in ro.iterdir())))
    return messages


def _as_nobody(queue, ro: str, cfg: dict):
    os.setgid(65534)
    os.setuid(65534)
    try:
        queue.put(_readonly_checks(Path(ro), cfg))
    except BaseException as err:  # noqa: BLE001 - report anything to the parent
        queue.put([f"{type(err).__name__}: {err}"])


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions (see the "
                    "_as_nobody and regular-file variants)")
def test_readonly_results_dir_gives_clear_error(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        msgs = _readonly_checks(ro, job_cfg("method=uniform", "combine.strategy=equal"))
    finally:
        ro.chmod(0o755)
    assert "not writable" in msgs[0] and str(ro) in msgs[0]
    assert "not writable" in msgs[1]
    assert msgs[2] == ""


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to switch to user nobody")
def test_readonly_results_dir_gives_clear_error_as_nobody():
    base = Path(tempfile.mkdtemp(prefix="ergosense-ro-"))
    try:
        base.chmod(0o755)
        ro = base / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        ctx = multiprocessing.get_context("fork")
        queue = ctx.Queue()
        cfg = job_cfg("method=uniform", "combine.strategy=equal")
        proc = ctx.Process(target=_as_nobody, args=(queue, str(ro), cfg))
        proc.start()
        msgs = queue.get(timeout=60)
        proc.join(timeout=30)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    assert len(msgs) == 3, msgs
    assert "not writable" in msgs[0] and str(ro) in msgs[0], msgs
    assert "not writable" in msgs[1], msgs
    assert msgs[2] == "", msgs


def test_results_path_under_a_regular_file_gives_clear_error(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("I am a file")
    with pytest.raises(OSError) as info:
        io.atomic_write(blocker / "results.csv", lambda p: p.write_text("x"))
    assert str(blocker) in str(info.value)
    with pytest.raises(OSError) as info:
        run_job(job_cfg("method=uniform"), blocker / "job", cache_dir=tmp_path / "cache")
    assert str(blocker) in str(info.value)
    assert blocker.read_text() == "I am a file"
    assert not (tmp_path / "cache").exists()  # failed before any computation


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


# =========================================================================== collect


@pytest.fixture()
def partial_sweep(jobs, tmp_path):
    """Two finished jobs and a third interrupted one (temp junk and a plan, no results)."""
    sweep = tmp_path / "sweep"
    for method in ("mosse_free", "uniform"):
        shutil.copytree(jobs[method]["dir"], sweep / f"method={method}")
    broken = sweep / "method=heuristic"
    broken.mkdir()
    (broken / ".results.parquet.k3j2x9.tmp").write_bytes(b"PAR1\x00\x00garbage")
    shutil.copy(jobs["uniform"]["dir"] / "plan.npz", broken / "plan.npz")
    return sweep


def test_gather_reads_only_finished_jobs(partial_sweep, jobs):
    dirs = report_collect.job_dirs([partial_sweep])
    assert [d.name for d in dirs] == ["method=mosse_free", "method=uniform"]
    df = report_collect.gather([partial_sweep])
    assert len(df) == 2 * ROWS
    assert set(df["method"]) == {"mosse_free", "uniform"}
    assert not df.duplicated(report_collect.ROW_KEY).any()
    assert {Path(j).name for j in df["job_dir"]} == {"method=mosse_free", "method=uniform"}


def test_gather_keeps_newest_copy_of_a_cell(partial_sweep, tmp_path):
    newer = tmp_path / "sweep2" / "method=uniform"
    shutil.copytree(partial_sweep / "method=uniform", newer)
    rows = pd.read_parquet(newer / "results.parquet")
    rows["metric"] = 42.0
    rows.to_parquet(newer / "results.parquet", index=False)
    old = partial_sweep / "method=uniform" / "results.parquet"
    os.utime(old, (time.time() - 100, time.time() - 100))
    df = report_collect.gather([partial_sweep, tmp_path / "sweep2"])
    assert len(df) == 2 * ROWS
    assert (df.loc[df["method"] == "uniform", "metric"] == 42.0).all()


def test_gather_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        report_collect.gather([tmp_path / "missing"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no finished job"):
        report_collect.gather([tmp_path / "empty"])


def test_collect_partial_sweep(partial_sweep, tmp_path):
    out = tmp_path / "out"
    written = report_collect.collect([partial_sweep], out, figures=False)
    for key in ("results_parquet", "results_csv", "tables_md", "tables_tex", "comparisons"):
        assert written[key].exists() and written[key].stat().st_size > 0
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == 2 * ROWS and "job_dir" not in df.columns
    comp = pd.read_csv(out / "comparisons.csv")
    assert set(zip(comp["method_a"], comp["method_b"], strict=True)) == {("mosse_free",
                                                                          "uniform")}
    assert len(comp) == 2 * (N_OBJ + 0)  # budgets x objectives (no objective-mean rows)
    md = (out / "tables.md").read_text()
    assert "heterogeneous / synthetic" in md and "mosse_free" in md and "uniform" in md
    assert not any(p.name.startswith(".") for p in out.iterdir())


def test_collect_cli(partial_sweep, tmp_path, capsys):
    out = tmp_path / "collected"
    assert collect_main([str(partial_sweep), "--out", str(out)]) == 0
    for name in ("tables.md", "tables.tex", "comparisons.csv", "results.parquet", "results.csv"):
        assert (out / name).stat().st_size > 0, name
    pngs = sorted(out.glob("*.png"))
    assert {"metric_vs_budget.png", "maps_synthetic.png", "pareto_synthetic.png"} <= {
        p.name for p in pngs}
    assert any(p.name.startswith("trajectories_synthetic_") for p in pngs)
    for p in pngs:
        assert p.read_bytes()[:8] == PNG
    printed = capsys.readouterr().out
    assert "tables_md" in printed


def test_recollect_into_a_folder_inside_the_sweep(partial_sweep):
    """Regression: a previous collect output inside the sweep was read back as a job (its rows
    won the de-duplication) and the re-collect silently dropped the plan/Pareto figures."""
    first = report_collect.collect([partial_sweep], partial_sweep / "summary")
    again = report_collect.collect([partial_sweep], partial_sweep / "summary")
    assert sorted(again) == sorted(first)
    df = report_collect.gather([partial_sweep])
    assert len(df) == 2 * ROWS
    assert {Path(j).name for j in df["job_dir"]} == {"method=mosse_free", "method=uniform"}


def test_collect_cli_missing_sweep(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert collect_main([str(missing), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "ergosense-collect" in err and str(missing) in err
    assert not (tmp_path / "out").exists()


def test_collect_cli_empty_sweep(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert collect_main([str(tmp_path / "empty"), "--out", str(tmp_path / "out")]) == 2
    assert "no finished job" in capsys.readouterr().err


# =========================================================================== tables

T975_2 = 4.302652729911275  # t_{0.975} with 2 degrees of freedom (3 setups)


@pytest.fixture()
def hand_df():
    """2 methods x 2 budgets x 2 objectives x 3 setups; objective 0 is named 'zeta'."""
    rows = []
    values = {  # (method, budget, objective_index) -> metrics of setups 0, 1, 2
        ("alpha", 0.1, 0): [1.0, 2.0, 3.0], ("beta", 0.1, 0): [2.0, 2.5, 4.5],
        ("alpha", 0.5, 0): [0.5, 0.7, 0.6], ("beta", 0.5, 0): [0.2, 0.4, 0.3],
        ("alpha", 0.1, 1): [3.0, 3.0, 3.0], ("beta", 0.1, 1): [1.0, 5.0, 2.0],
        ("alpha", 0.5, 1): [0.9, 1.1, 1.3], ("beta", 0.5, 1): [1.0, 1.0, 1.6],
    }
    names = {0: "zeta", 1: "alpha_obj"}
    for (method, budget, i), metrics in values.items():
        for setup, m in enumerate(metrics):
            rows.append({"dataset": "d", "scenario": "s", "method": method, "budget": budget,
                         "setup": setup, "objective": names[i], "objective_index": i,
                         "metric": m})
    return pd.DataFrame(rows), values


def test_summarise_mean_and_t_interval(hand_df):
    df, values = hand_df
    summary = tables.summarise(df)
    assert len(summary) == 8
    for (method, budget, i), metrics in values.items():
        row = summary[(summary["method"] == method) & (summary["budget"] == budget)
                      & (summary["objective_index"] == i)].iloc[0]
        x = np.array(metrics)
        mean = x.sum() / 3
        sd = np.sqrt(((x - mean) ** 2).sum() / 2)
        half = T975_2 * sd / np.sqrt(3)
        assert row["n"] == 3
        assert row["mean"] == pytest.approx(mean, rel=1e-12)
        assert row["std"] == pytest.approx(sd, rel=1e-12, abs=1e-15)
        assert row["ci_half"] == pytest.approx(half, rel=1e-9, abs=1e-15)
        assert row["ci_low"] == pytest.approx(mean - half, rel=1e-9, abs=1e-15)
        assert row["ci_high"] == pytest.approx(mean + half, rel=1e-9, abs=1e-15)
    # a hand check of one cell: [1, 2, 3] -> mean 2, sd 1, half 4.3027 / sqrt(3)
    row = summary[(summary["method"] == "alpha") & (summary["budget"] == 0.1)
                  & (summary["objective_index"] == 0)].iloc[0]
    assert row["ci_half"] == pytest.approx(2.4841377, rel=1e-6)


def test_summarise_single_setup_has_no_interval(hand_df):
    df, _ = hand_df
    summary = tables.summarise(df[df["setup"] == 0])
    assert (summary["n"] == 1).all() and summary["ci_half"].isna().all()


def test_paper_table_layout(hand_df):
    df, values = hand_df
    summary = tables.summarise(df)
    mean, half = tables.paper_table(summary, "d", "s", methods=["beta", "alpha", "gamma"])
    assert list(mean.index) == ["beta", "alpha"]  # given order, unknown methods dropped
    assert list(mean.columns) == [("zeta", 10), ("zeta", 50), ("alpha_obj", 10),
                                  ("alpha_obj", 50)]  # objective_index order, not alphabetical
    assert list(half.columns) == list(mean.columns) and list(half.index) == list(mean.index)
    assert mean.loc["alpha", ("zeta", 10)] == pytest.approx(2.0)
    assert mean.loc["beta", ("alpha_obj", 10)] == pytest.approx(8.0 / 3)
    assert half.loc["alpha", ("alpha_obj", 10)] == pytest.approx(0.0, abs=1e-12)
    default_mean, _ = tables.paper_table(summary, "d", "s")
    assert list(default_mean.index) == ["alpha", "beta"]
    with pytest.raises(ValueError, match="'nope'"):
        tables.paper_table(summary, "nope", "s")


def _best_by_column(values):
    """Method with the lowest mean per (objective_index, budget)."""
    best = {}
    for (method, budget, i), metrics in values.items():
        m = np.mean(metrics)
        if (i, budget) not in best or m < best[(i, budget)][1]:
            best[(i, budget)] = (method, m)
    return best


def test_markdown_bolds_lowest_mean(hand_df):
    df, values = hand_df
    mean, half = tables.paper_table(tables.summarise(df), "d", "s")
    md = tables.to_markdown(mean, half, title="T", digits=3)
    lines = [line for line in md.splitlines() if line.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header == ["method", "zeta 10%", "zeta 50%", "alpha_obj 10%", "alpha_obj 50%"]
    body = {}
    for line in lines[1:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        body[cells[0]] = cells[1:]
    best = _best_by_column(values)
    for col, (i, b) in enumerate([(0, 0.1), (0, 0.5), (1, 0.1), (1, 0.5)]):
        for method in ("alpha", "beta"):
            cell = body[method][col]
            assert cell.startswith("**") == (best[(i, b)][0] == method), (method, col, cell)
            assert f"{np.mean(values[(method, b, i)]):.3f}" in cell
            assert "±" in cell
    assert md.startswith("**T**")


def test_latex_bolds_best_cells(hand_df):
    df, values = hand_df
    mean, half = tables.paper_table(tables.summarise(df), "d", "s")
    tex = tables.to_latex(mean, half, caption="cap", digits=3)
    assert r"\pm" in tex and r"\begin{table}" in tex and "cap" in tex
    best = _best_by_column(values)
    assert tex.count(r"\textbf{") == len(best)
    for (i, b), (method, m) in best.items():
        hw = half.loc[method, (["zeta", "alpha_obj"][i], int(round(b * 100)))]
        assert rf"\textbf{{{m:.3f} $\pm$ {hw:.3f}}}" in tex
    assert "alpha obj" in tex  # underscores escaped away in headers


def test_paired_comparisons_match_scipy(hand_df):
    df, values = hand_df
    comp = tables.paired_comparisons(df, [("beta", "alpha"), ("beta", "missing")])
    assert len(comp) == 4 and set(comp["method_a"]) == {"beta"}
    for (_, b, i) in [k for k in values if k[0] == "beta"]:
        row = comp[(comp["budget"] == b) & (comp["objective_index"] == i)].iloc[0]
        a_vals, b_vals = np.array(values[("beta", b, i)]), np.array(values[("alpha", b, i)])
        d = a_vals - b_vals
        assert row["n"] == 3
        assert row["mean_diff"] == pytest.approx(d.mean())
        assert row["win_rate_a"] == pytest.approx(np.sum(d < 0) / 3)
        assert row["p_value"] == pytest.approx(stats.wilcoxon(a_vals, b_vals).pvalue)
    # by hand: budget 0.5, zeta: beta wins all 3 setups
    row = comp[(comp["budget"] == 0.5) & (comp["objective_index"] == 0)].iloc[0]
    assert row["win_rate_a"] == 1.0 and row["p_value"] == pytest.approx(0.25)


def test_paired_comparisons_zero_differences_and_too_few_pairs(hand_df):
    df, _ = hand_df
    twin = df[df["method"] == "alpha"].assign(method="twin")
    comp = tables.paired_comparisons(pd.concat([df, twin]), [("twin", "alpha")])
    assert (comp["p_value"] == 1.0).all() and (comp["mean_diff"] == 0).all()
    assert (comp["win_rate_a"] == 0).all()
    one = pd.concat([df, twin])
    one = one[one["setup"] == 0]
    comp = tables.paired_comparisons(one, [("beta", "alpha")])
    assert (comp["n"] == 1).all() and comp["p_value"].isna().all()


def test_render_all_includes_objective_mean(hand_df):
    df, _ = hand_df
    other = df.assign(scenario="s2")
    md, tex = tables.render_all(pd.concat([df, other]), ["alpha", "beta"], digits=2)
    assert md.count("| method |") == 2 and tex.count(r"\begin{table}") == 2
    assert "s / d" in md and "s2 / d" in md
    assert "mean 10%" in md and "mean 50%" in md
    with_mean = tables.with_objective_mean(df)
    m = with_mean[(with_mean["objective"] == "mean") & (with_mean["method"] == "alpha")
                  & (with_mean["budget"] == 0.1) & (with_mean["setup"] == 0)]
    assert m["metric"].item() == pytest.approx((1.0 + 3.0) / 2)
    assert (with_mean.loc[with_mean["objective"] == "mean", "objective_index"] == 2).all()


# =========================================================================== figures


def _assert_png(path: Path):
    assert path.exists() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == PNG


def test_plot_plan(jobs, tmp_path):
    plan = io.read_npz(jobs["mosse_free"]["dir"] / "plan.npz")
    for e in range(len(plan["element_setup"])):
        fig = figures.plot_plan(plan, e)
        path = tmp_path / f"plan{e}.png"
        fig.savefig(path)
        _assert_png(path)


def test_plot_plans_metric_pareto(jobs, tmp_path):
    plans = {m: io.read_npz(jobs[m]["dir"] / "plan.npz") for m in ("mosse_free", "uniform")}
    figures.plot_plans(plans, 0.5, 1, tmp_path / "plans.png")
    _assert_png(tmp_path / "plans.png")
    with pytest.raises(ValueError, match="no element"):
        figures.plot_plans(plans, 0.85, 0, None)
    df = pd.concat([jobs[m]["rows"] for m in ("mosse_free", "uniform")])
    figures.plot_metric_vs_budget(df, tmp_path / "sub" / "budget.png")
    _assert_png(tmp_path / "sub" / "budget.png")
    moes = io.read_npz(jobs["mosse_free"]["dir"] / "moes.npz")
    names = [str(n) for n in plans["uniform"]["objective_names"]]
    figures.plot_pareto(moes, 1, names, tmp_path / "pareto.png")
    _assert_png(tmp_path / "pareto.png")
