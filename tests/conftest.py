"""Shared pytest configuration: keep torch on one thread (the test machines are shared), keep
compiled packages out of the user's cache folder, and the finished jobs several
experiment-layer test modules read."""

import os
import tempfile

import pandas as pd
import pytest
import torch

torch.set_num_threads(1)
# a persisted compiled solve (CompileOptions.persist) never lands in ~/.cache from the tests
os.environ.setdefault("ERGOSENSE_CACHE_DIR", tempfile.mkdtemp(prefix="ergosense-cache-"))


@pytest.fixture(scope="session")
def jobs(tmp_path_factory):
    """Two finished jobs of one (synthetic, heterogeneous) cell sharing a cache."""
    from _jobs import job_cfg

    from ergosense.experiment import io
    from ergosense.experiment.job import run_job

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
