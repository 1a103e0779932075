"""Collecting sweeps: gathering finished jobs, paper-layout tables, paired tests, figures."""

from __future__ import annotations

import itertools
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _jobs import N_OBJ, PNG, ROWS
from scipy import stats

from ergosense.cli.collect import main as collect_main
from ergosense.experiment import io
from ergosense.report import collect as report_collect
from ergosense.report import figures, tables
from ergosense.report.significance import holm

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


def test_collect_figures_of_a_sweep_with_one_job_per_budget(tmp_path):
    """Regression: the trajectory figure took the sweep's middle budget but the first job's
    plan, which (one job per budget) did not hold it, and collect failed."""
    from _jobs import job_cfg

    from ergosense.experiment.job import run_job

    sweep = tmp_path / "sweep"
    for method in ("uniform", "mosse_free"):
        for budget in ("0.25", "0.5"):
            cfg = job_cfg(f"method={method}", f"budget={budget}", "combine.strategy=equal")
            run_job(cfg, sweep / f"budget={budget},method={method}", cache_dir=sweep / "cache")
    written = report_collect.collect([sweep], tmp_path / "out")
    assert any(k.startswith("trajectories_") for k in written)
    assert written["trajectories_synthetic"].read_bytes()[:8] == PNG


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


def _paired_reference(df, pairs):
    """One pivot and one scipy call per (group, pair): the brute-force paired comparisons."""
    rows = []
    keys = ["dataset", "scenario", "budget", "objective_index", "objective"]
    for key, grp in df.groupby(keys, sort=True):
        wide = grp.pivot_table(index="setup", columns="method", values="metric")
        for a, b in pairs:
            if a not in wide or b not in wide:
                continue
            both = wide[[a, b]].dropna()
            d = (both[a] - both[b]).to_numpy()
            p = (np.nan if len(d) < 2 else 1.0 if np.all(d == 0)
                 else stats.wilcoxon(both[a], both[b]).pvalue)
            rows.append({**dict(zip(keys, key, strict=True)), "method_a": a, "method_b": b,
                         "n": len(d), "mean_diff": d.mean() if len(d) else np.nan,
                         "win_rate_a": (d < 0).mean() if len(d) else np.nan, "p_value": p})
    return pd.DataFrame(rows)


def test_paired_comparisons_equal_one_test_per_group():
    g = np.random.default_rng(3)
    rows = []
    for dataset, budget, i, method in itertools.product(
            ["d1", "d2"], [0.1, 0.5], [0, 1], ["alpha", "beta", "gamma", "delta"]):
        n = {"d1": 6, "d2": 14}[dataset]  # exact and permutation / normal paths of scipy
        for setup in range(n):
            m = round(float(g.normal(1.0 + 0.1 * (method == "beta"), 0.3)), 1)  # ties, zeros
            rows.append({"dataset": dataset, "scenario": "s", "method": method,
                         "budget": budget, "setup": setup, "objective": f"o{i}",
                         "objective_index": i, "metric": m})
    df = pd.DataFrame(rows)
    twin = (df.method == "delta") & (df.dataset == "d1")
    df.loc[twin, "metric"] = df.loc[(df.method == "alpha") & (df.dataset == "d1"),
                                    "metric"].to_numpy()  # all differences zero: p = 1
    df = df.drop(df.index[(df.method == "gamma") & (df.dataset == "d2") & (df.setup > 0)])
    df = df.drop(df.index[(df.method == "beta") & (df.budget == 0.1) & (df.objective_index == 1)])
    df.loc[df.index[:3], "metric"] = np.nan
    dup = df[(df.method == "alpha") & (df.setup == 2)].assign(metric=lambda x: x.metric + 0.05)
    df = pd.concat([df, dup])  # duplicates averaged, as a pivot averages them
    pairs = [("beta", "alpha"), ("gamma", "alpha"), ("delta", "alpha"), ("beta", "missing"),
             ("alpha", "beta")]
    got = tables.paired_comparisons(df, pairs)
    ref = _paired_reference(df, pairs)
    assert len(got) == len(ref) > 20
    pd.testing.assert_frame_equal(got.drop(columns="p_holm"), ref, rtol=0, atol=0)
    assert (got.n < 2).any() and (got.p_value == 1.0).any() and got.p_value.isna().any()


