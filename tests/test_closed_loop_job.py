"""A closed-loop job end to end: its rows per round, every final metric recomputed from
plan.npz against the true maps, collecting it, and the mission figures drawn from plan.npz."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _jobs import N_OBJ, PNG, ROWS, job_cfg

from ergosense import score_trajectory
from ergosense.experiment import io
from ergosense.experiment.job import run_job
from ergosense.report.collect import collect
from ergosense.report.mission import animate_mission, plot_mission_rounds

ROUNDS = 2


@pytest.fixture(scope="module")
def mission_job(tmp_path_factory):
    root = tmp_path_factory.mktemp("closed_loop")
    cfg = job_cfg("scenario=heterogeneous", "method=mosse_systematic_polish", "prior.noise=0.5",
                  "closed_loop.enabled=true", f"closed_loop.rounds={ROUNDS}")
    d = root / "sweep" / "job"
    assert run_job(cfg, d, cache_dir=root / "cache") == "done"
    return {"dir": d, "rows": pd.read_parquet(d / "results.parquet"),
            "plan": io.read_npz(d / "plan.npz"), "root": root}


def test_rows_per_round(mission_job):
    every = mission_job["rows"]
    assert set(every["mode"]) == {"closed_loop", "offline"}
    offline = every[every["mode"] == "offline"]
    rows = every[every["mode"] == "closed_loop"]
    assert len(rows) == ROUNDS * ROWS and len(offline) == ROWS
    assert (offline["rounds"] == 1).all() and offline["final"].all()
    # the prior's own error, before any sample, beside the belief's
    assert np.isfinite(every["prior_rmse"]).all() and (every["prior_rmse"] > 0).all()
    assert every.groupby(["setup", "budget", "objective_index"])["prior_rmse"].nunique().max() == 1
    for col in ("length_scale", "kernel_sd", "noise_sd"):
        assert np.isfinite(rows[col]).all() and (rows[col] > 0).all(), col
    assert set(rows["trend"].unique()) <= {0.0, 1.0}  # whether the trend is used
    # the trend's learnt coefficients: finite, and the slope moved from the prior's 1
    for col in ("trend_offset", "trend_slope"):
        assert np.isfinite(rows[col]).all(), col
    assert (rows["trend_slope"] != 1.0).any()
    assert (rows["adam_steps"] == 5 + (ROUNDS - 1) * 5).all()
    assert (offline["adam_steps"] == 5).all()
    assert sorted(rows["round"].unique()) == list(range(ROUNDS))
    assert (rows["final"] == (rows["round"] == ROUNDS - 1)).all()
    for col in ("belief_rmse", "posterior_sd", "metric"):
        assert np.isfinite(rows[col]).all() and (rows[col] > 0).all(), col
    # learning from samples: the last round's belief is closer to the truth than the first's
    # (the data-scale sd of a log-normal belief may grow where its median rises, so it is not
    # the measure of learning here)
    rmse = rows.groupby("round")["belief_rmse"].mean()
    assert rmse.iloc[-1] < rmse.iloc[0]
    # the whole mission's samples are the budget: n = round(b M T) per element, in the last round
    last = rows[rows["final"]]
    for (_, b), g in last.groupby(["setup", "budget"]):
        assert int(g["n_samples"].sum()) == round(b * int(g["team_size"].iloc[0]) * 10)


def test_final_metrics_recompute_from_plan_npz_against_the_true_maps(mission_job):
    plan = mission_job["plan"]
    assert {"maps", "prior_maps", "round_bounds", "belief_mean", "belief_sd"} <= set(plan)
    assert not np.allclose(plan["prior_maps"], plan["maps"])
    rows = mission_job["rows"]
    rows = rows[rows["final"] & (rows["mode"] == "closed_loop")]
    rows = rows.set_index(["setup", "budget", "objective_index"]).sort_index()
    domain, K = tuple(float(x) for x in plan["domain"]), int(plan["K"])
    checked = 0
    for e in range(len(plan["element_setup"])):
        s = int(plan["element_setup"][e])
        agents = plan["agent_mask"][s].astype(bool)
        pts = plan["positions"][e][agents].astype(np.float64).reshape(-1, 2)
        smp = plan["samples"][e][agents].astype(np.float64).reshape(-1, N_OBJ)
        key = (int(plan["setup_ids"][s]), round(float(plan["element_budget"][e]), 6))
        for i in range(N_OBJ):
            value = score_trajectory(pts, plan["maps"][s, i].astype(np.float64), domain=domain,
                                     K=K, weights=smp[:, i])
            np.testing.assert_allclose(rows.loc[(*key, i), "metric"], value, rtol=1e-6)
            checked += 1
    assert checked == ROWS
    # the belief after each round is saved per element and objective on the grid
    E, G = len(plan["element_setup"]), plan["maps"].shape[-1]
    assert plan["belief_mean"].shape == (ROUNDS, E, N_OBJ, G, G)
    assert plan["belief_sd"].shape == plan["belief_mean"].shape


def test_collect_and_mission_figures(mission_job, tmp_path):
    out = tmp_path / "collected"
    collect(mission_job["dir"].parent, out)
    table = pd.read_csv(out / "results.csv")
    assert set(table["mode"]) == {"closed_loop", "offline"}
    assert len(table) == (ROUNDS + 1) * ROWS
    fig = plot_mission_rounds(mission_job["plan"], 1, tmp_path / "rounds.png")
    assert (tmp_path / "rounds.png").read_bytes().startswith(PNG)
    assert len(fig.axes) == (ROUNDS + 1) * N_OBJ
    animate_mission(mission_job["plan"], 1, tmp_path / "mission.gif", step=3)
    assert (tmp_path / "mission.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_collected_figures_show_the_whole_mission_not_every_round(mission_job, tmp_path,
                                                                  monkeypatch):
    import ergosense.report.collect as collect_module

    seen = {}
    real = collect_module.plot_metric_vs_budget

    def spy(df, path=None):
        seen["rows"] = df
        return real(df, path)

    monkeypatch.setattr(collect_module, "plot_metric_vs_budget", spy)
    collect(mission_job["dir"].parent, tmp_path / "collected")
    rows = seen["rows"]
    assert len(rows) == 2 * ROWS and rows["final"].all()
    assert set(rows.loc[rows["mode"] == "closed_loop", "round"]) == {ROUNDS - 1}


def test_round_zero_is_planned_once_for_every_number_of_rounds(mission_job, tmp_path):
    """The R = 1 job reads the R = 2 job's offline round-0 plan from the cache, and a job that
    reads it gives the same numbers as one that plans it itself. Two ``round0`` entries: the
    closed loop's round 0 plans on the belief before any sample (the prior flattened by the
    trend's prior mean, ``closed_loop.trend_mean``), the offline plan on the prior map."""
    cache = mission_job["root"] / "cache"
    assert len(list(cache.glob("round0-*.npz"))) == 2
    overrides = ("scenario=heterogeneous", "method=mosse_systematic_polish", "prior.noise=0.5",
                 "closed_loop.enabled=true")
    assert run_job(job_cfg(*overrides, "closed_loop.rounds=1"), tmp_path / "one",
                   cache_dir=cache) == "done"
    assert len(list(cache.glob("round0-*.npz"))) == 2
    assert run_job(job_cfg(*overrides, "closed_loop.rounds=1"), tmp_path / "alone",
                   cache_dir=tmp_path / "fresh") == "done"
    assert run_job(job_cfg(*overrides, f"closed_loop.rounds={ROUNDS}"), tmp_path / "again",
                   cache_dir=tmp_path / "fresh") == "done"
    for mine, theirs in (("one", "alone"), ("again", None)):
        a = io.read_npz(tmp_path / mine / "plan.npz")
        b = io.read_npz(tmp_path / theirs / "plan.npz") if theirs else mission_job["plan"]
        for key in ("positions", "samples", "belief_mean"):
            np.testing.assert_array_equal(a[key], b[key])
    rows = pd.read_parquet(tmp_path / "one" / "results.parquet")
    first = mission_job["rows"]
    np.testing.assert_array_equal(rows["final_loss"], pd.read_parquet(
        tmp_path / "alone" / "results.parquet")["final_loss"])
    assert set(rows["mode"]) == {"offline"} and len(first) == (ROUNDS + 1) * len(rows)
    # the R = 2 job's offline rows are the R = 1 job's (round 0 executed whole)
    key = ["setup", "budget", "objective_index"]
    np.testing.assert_array_equal(
        first[first["mode"] == "offline"].sort_values(key)["metric"],
        rows.sort_values(key)["metric"])
    # R = 1 is the offline plan on the prior map whatever the planning map: the same entry
    assert run_job(job_cfg(*overrides, "closed_loop.rounds=1", "closed_loop.map=ucb"),
                   tmp_path / "ucb1", cache_dir=cache) == "done"
    assert len(list(cache.glob("round0-*.npz"))) == 2
    np.testing.assert_array_equal(io.read_npz(tmp_path / "ucb1" / "plan.npz")["positions"],
                                  io.read_npz(tmp_path / "one" / "plan.npz")["positions"])
    # a closed loop's round 0 on another planning map is another entry, with another plan
    assert run_job(job_cfg(*overrides, f"closed_loop.rounds={ROUNDS}", "closed_loop.map=ucb"),
                   tmp_path / "ucb", cache_dir=cache) == "done"
    assert len(list(cache.glob("round0-*.npz"))) == 3
    ucb = io.read_npz(tmp_path / "ucb" / "plan.npz")
    assert not np.array_equal(ucb["positions"], mission_job["plan"]["positions"])
    # the rows say who planned round 0 and what each round cost
    assert not first["round0_cached"].any() and rows["round0_cached"].all()
    for r in (first, rows):
        assert (r["round_plan_s"] > 0).all() and (r["round_plan_s"] <= r["round_wall_s"]).all()


