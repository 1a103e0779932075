"""Compiled solves kept on disk (``ergosense.core.artifacts``): keys, sources, build and load."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ergosense.core import artifacts
from ergosense.core.initial import initial_parameters

ROOT = Path(__file__).resolve().parents[1]

# one persisted solve in a fresh process: prints the build/load record and the final iterate
CHILD = r"""
import json, sys, numpy as np, torch
torch.set_num_threads(1)
import ergosense as es
from ergosense.core import compiled as cc
from ergosense.core.initial import initial_parameters
from ergosense.core.losses import make_objective
from ergosense.core.solver import Solver
from ergosense.maps import synthetic_maps
persist = sys.argv[1] == "persist"
p = es.make_problem(synthetic_maps(2, seed=0), np.ones((1, 3), bool), 0.25, K=4, T=12,
                    dtype=torch.float64)
st = es.SolverSettings(iterations=15)
solver = Solver(make_objective(p, st, "plain"), st)
step = cc.CompiledStep(solver.loss_fn, solver.config({"v": st.lr}),
                       options=cc.CompileOptions(persist=persist),
                       compile=sys.argv[1] != "eager")
out = step.run(step.init({"v": initial_parameters(p, st)["v"]}), 15)
print(json.dumps({"artifact": step.artifact, "persisted": step.persisted,
                  "v": out.params["v"].tolist(), "loss": out.loss.tolist(),
                  "iteration": int(out.iteration)}))
"""


def _child(mode: str, cache: Path) -> dict:
    return _run(CHILD, [mode], cache)


def test_cache_root_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("ERGOSENSE_CACHE_DIR", str(tmp_path / "mine"))
    assert artifacts.compiled_dir() == tmp_path / "mine" / "compiled"
    monkeypatch.delenv("ERGOSENSE_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert artifacts.cache_root() == tmp_path / "xdg" / "ergosense"


def test_sources_resolve_to_the_loop_arguments():
    class Data:
        tables = ("a", "b", "c")
        xi = "xi"

    scope = {"leaves": [10, 11, 12], "data": Data(), "limit": 7}
    assert artifacts.resolve("L['leaves'][2]", scope) == 12
    assert artifacts.resolve("L['data'].tables[1]", scope) == "b"
    assert artifacts.resolve("L['data'].xi", scope) == "xi"
    assert artifacts.resolve("L['limit']", scope) == 7
    with pytest.raises(ValueError, match="unexpected graph input source"):
        artifacts.resolve("G['x']", scope)


def test_keys_change_with_the_graph_and_only_with_it():
    a = {"spec": "plain", "leaves": [((2, 3), "torch.float32")]}
    assert artifacts.artifact_key(a) == artifacts.artifact_key(dict(a))
    assert artifacts.artifact_key(a) != artifacts.artifact_key({**a, "spec": "mosse"})
    assert artifacts.artifact_key(a) != artifacts.artifact_key(
        {**a, "leaves": [((3, 3), "torch.float32")]})


def test_objectives_without_decisions_share_one_graph_key_across_scenarios():
    """The trajectory and polish objectives take no relaxed decisions: their graph (and package)
    key drops what only decisions read, so homogeneous, heterogeneous and single-agent cells
    share them; MO-SS-E's keeps it."""
    from ergosense.core.losses import LossSpec
    from ergosense.core.objective import ObjectiveSettings

    def spec(kind, **fields):
        return LossSpec(kind, ObjectiveSettings(), 0.1, **{"ramp_steps": 7, **fields})

    for kind in ("plain", "polish"):
        assert spec(kind, all_open=True).graph_key == spec(kind, exclusive=False).graph_key
        assert spec(kind, temperature=0.5).graph_key == spec(kind).graph_key
    assert spec("mosse", all_open=True).graph_key != spec("mosse").graph_key
    assert spec("mosse", exclusive=False).graph_key != spec("mosse").graph_key
    assert spec("mosse", ramp_steps=3).graph_key == spec("mosse").graph_key
    assert spec("plain").graph_key != spec("polish").graph_key


def test_user_dynamics_and_other_devices_are_not_persisted():
    from ergosense.core.dynamics import Dynamics, SingleIntegrator

    class Mine(Dynamics):
        pass

    assert artifacts.persistable(SingleIntegrator(), torch.device("cpu")) is None
    assert "outside ergosense" in artifacts.persistable(Mine(), torch.device("cpu"))
    assert "CPU only" in artifacts.persistable(SingleIntegrator(), torch.device("meta"))


def test_an_interrupted_write_leaves_no_file(tmp_path):
    target = tmp_path / "x.pt2"

    def fail(path):
        path.write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        artifacts._write_atomic(target, fail)
    assert list(tmp_path.iterdir()) == []


