"""A job's peak memory is estimated before allocating; a request far above the machine fails at
once with the estimate."""

from __future__ import annotations

import time

import pytest
from _config import resolved

from ergosense.experiment.memory import (
    available_bytes,
    estimate_bytes,
    memory_estimate,
    memory_parts,
)
from ergosense.experiment.runner import run_cell


def test_a_huge_request_fails_at_once_with_the_estimate():
    cfg = resolved(["setups=100000", "problem.T=5000", "progress=false"])
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"this job needs about \d+\.\d GB \(estimate\), more "
                                         r"than the .* GB available on this machine"):
        run_cell(cfg)
    assert time.perf_counter() - t0 < 5  # before any setup is drawn


def test_an_explicit_limit_is_honoured_and_named():
    cfg = resolved(["setups=2", "iterations=1", "problem.T=8", "dataset.grid=8",
                    "memory_limit_gb=0.01", "progress=false"])
    with pytest.raises(ValueError, match="more than the 0.0 GB memory_limit_gb"):
        run_cell(cfg)


def test_the_estimate_grows_with_the_job_and_is_plausible():
    small = memory_estimate(resolved(["setups=25", "scenario=heterogeneous"]))
    big = memory_estimate(resolved(["setups=200", "scenario=heterogeneous"]))
    longer = memory_estimate(resolved(["setups=200", "scenario=heterogeneous", "problem.T=400"]))
    assert 4e8 < small < big < longer
    assert big < 1.5e9  # measured peak of that cell: ~0.74 GB
    assert estimate_bytes(setups=1, budgets=1, max_team=1, mean_team=1, T=10, N=3,
                          grid_cells=64, chunk_points=50000) > 4e8
    assert available_bytes() is None or available_bytes() > 0


@pytest.mark.parametrize("override, part", [
    ("closed_loop.prior_samples=100000", "closed_loop.prior_samples"),
    ("closed_loop.belief=reduced_rank closed_loop.n_basis=3000", "n_basis"),
])
def test_a_mission_belief_too_big_is_refused_at_once_naming_what_sizes_it(override, part):
    """The belief's per-pair matrices (the exact GP's kernel over every sample of a pair, the
    reduced-rank GP's precision) are part of the estimate: a job whose belief could not be
    allocated fails before any solve, naming the settings that size it."""
    cfg = resolved(["experiment=closed_loop", "setups=2", "progress=false", *override.split()])
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=rf"the largest part is belief matrices .*{part}"):
        run_cell(cfg)
    assert time.perf_counter() - t0 < 5


def test_the_belief_part_is_zero_offline_and_grows_with_the_samples():
    offline = memory_parts(resolved(["setups=25"]))
    assert offline["belief matrices"] == 0
    small = memory_parts(resolved(["experiment=closed_loop", "budget=[0.1]"]))
    big = memory_parts(resolved(["experiment=closed_loop", "budget=[0.5]"]))
    # n = ceil(b T) x team (single agent, T = 100): 10 and 50 samples per pair
    assert big["belief matrices"] == pytest.approx(25 * small["belief matrices"])
