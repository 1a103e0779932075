"""The method registry: declared specs, function methods, and a plugin from outside the package
that adds a method and a dynamics model and runs through ``es.solve`` and the Hydra app."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest
import torch
from _plugins import skid_plugin

import ergosense as es
from ergosense.methods import registry

MAPS = np.random.default_rng(3).uniform(0.1, 1.0, size=(3, 10, 8))


@pytest.fixture()
def scratch_registry():
    """Methods registered inside a test are removed afterwards."""
    before = dict(registry._METHODS)
    yield
    registry._METHODS.clear()
    registry._METHODS.update(before)


def small_problem():
    teams = [np.ones((2, 3), bool), np.array([[1, 0, 1], [0, 1, 0]], bool)]
    return es.make_problem(MAPS, teams, [0.3, 0.5], K=4, T=12, seeds=[1, 2], dtype=torch.float64)


def test_builtin_names_are_declared_specs():
    names = es.method_names()
    assert names[:3] == ["uniform", "heuristic", "greedy"]
    spec = es.methods.get_method("mosse_systematic_polish")
    assert spec == es.MethodSpec("mosse", "systematic", "free", "equal", True,
                                 description=spec.description)
    assert es.methods.get_method("mosse_free").targets is None


def test_a_declared_spec_equals_the_builtin_it_copies(scratch_registry):
    es.register_method("my_systematic", es.MethodSpec(trajectory="mosse", samples="systematic",
                                                      targets="equal", polish=True))
    p, s = small_problem(), es.SolverSettings(iterations=9)
    mine = es.solve(p, "my_systematic", s)
    ref = es.solve(p, "mosse_systematic_polish", s)
    assert mine.method == "my_systematic"
    assert torch.equal(mine.positions, ref.positions) and torch.equal(mine.samples, ref.samples)


def test_a_function_method(scratch_registry):
    @es.register_method("straight_line")
    def straight_line(problem, settings, context):
        """Stay at the start; measure like uniform."""
        S, M, T = problem.n_setups, problem.max_agents, problem.T
        positions = problem.starts[:, :, None, :].expand(S, M, T, 2).clone()
        from ergosense.sampling.baselines import uniform_samples

        return es.Plan("straight_line", positions, uniform_samples(problem, positions))

    p = small_problem()
    plan = es.solve(p, "straight_line", es.SolverSettings(iterations=1))
    ev = es.evaluate(p, plan.positions, plan.samples)
    assert ev.total_samples.tolist() == p.n_samples.tolist()
    assert "straight_line" in es.method_names()


@pytest.mark.parametrize("spec, match", [
    (es.MethodSpec("plain", "systematic"), "needs trajectory 'mosse'"),
    (es.MethodSpec("plain", "uniform", targets="equal"), "targets apply to trajectory 'mosse'"),
    (es.MethodSpec("teleport", "uniform"), "unknown trajectory 'teleport'"),
    (es.MethodSpec("mosse", "dice"), "unknown samples 'dice'"),
    (es.MethodSpec("mosse", "top_lambda", allocation="most"), "unknown allocation 'most'"),
])
def test_inconsistent_specs_are_rejected_at_registration(spec, match, scratch_registry):
    with pytest.raises(ValueError, match=match):
        es.register_method("broken", spec)
    assert "broken" not in es.method_names()


def test_function_method_must_return_a_plan(scratch_registry):
    es.register_method("nothing", lambda problem, settings, context: None)
    with pytest.raises(TypeError, match="returned NoneType, expected a Plan"):
        es.solve(small_problem(), "nothing", es.SolverSettings(iterations=1))


PLUGIN = ('"""A lab\'s own method and robot, registered from outside ergosense."""\n'
          + skid_plugin("lab_skid") + '''
es.register_method("lab_weighted_systematic", es.MethodSpec(
    trajectory="mosse", samples="systematic", targets="weights", polish=True,
    description="MO-SS-E, targets by w*, systematic rounding, polished"))
''')


@pytest.fixture()
def plugin(tmp_path, monkeypatch):
    (tmp_path / "lab_plugin.py").write_text(textwrap.dedent(PLUGIN))
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_plugin_method_and_dynamics_through_solve(plugin, scratch_registry):
    from ergosense.core import dynamics as dyn_module

    try:
        import lab_plugin  # noqa: F401

        p = es.make_problem(MAPS, np.ones((2, 3), bool), 0.4, K=4, T=10, dynamics="lab_skid")
        plan = es.solve(p, "lab_weighted_systematic", es.SolverSettings(iterations=6))
        steps = torch.linalg.vector_norm(plan.positions.diff(dim=2), dim=-1)
        assert float(steps.max()) <= p.u_max * p.dt * (1 + 1e-6)
        assert int(plan.samples.sum()) == int(p.n_samples[0])
    finally:
        dyn_module._REGISTRY.pop("lab_skid", None)
        sys.modules.pop("lab_plugin", None)


@pytest.mark.slow
def test_plugin_method_and_dynamics_through_the_hydra_app(plugin):
    env = {**os.environ, "ERGOSENSE_PLUGINS": "lab_plugin", "HYDRA_FULL_ERROR": "1",
           "PYTHONPATH": os.pathsep.join([str(plugin), os.environ.get("PYTHONPATH", "")])}
    out = plugin / "run"
    cmd = [sys.executable, "-m", "ergosense", "method=lab_weighted_systematic",
           "problem.dynamics=lab_skid", "setups=2", "iterations=4", "problem.T=8",
           "problem.K=3", "dataset.grid=8", "budget=[0.5]", "progress=false",
           "combine.strategy=equal", f"hydra.run.dir={out}"]
    proc = subprocess.run(cmd, cwd=plugin, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = pd.read_parquet(out / "results.parquet")
    assert set(rows["method"]) == {"lab_weighted_systematic"}
    assert set(rows["dynamics"]) == {"lab_skid"}
    meta = json.loads((out / "job.json").read_text())
    assert "method=lab_weighted_systematic" in meta["overrides"]
    help_text = subprocess.run([sys.executable, "-m", "ergosense", "--help"], cwd=plugin,
                               env=env, capture_output=True, text=True, timeout=300).stdout
    assert "lab_weighted_systematic" in help_text  # the method group lists the plugin's method


@pytest.mark.slow
def test_plugin_method_in_the_workers_of_a_parallel_sweep(plugin):
    """A parallel launcher's workers run the job without importing the app module's top level:
    the job loads the plugins itself, so a plugin's method is known there too."""
    env = {**os.environ, "ERGOSENSE_PLUGINS": "lab_plugin", "HYDRA_FULL_ERROR": "1",
           "PYTHONPATH": os.pathsep.join([str(plugin), os.environ.get("PYTHONPATH", "")])}
    sweep = plugin / "sweep"
    cmd = [sys.executable, "-m", "ergosense", "-m", "method=lab_weighted_systematic,uniform",
           "hydra/launcher=local_parallel", "setups=2", "iterations=4", "problem.T=8",
           "problem.K=3", "dataset.grid=8", "budget=[0.5]", "progress=false",
           "combine.strategy=equal", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.run(cmd, cwd=plugin, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = pd.concat(pd.read_parquet(p) for p in sweep.glob("*/results.parquet"))
    assert set(rows["method"]) == {"lab_weighted_systematic", "uniform"}
