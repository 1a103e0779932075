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
    ("closed_loop.prior_samples=100000",
     r"exact belief matrices \(.* GB: closed_loop.prior_samples"),
    ("closed_loop.belief=reduced_rank closed_loop.n_basis=3000",
     r"reduced-rank belief matrices \(.* GB: closed_loop.n_basis"),
])
def test_a_mission_belief_too_big_is_refused_at_once_naming_what_sizes_it(override, part):
    """The belief's matrices (the exact GP's kernel over a pair's samples, the reduced-rank
    GP's precision) are part of the estimate: a job whose belief could not be allocated fails
    before any solve, naming the settings that size that belief's matrices."""
    cfg = resolved(["experiment=closed_loop", "setups=2", "progress=false", *override.split()])
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=rf"the largest part is {part}"):
        run_cell(cfg)
    assert time.perf_counter() - t0 < 5


def test_the_exact_belief_part_counts_each_element_padded_to_the_ladder():
    from ergosense.belief.groups import padded_count

    offline = memory_parts(resolved(["setups=25"]))
    assert offline["exact belief matrices"] == 0
    small = memory_parts(resolved(["experiment=closed_loop", "budget=[0.1]"]))
    big = memory_parts(resolved(["experiment=closed_loop", "budget=[0.5]"]))
    # single agent, T = 100: 10 and 50 samples per element, all on one sensor (the worst case)
    per_pair = 8 * 3  # float64, BELIEF_MATRICES
    assert small["exact belief matrices"] == 25 * padded_count(10) ** 2 * per_pair
    assert big["exact belief matrices"] == 25 * padded_count(50) ** 2 * per_pair
    both = memory_parts(resolved(["experiment=closed_loop", "budget=[0.5]",
                                  "problem.one_sensor_at_a_time=false"]))
    assert both["exact belief matrices"] == 3 * big["exact belief matrices"]  # every sensor
    # the preset at 200 heterogeneous setups stays far from a laptop's memory (measured peak of
    # the belief update there ~0.7 GB)
    cell = memory_parts(resolved(["experiment=closed_loop", "scenario=heterogeneous",
                                  "setups=200"]))
    assert 0.7e9 < cell["exact belief matrices"] < 2e9