def _frame(spec):
    """Rows of one objective from ``{(dataset, method): {setup: metric}}``."""
    return pd.DataFrame([{"dataset": d, "scenario": "s", "method": m, "budget": 0.5,
                          "setup": k, "objective": "o", "objective_index": 0, "metric": v}
                         for (d, m), metrics in spec.items() for k, v in metrics.items()])


def test_paired_comparisons_pairs_with_no_common_setup():
    g = np.random.default_rng(5)
    run = {k: float(g.uniform()) for k in range(4)}
    late = {k + 4: float(g.uniform()) for k in range(4)}
    # "a" and "b" never in one dataset; "a" and "c" in one dataset but on other setups; "a"
    # and "d" paired
    df = _frame({("d1", "a"): run, ("d2", "b"): run, ("d1", "c"): late,
                 ("d1", "d"): {k: v + 0.1 for k, v in run.items()}})
    pairs = [("a", "b"), ("a", "c"), ("a", "d")]
    got = tables.paired_comparisons(df, pairs)
    pd.testing.assert_frame_equal(got.drop(columns="p_holm"), _paired_reference(df, pairs),
                                  rtol=0, atol=0)
    assert got[["method_b", "n"]].values.tolist() == [["c", 0], ["d", 4]]
    assert got["n"].dtype == np.int64 and got["p_value"].dtype == float
    none = tables.paired_comparisons(df, [("a", "b")])
    assert none.empty and none["n"].dtype == np.int64 and none["p_holm"].dtype == float


def test_paired_comparisons_infinite_metrics_tie_as_scipy_ties_them():
    g = np.random.default_rng(6)
    for n, infinite in [(6, [np.inf, -np.inf]), (14, [np.inf, np.inf]), (8, [np.inf])]:
        a = {k: float(g.uniform()) for k in range(n)}
        b = {k: float(g.uniform()) for k in range(n)}
        for k, v in enumerate(infinite):
            a[k] = v
        df = _frame({("d1", "a"): a, ("d1", "b"): b})
        with np.errstate(invalid="ignore"):  # the mean of +inf and -inf differences is NaN
            got = tables.paired_comparisons(df, [("a", "b")])
            ref = _paired_reference(df, [("a", "b")])
        np.testing.assert_array_equal(got["p_value"], ref["p_value"])


def test_holm_by_hand_with_untested_comparisons():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 -> 0.02, 0.03, 0.06, 0.04, running max
    # 0.02, 0.03, 0.06, 0.06; the NaN (no test) stays NaN and does not count in m
    adjusted = holm([0.01, np.nan, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(adjusted, [0.03, np.nan, 0.06, 0.06, 0.02])
    assert np.isnan(holm([np.nan, np.nan])).all() and holm([]).shape == (0,)
    np.testing.assert_array_equal(holm([0.4, 0.4, 0.9]), [1.0, 1.0, 1.0])  # capped at 1
    np.testing.assert_allclose(holm([0.2, 0.1, 0.2]), [0.4, 0.3, 0.4])  # ties adjust alike
    with pytest.raises(ValueError, match=r"\[0, 1\].*1\.5"):
        holm([0.1, 1.5])


def test_paired_comparisons_holm_within_each_pair(hand_df):
    df, _ = hand_df
    twin = df[df["method"] == "alpha"].assign(method="twin")
    pairs = [("beta", "alpha"), ("twin", "alpha"), ("beta", "twin")]
    comp = tables.paired_comparisons(pd.concat([df, twin]), pairs)
    for _, family in comp.groupby(["method_a", "method_b"]):
        # each family corrected on its own, in any row order
        np.testing.assert_allclose(family["p_holm"], holm(family["p_value"].to_numpy()))
        assert (family["p_holm"] >= family["p_value"]).all()
        assert len(family) == 4  # 2 budgets x 2 objectives
    # a family's correction does not depend on the other pairs being compared
    alone = tables.paired_comparisons(pd.concat([df, twin]), [("beta", "alpha")])
    np.testing.assert_array_equal(alone["p_holm"],
                                  comp[comp.method_b.eq("alpha") & comp.method_a.eq("beta")]
                                  ["p_holm"])
    # four comparisons, the two smallest p = 0.25 (3 of 3 setups one way): 4 x 0.25 = 1 for
    # those, and the running maximum gives 1 to the rest
    assert sorted(alone["p_value"])[:2] == pytest.approx([0.25, 0.25])
    assert alone["p_holm"].tolist() == [1.0] * 4
    empty = tables.paired_comparisons(df, [("beta", "missing")])
    assert empty.empty and "p_holm" in empty.columns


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