def test_controls_share_round_zero_and_do_not_learn(tmp_path):
    """With ``closed_loop.controls``: replan_prior and oracle missions of R rounds and the
    offline plan on the truth, beside the closed loop and the offline plan on the prior; the
    replan_prior mission executes the same first round as the closed loop (same round-0 plan)."""
    cfg = job_cfg("scenario=homogeneous", "method=mosse_systematic_polish", "prior.noise=1.0",
                  "closed_loop.enabled=true", f"closed_loop.rounds={ROUNDS}",
                  "closed_loop.controls=[replan_prior,oracle]")
    assert run_job(cfg, tmp_path / "job", cache_dir=tmp_path / "cache") == "done"
    rows = pd.read_parquet(tmp_path / "job" / "results.parquet")
    counts = rows.groupby("mode").size().to_dict()
    assert counts == {"closed_loop": ROUNDS * ROWS, "replan_prior": ROUNDS * ROWS,
                      "oracle": ROUNDS * ROWS, "offline": ROWS, "offline_truth": ROWS}
    key = ["setup", "budget", "objective_index"]
    first = rows[rows["round"] == 0].sort_values(key)
    np.testing.assert_array_equal(first[first["mode"] == "closed_loop"]["metric"],
                                  first[first["mode"] == "replan_prior"]["metric"])
    controls = rows[rows["mode"].isin(["replan_prior", "oracle", "offline_truth"])]
    assert controls["belief_rmse"].isna().all() and controls["length_scale"].isna().all()
    assert np.isfinite(controls["metric"]).all()
    with pytest.raises(ValueError, match="unknown closed_loop.controls 'truth'"):
        from ergosense.mission import MissionSettings
        MissionSettings(controls=("truth",))
