"""``ergosense warmup``: the run its overrides describe, reduced to building its packages."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ergosense.cli.warmup import WARMUP_OVERRIDES, warmup_argv


def test_the_warmup_command_line_is_the_run_reduced_to_its_builds(tmp_path):
    argv = ["-m", "experiment=quick", "iterations=300", "method.polish_iterations=100",
            "hydra.sweep.dir=/elsewhere", "+cache_dir=/mine", "setups=3"]
    out = warmup_argv(argv, tmp_path)
    assert out[:3] == ["-m", "experiment=quick", "setups=3"]  # the run's own overrides kept
    assert out[3:3 + len(WARMUP_OVERRIDES)] == list(WARMUP_OVERRIDES)
    assert "solver.compile_cache=true" in out and "iterations=2" in out
    assert not any(a.endswith("/elsewhere") or a.endswith("/mine") for a in out)
    folders = [a.split("=", 1) for a in out[3 + len(WARMUP_OVERRIDES):]]
    assert {k for k, _ in folders} == {"hydra.run.dir", "hydra.sweep.dir", "cache_dir"}
    assert all(Path(v).is_relative_to(tmp_path) for _, v in folders)


# a plugin standing in for the package builder: it records what it was asked to build and fails
# (the solve then runs eagerly), so the command's plumbing is checked without a minute's build
FAKE_BUILD = """
import json, os
from ergosense.core import artifacts

def build(fn, args, scope, package, inductor=None, dims=None):
    with open(os.environ["FAKE_BUILD_LOG"], "a") as f:
        f.write(json.dumps({"key": package.stem, "dims": sorted(
            {n for _, d in (dims or {}).values() for n in d.values()})}) + "\\n")
    raise RuntimeError("no build in this test")

artifacts.build = build
"""


@pytest.mark.slow
def test_warmup_asks_for_every_package_of_the_run_and_writes_nothing_else(tmp_path):
    (tmp_path / "fake_build.py").write_text(textwrap.dedent(FAKE_BUILD))
    work = tmp_path / "work"
    work.mkdir()
    log = tmp_path / "builds.jsonl"
    env = dict(os.environ, ERGOSENSE_PLUGINS="fake_build", FAKE_BUILD_LOG=str(log),
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
               ERGOSENSE_CACHE_DIR=str(tmp_path / "cache"), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "ergosense", "warmup", "setups=2", "problem.T=8",
           "problem.K=3", "dataset.grid=8", "budget=0.5", "scenario=homogeneous",
           "team_sizes=[2,3]", "method=mosse_systematic_polish", "closed_loop.enabled=true",
           "closed_loop.rounds=2", "closed_loop.controls=[]", "closed_loop.replan_iterations=50"]
    run = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    builds = [json.loads(line) for line in log.read_text().splitlines()]
    # one any-shape package per solve kind and horizon: round 0 the trajectory, MO-SS-E and
    # the polish; round 1, warm-started from round 0's plan, MO-SS-E and its polish over the
    # rest of the horizon (the polish too, whatever the run's own replan_iterations)
    assert len({b["key"] for b in builds}) == 3 + 2, builds
    assert all(b["dims"] == ["agents", "batch"] for b in builds), builds
    assert list(work.iterdir()) == []  # no outputs, multirun or job folder left behind
