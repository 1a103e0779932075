"""Collecting a study whose jobs differ only by a factor (prior noise, simultaneous sensing)."""

import pandas as pd

from ergosense.report.collect import gather, label_factors, method_pairs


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
