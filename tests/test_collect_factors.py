"""Collecting a study whose jobs differ only by a factor (prior noise, simultaneous sensing)."""

import json

import pandas as pd
import pytest

from ergosense.report.collect import FACTORS, collect, gather, label_factors, method_pairs


def _job(tmp_path, name, method, noise, digest, value):
    d = tmp_path / name
    d.mkdir()
    (d / "job.json").write_text("{}")
    pd.DataFrame({
        "dataset": "synthetic", "scenario": "single", "method": method, "budget": 0.25,
        "setup": [0, 1], "objective": "objective_1", "objective_index": 0,
        "metric": [value, value + 1], "prior_noise": noise, "one_sensor_at_a_time": True,
        "config_hash": digest,
    }).to_parquet(d / "results.parquet")


def test_factor_levels_are_kept_apart_and_labelled(tmp_path):
    _job(tmp_path, "a", "uniform", 0.0, "h1", 1.0)
    _job(tmp_path, "b", "uniform", 0.5, "h2", 2.0)
    _job(tmp_path, "c", "mosse_free", 0.5, "h3", 3.0)
    _job(tmp_path, "d", "mosse_free", 0.5, "h3", 4.0)  # the same job found twice: one copy kept
    df = gather([tmp_path])
    assert len(df) == 6
    labelled = label_factors(df)
    assert set(labelled["method"]) == {"uniform [prior_noise=0.0]", "uniform [prior_noise=0.5]",
                                       "mosse_free [prior_noise=0.5]"}
    assert method_pairs(sorted(labelled["method"].unique())) == [
        ("mosse_free [prior_noise=0.5]", "uniform [prior_noise=0.5]")]


def test_no_label_when_no_factor_varies(tmp_path):
    _job(tmp_path, "a", "uniform", 0.0, "h1", 1.0)
    _job(tmp_path, "b", "mosse_free", 0.0, "h2", 2.0)
    df = gather([tmp_path])
    assert set(label_factors(df)["method"]) == {"uniform", "mosse_free"}


def _config_job(tmp_path, name, digest, value, *, iterations=100, seed=0, rounds=1):
    """A job folder whose job.json holds a config (``iterations`` and ``seed`` in it)."""
    d = tmp_path / name
    d.mkdir()
    (d / "job.json").write_text(json.dumps(
        {"config": {"seed": seed, "solver": {"iterations": iterations}}}))
    pd.DataFrame({
        "dataset": "synthetic", "scenario": "single", "method": "mosse_free", "budget": 0.25,
        "setup": [0, 1], "objective": "objective_1", "objective_index": 0,
        "metric": [value, value + 1], "seed": seed, "rounds": rounds, "iterations": iterations,
        "config_hash": digest,
    }).to_parquet(d / "results.parquet")
    return d


def test_two_seeds_are_labelled_apart_not_paired_setup_by_setup(tmp_path):
    _config_job(tmp_path, "a", "h1", 1.0, seed=0)
    _config_job(tmp_path, "b", "h2", 5.0, seed=1)
    df = gather([tmp_path])
    assert len(df) == 4
    assert set(label_factors(df)["method"]) == {"mosse_free [seed=0]", "mosse_free [seed=1]"}


def test_copies_of_one_computation_in_two_configs_are_kept_once(tmp_path):
    # e.g. the offline rows of two missions that differ only in their rounds
    _config_job(tmp_path, "a", "h1", 1.0)
    _config_job(tmp_path, "b", "h2", 1.0)
    df = gather([tmp_path])
    assert len(df) == 2 and sorted(df["metric"]) == [1.0, 2.0]


def test_rows_that_differ_by_a_key_no_factor_names_are_an_error_naming_the_key(tmp_path):
    _config_job(tmp_path, "a", "h1", 1.0, iterations=100)
    _config_job(tmp_path, "b", "h2", 3.0, iterations=300)
    with pytest.raises(ValueError, match=r"differ in \['solver\.iterations'\].*--factor"):
        gather([tmp_path])
    # naming the column as a factor keeps them apart, labelled
    df = gather([tmp_path], factors=(*FACTORS, "iterations"))
    assert set(label_factors(df, (*FACTORS, "iterations"))["method"]) == {
        "mosse_free [iterations=100]", "mosse_free [iterations=300]"}


def test_collect_with_an_extra_factor_and_an_unknown_one(tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    _config_job(sweep, "a", "h1", 1.0, iterations=100)
    _config_job(sweep, "b", "h2", 3.0, iterations=300)
    collect([sweep], tmp_path / "out", figures=False, factors=["iterations"])
    md = (tmp_path / "out" / "tables.md").read_text()
    assert "mosse_free [iterations=100]" in md and "mosse_free [iterations=300]" in md
    with pytest.raises(ValueError, match=r"factor 'iterationz' is not a column"):
        collect([sweep], tmp_path / "out2", figures=False, factors=["iterationz"])


def test_an_unreadable_results_file_is_left_out_with_a_warning(tmp_path):
    _config_job(tmp_path, "a", "h1", 1.0)
    bad = _config_job(tmp_path, "b", "h2", 1.0, seed=1)
    (bad / "results.parquet").write_bytes(b"PAR1 not really")
    with pytest.warns(UserWarning, match=r"left out .*b/results.parquet: unreadable"):
        df = gather([tmp_path])
    assert set(df["seed"]) == {0}


def test_a_table_without_the_results_columns_is_named(tmp_path):
    d = tmp_path / "job1"
    d.mkdir()
    (d / "job.json").write_text("{}")
    pd.DataFrame({"dataset": ["synthetic"], "x": [1.0]}).to_parquet(d / "results.parquet")
    with pytest.raises(ValueError, match=r"job1/results.parquet is not an ergosense results "
                                         r"table: it has no column \['scenario'"):
        gather([tmp_path])


def test_collect_cli_into_a_path_that_is_a_file_is_one_line_error(tmp_path, capsys):
    from ergosense.cli.collect import main

    _config_job(tmp_path, "a", "h1", 1.0)
    target = tmp_path / "afile"
    target.write_text("x")
    assert main([str(tmp_path / "a"), "--out", str(target), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ergosense-collect: ") and "afile" in err and len(err.splitlines()) == 1


def test_labels_equal_the_row_by_row_join():
    """The labels are ``method [k=v, ...]`` of every varying factor, as joined row by row."""
    df = pd.DataFrame({"method": ["uniform", "mosse_free", "uniform", "mosse_free"],
                       "prior_noise": [0.0, 0.5, float("nan"), 0.5],  # a file without it
                       "one_sensor_at_a_time": [True, False, True, True],
                       "dataset": "synthetic"})
    varying = [f for f in FACTORS if f in df and df[f].nunique() > 1]
    assert len(varying) == 2
    want = [m + " [" + ", ".join(f"{k}={row[k]}" for k in varying) + "]"
            for m, (_, row) in zip(df["method"], df[varying].iterrows(), strict=True)]
    assert label_factors(df)["method"].tolist() == want
    assert want[1] == "mosse_free [prior_noise=0.5, one_sensor_at_a_time=False]"
    assert want[2] == "uniform [prior_noise=nan, one_sensor_at_a_time=True]"