def test_a_corrupt_package_is_deleted_for_a_rebuild(tmp_path):
    package = tmp_path / "k.pt2"
    package.write_bytes(b"not a package")
    package.with_suffix(".json").write_text(json.dumps({"sources": []}))
    info = {}
    assert artifacts._try_load(package, info) is None
    assert "rebuilt_because" in info and not package.exists()
    assert not package.with_suffix(".json").exists()


@pytest.mark.slow
def test_a_package_is_built_once_and_loaded_by_a_fresh_process(tmp_path):
    # the reference: the same driver eagerly (compiled == eager in float64 to 1e-12 is what the
    # parity tests of tests/test_compiled.py show for torch.compile), nothing persisted
    eager = _child("eager", tmp_path)
    assert not eager["persisted"] and not (tmp_path / "compiled").exists()
    built = _child("persist", tmp_path)
    assert built["persisted"] and built["artifact"]["built"]
    loaded = _child("persist", tmp_path)
    assert loaded["persisted"] and not loaded["artifact"]["built"]
    assert loaded["artifact"]["load_s"] < 1.0
    # the package computes what the eager driver computes, in every process
    for run in (built, loaded):
        assert run["iteration"] == eager["iteration"] == 15
        torch.testing.assert_close(torch.tensor(run["v"]), torch.tensor(eager["v"]),
                                   rtol=0, atol=1e-12)
        torch.testing.assert_close(torch.tensor(run["loss"]), torch.tensor(eager["loss"]),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("cache, shapes", [(False, "any"), (True, "any"), (True, "each")])
def test_the_compile_cache_setting_reaches_the_compiled_driver(cache, shapes, monkeypatch):
    import numpy as np

    import ergosense as es
    from ergosense.core import compiled as cc

    seen = {}

    def fake_run(solver, params, lr, options):
        seen["options"] = options
        return solver.solve(params, lr)

    monkeypatch.setattr(cc, "_run_compiled", fake_run)
    p = es.make_problem(np.ones((1, 2, 8, 8)), np.ones((1, 2), bool), 0.25, K=3, T=6)
    es.optimise_plain(p, es.SolverSettings(iterations=2, compile="true", compile_cache=cache,
                                           compile_shapes=shapes))
    assert seen["options"].persist is cache
    assert seen["options"].dynamic is (cache and shapes == "any")
    # auto on a two-step solve: from the any-shape package only (no compile would pay)
    seen.clear()
    es.optimise_plain(p, es.SolverSettings(iterations=2, compile_cache=cache,
                                           compile_shapes=shapes))
    assert ("options" in seen) is (cache and shapes == "any")


def test_auto_with_a_package_cache_compiles_nothing_that_cannot_be_packaged(monkeypatch):
    """A user dynamics' code is not part of a package key: under ``auto`` its solve keeps the
    time rule (a short solve runs eagerly), and ``true`` compiles it in the process."""
    import dataclasses

    import numpy as np

    import ergosense as es
    from ergosense.core import compiled as cc
    from ergosense.core.dynamics import SingleIntegrator

    class Mine(SingleIntegrator):
        pass

    seen = []

    def fake_run(solver, params, lr, options):
        seen.append(options)
        return solver.solve(params, lr)

    monkeypatch.setattr(cc, "_run_compiled", fake_run)
    p = es.make_problem(np.ones((1, 2, 8, 8)), np.ones((1, 2), bool), 0.25, K=3, T=6,
                        dynamics=Mine(u_max=1.0))
    for mode in ("auto", "true"):
        es.optimise_plain(p, es.SolverSettings(iterations=2, compile=mode, compile_cache=True))
    assert seen == [cc.CompileOptions()]  # only "true", as a compile in the process
    cached = es.SolverSettings(iterations=2, compile_cache=True)
    assert not cc.wanted(p, cached)  # the problem-level rule says the same
    assert cc.wanted(dataclasses.replace(p, dynamics=SingleIntegrator(u_max=1.0)), cached)


# one package for every batch and team size: per shape "SxM", the state after 15 steps against
# the same driver run eagerly, and the package's build / load record
ANY_SHAPE_CHILD = r"""
import json, sys, numpy as np, torch
torch.set_num_threads(1)
import ergosense as es
from ergosense.core import compiled as cc
from ergosense.core.initial import initial_parameters
from ergosense.core.losses import make_objective
from ergosense.core.solver import Solver
from ergosense.maps import synthetic_maps
out = []
for shape in sys.argv[1:]:
    S, M = (int(v) for v in shape.split("x"))
    p = es.make_problem(synthetic_maps(S, seed=S), np.ones((M, 3), bool), 0.25, K=4, T=12,
                        dtype=torch.float64)
    st = es.SolverSettings(iterations=15)
    objective = make_objective(p, st, "plain")
    runs = []
    for compile in (False, True):
        step = cc.CompiledStep(objective, Solver(objective, st).config({"v": st.lr}),
                               compile=compile,
                               options=cc.CompileOptions(persist=True, dynamic=True, loop=False))
        runs.append((step, step.run(step.init({"v": initial_parameters(p, st)["v"]}), 15)))
    (_, eager), (step, got) = runs
    out.append({"shape": shape, "artifact": step.artifact, "iteration": int(got.iteration),
                "error": float((step.params(got)["v"] - eager.params["v"]).abs().max())})
print(json.dumps(out))
"""


def _run(code: str, args: list, cache: Path):
    """``code`` run with ``args`` in a fresh process on the cache folder ``cache`` (one thread,
    inductor compiling in-process, so a build does not take the other test worker's core);
    its last line of output, parsed."""
    env = {**os.environ, "ERGOSENSE_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1",
           "TORCHINDUCTOR_COMPILE_THREADS": "1", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_one_package_serves_every_batch_and_team_size(tmp_path):
    """Built once (3 setups of 2 agents), loaded by a fresh process for 5 x 3, 1 x 4 (a batch
    of one: padded to 2) and 4 x 4 (as many setups as agents: padded to 5): one package, and
    in float64 the eager driver's numbers at every shape."""
    built = _run(ANY_SHAPE_CHILD, ["3x2"], tmp_path)
    loaded = _run(ANY_SHAPE_CHILD, ["5x3", "1x4", "4x4"], tmp_path)
    assert built[0]["artifact"]["built"]
    assert not any(r["artifact"]["built"] for r in loaded)
    assert {r["artifact"]["path"] for r in built + loaded} == {built[0]["artifact"]["path"]}
    for r in built + loaded:
        assert r["iteration"] == 15, r
        assert r["error"] <= 1e-12, r


def test_symbolic_axes_are_named_by_layout_not_by_size():
    """A team of 3 agents with 3 sensors: the onboard mask ``(S, M, N)`` and the logits
    ``(S, N + 1, M, T)`` have their agent axis symbolic and only it; single agents keep theirs."""
    import numpy as np

    import ergosense as es
    from ergosense.core import compiled as cc
    from ergosense.core.losses import make_objective
    from ergosense.core.solver import Solver
    from ergosense.core.symbolic import shape_key, symbolic_dims
    from ergosense.maps import synthetic_maps

    for M in (3, 1):
        p = es.make_problem(synthetic_maps(2, seed=0), np.ones((M, 3), bool), 0.25, K=3, T=6)
        st = es.SolverSettings(iterations=2)
        objective = make_objective(p, st, "mosse")
        lr = {"v": st.lr, "z": st.lr_sensing}
        step = cc.CompiledStep(objective, Solver(objective, st).config(lr), compile=False)
        state = step.init(initial_parameters(p, st))
        dims = symbolic_dims(state, step.data)
        agents = "agents" if M > 1 else M
        assert shape_key(step.data.onboard, dims)[0] == ("batch", agents, 3)
        assert shape_key(state.params["z"], dims)[0] == ("batch", 4, agents, 6)
        assert shape_key(state.params["v"], dims)[0] == ("batch", agents, 5, 2)
        assert shape_key(step.data.xi, dims)[0] == ("batch", 3, 3, 3)
        assert shape_key(step.data.metric_weights, dims)[0] == (3, 3)  # shared: no batch


def test_a_package_input_is_given_the_layout_it_was_built_for():
    x = torch.arange(24.0).reshape(2, 3, 4)
    laid = x.transpose(1, 2).contiguous().transpose(1, 2)  # the last two axes swapped in memory
    order = artifacts._order(laid)
    assert order == [0, 2, 1] and artifacts._as_laid_out(laid, order) is laid
    fixed = artifacts._as_laid_out(x, order)
    assert artifacts._order(fixed) == order and torch.equal(fixed, x)
    assert artifacts._as_laid_out(x, [0, 1, 2]) is x
    # a view in the right order but not dense (every other row) is copied too
    rows = torch.arange(48.0).reshape(4, 3, 4)[::2]
    assert artifacts._order(rows) == [0, 1, 2] and not rows.is_contiguous()
    dense = artifacts._as_laid_out(rows, [0, 1, 2])
    assert dense.is_contiguous() and torch.equal(dense, rows)
    assert artifacts._as_laid_out(torch.arange(6.0)[::2], [0]).is_contiguous()
    # size-1 axes carry no layout
    one = torch.zeros(3, 1, 4)
    assert artifacts._as_laid_out(one, [1, 0, 2]) is one


def test_a_source_is_parsed_once_into_the_path_every_call_walks():
    scope = {"data": type("D", (), {"tables": ["a", "b"]})(), "leaves": [10, 11, 12]}
    assert artifacts._parsed("L['data'].tables[1]") == ("data", "tables", 1)
    assert artifacts._follow(scope, artifacts._parsed("L['leaves'][2]")) == 12
