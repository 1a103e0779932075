"""The compiled driver (``ergosense.core.compiled``) against the eager solver.

Both drive the same step (``ergosense.core.step.step``) on the same objective
(``ergosense.core.losses``); compiled and eager agree to float64 round-off. A compile costs
~5-30 s per graph (one per objective kind, settings and shape, shared by every test of this
process through the driver's cache), so the broad parity sweeps are marked ``slow``. Every
built-in method, float32 and the shape tests go through inductor (the default backend); the
dynamics, user-dynamics and feature sweeps trace the same driver through dynamo and AOT autograd
without inductor's code generation (``aot_eager``, fixture ``traced_only``): the graph they check
is the one the driver builds, at about half the compile time.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
import types
import warnings

import numpy as np
import pytest
import torch
from _plugins import skid_plugin

import ergosense as es
import ergosense.core.compiled as cc
from ergosense import ObjectiveSettings, SolverSettings, make_problem, optimise_mosse
from ergosense.core.initial import initial_parameters
from ergosense.core.optimise import mosse_loss, plain_loss
from ergosense.core.solver import Solver
from ergosense.maps import synthetic_maps

T, K = 20, 4
ITERATIONS = 40
# torch's compiler itself uses a deprecated torch.jit API
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated")


def _teams(seed=3):
    rng = np.random.default_rng(seed)
    teams = [rng.uniform(size=(m, 3)) < 0.6 for m in (1, 3, 2)]
    for t in teams:  # every agent one sensor at least, every sensor on some agent
        t[np.arange(len(t)), rng.integers(0, 3, len(t))] = True
        t[0] = True
    return teams


def _problem(S=3, teams=None, dtype=torch.float64, seed=1, **kw):
    maps = synthetic_maps(S, 3, 16, seed=seed)
    teams = _teams() if teams is None else teams
    return make_problem(maps, teams, 0.25, K=K, T=T, dtype=dtype, **kw)


def _settings(iterations=ITERATIONS, compile="false", **objective):
    return SolverSettings(iterations=iterations, compile=compile, grouped=False,
                          objective=ObjectiveSettings(**objective))


def _shared_settings(**solver):
    """The settings of the inductor parity tests: one set, so that they share their graphs
    (binarisation on, which a graph bakes in; ``log_every`` is not in a graph)."""
    return dataclasses.replace(_settings(binarise=0.2), **solver)


@pytest.fixture
def traced_only(monkeypatch):
    """``torch.compile`` through dynamo and AOT autograd, without inductor (module docstring)."""
    real = torch.compile

    def compile_(fn, *, fullgraph=True, dynamic=None, options=None):
        return real(fn, fullgraph=fullgraph, dynamic=dynamic, backend="aot_eager")

    monkeypatch.setattr(torch, "compile", compile_)
    cc.reset_caches()
    yield
    cc.reset_caches()


def _graphs() -> int:
    import torch._dynamo.utils

    return int(torch._dynamo.utils.counters["stats"]["unique_graphs"])


def _strict():
    """A context in which the driver's fallback warning is an error."""
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.filterwarnings("error", message="compiled step not used")
    return ctx


def _plans_close(a, b, atol=1e-12):
    for name in ("positions", "parameters", "relaxed", "logits"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            torch.testing.assert_close(x, y, atol=atol, rtol=0, msg=name)
    assert torch.equal(a.samples, b.samples)
    for rec in ("record", "polish_record"):
        x, y = getattr(a, rec), getattr(b, rec)
        assert (x is None) == (y is None), rec
        if x is not None:
            assert x.iterations == y.iterations
            for k, v in x.per_setup().items():
                np.testing.assert_allclose(v, y.per_setup()[k], rtol=1e-10, atol=atol,
                                           err_msg=f"{rec}.{k}")
            np.testing.assert_allclose(x.history, y.history, rtol=1e-10, atol=atol)


def _eager_and_compiled(problem, method, settings):
    eager = es.solve(problem, method, dataclasses.replace(settings, compile="false"))
    ctx = _strict()
    try:
        compiled = es.solve(problem, method, dataclasses.replace(settings, compile="true"))
    finally:
        ctx.__exit__(None, None, None)
    return eager, compiled


# ------------------------------------------------------------------- compiled == eager
def test_compiled_solve_equals_eager_float64_and_one_graph_serves_every_problem_of_a_shape():
    """MO-SS-E with per-sensor targets, the decision-entropy ramp, padded agents and the polish
    pass, and a plain trajectory: compiled equals eager to float64 round-off. Another problem of
    the same shapes, and another iteration count (so another entropy ramp), compile nothing
    new, and no process-wide dynamo setting changes."""
    cfg = torch._dynamo.config
    limit = cfg.recompile_limit
    problem = _problem()
    settings = _shared_settings(log_every=7)
    for method in ("mosse_systematic_polish", "uniform"):
        eager, compiled = _eager_and_compiled(problem, method, settings)
        _plans_close(eager, compiled)
    assert cfg.recompile_limit == limit
    before = _graphs()
    other = _problem(seed=7)
    eager, compiled = _eager_and_compiled(other, "mosse_systematic_polish", settings)
    _plans_close(eager, compiled)
    steps = compiled.record.iterations
    longer = dataclasses.replace(settings, iterations=settings.iterations + 5)
    eager, compiled = _eager_and_compiled(other, "mosse_systematic_polish", longer)
    _plans_close(eager, compiled)
    assert compiled.record.iterations > steps
    assert _graphs() == before


# --------------------------------------------------------------- the rule: when it applies
def test_a_user_loss_and_a_user_stopping_rule_fall_back_with_one_stated_reason():
    problem = _problem()
    settings = _settings(iterations=5, compile="true")
    v0 = initial_parameters(problem, settings)["v"]
    objective = plain_loss(problem, settings)

    def user_loss(params, iteration):
        return objective(params, iteration)

    def never(loss, iteration):  # a stopping rule the compiled step does not know
        return torch.zeros_like(loss, dtype=torch.bool)

    cc.reset_caches()
    with pytest.warns(UserWarning, match="not an ergosense Objective"):
        got = cc.minimise(Solver(user_loss, settings), {"v": v0}, {"v": settings.lr})
    want = Solver(objective, settings).solve({"v": v0}, {"v": settings.lr})
    assert torch.equal(got.params["v"], want.params["v"])
    with pytest.warns(UserWarning, match="stopping rule"):
        got = cc.minimise(Solver(objective, settings, stopping=[never]), {"v": v0},
                          {"v": settings.lr})
    assert torch.equal(got.params["v"], want.params["v"])
    assert cc.unsupported(Solver(objective, settings)) is None
    assert cc.unsupported(Solver(objective, settings, stopping=[es.Plateau(3)])) is None


def test_a_failing_compile_falls_back_once_and_is_not_retried(monkeypatch):
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        raise RuntimeError("no compiler here")

    monkeypatch.setattr(cc, "loop_fn", broken)
    monkeypatch.setattr(cc, "chunk_fn", broken)
    cc.reset_caches()
    problem = _problem()
    settings = _settings(iterations=5, compile="true")
    v0 = initial_parameters(problem, settings)["v"]
    solver = Solver(plain_loss(problem, settings), settings)
    with pytest.warns(UserWarning, match="no compiler here"):
        got = cc.minimise(solver, {"v": v0}, {"v": settings.lr})
    assert len(calls) == 2  # the while_loop step, then one call per iteration
    want = solver.solve({"v": v0}, {"v": settings.lr})
    assert torch.equal(got.params["v"], want.params["v"])
    cc.minimise(solver, {"v": v0}, {"v": settings.lr})
    assert len(calls) == 2  # not tried again
    cc.reset_caches()


def test_a_compile_failing_at_its_first_call_starts_the_callbacks_once(monkeypatch):
    """torch.compile compiles lazily: a failure surfaces in the first call of the step, and the
    eager fallback then runs; a progress callback must hear of one run, not of each try."""
    def compiles_lazily(*args, **kwargs):
        def first_call(*a, **k):
            raise RuntimeError("inductor failed")
        return first_call

    monkeypatch.setattr(cc, "loop_fn", compiles_lazily)
    monkeypatch.setattr(cc, "chunk_fn", compiles_lazily)
    monkeypatch.setattr(cc.torch, "compile", lambda fn, **kw: fn)
    cc.reset_caches()
    events = _Recorder()
    problem = _problem()
    settings = _settings(iterations=3, compile="true")
    v0 = initial_parameters(problem, settings)["v"]
    with pytest.warns(UserWarning, match="compiling failed"):
        cc.minimise(Solver(plain_loss(problem, settings), settings, callbacks=[events]),
                    {"v": v0}, {"v": settings.lr})
    assert [e[0] for e in events.events] == ["start", "step", "step", "step", "end"]
    cc.reset_caches()


def test_modes():
    problem = _problem()
    assert not cc.wanted(problem, _settings(), "false")
    assert cc.wanted(problem, _settings(), "true")
    assert cc.wanted(problem, _settings(), "on") and not cc.wanted(problem, _settings(), False)
    assert not cc.wanted(problem, _settings())  # these tests' settings say false
    assert SolverSettings().compile == "auto" and SolverSettings(compile=True).compile == "true"
    with pytest.raises(ValueError, match="compile must be one of .*'sometimes'"):
        cc.wanted(problem, _settings(), "sometimes")
    with pytest.raises(ValueError, match="compile must be one of"):
        SolverSettings(compile="sometimes")
    assert cc.bucket_size(1) == 1 and cc.bucket_size(5) == 8 and cc.bucket_size(7) == 8
    assert cc.bucket_size(201) == 256 and cc.bucket_size(257) == 300


def test_auto_compiles_a_solve_whose_eager_time_pays_for_the_compile():
    tiny, big = _problem(S=1, teams=[np.ones((1, 3), bool)]), _problem(S=3)
    short, long = _settings(iterations=300), _settings(iterations=200000)
    assert cc.estimated_eager_seconds(tiny, short) < cc.AUTO_COMPILE_SECONDS
    assert cc.estimated_eager_seconds(big, short) > cc.estimated_eager_seconds(tiny, short)
    assert not cc.wanted(tiny, short, "auto")
    assert cc.wanted(tiny, long, "auto")  # one long solve pays for a compile
    # the choice depends on this solve alone: the same answer however often it is asked
    assert [cc.wanted(tiny, short, "auto") for _ in range(200)] == [False] * 200
    per_point = cc.EAGER_POINT_SECONDS * short.iterations
    points = math.ceil(cc.AUTO_COMPILE_SECONDS / per_point)
    wide = types.SimpleNamespace(n_setups=math.ceil(points / (tiny.max_agents * tiny.T)),
                                 max_agents=tiny.max_agents, T=tiny.T)
    assert cc.wanted(wide, short, "auto")


def test_auto_runs_every_solve_from_an_any_shape_package_and_never_asks_the_disk(
        tmp_path, monkeypatch):
    tiny = _problem(S=1, teams=[np.ones((1, 3), bool)])
    cached = dataclasses.replace(_settings(iterations=300), compile_cache=True)
    assert cached.compile_shapes == "any"
    assert cc.wanted(tiny, cached, "auto")  # a package serving every shape: always worth it
    each = dataclasses.replace(cached, compile_shapes="each")
    assert not cc.wanted(tiny, each, "auto")  # a build per shape: the time rule
    assert not cc.wanted(tiny, cached, "false")
    # the same answer whether or not any package exists on disk
    monkeypatch.setenv("ERGOSENSE_CACHE_DIR", str(tmp_path / "empty"))
    assert cc.wanted(tiny, cached, "auto")
    with pytest.raises(ValueError, match="compile_shapes must be one of .*'every'"):
        SolverSettings(compile_shapes="every")
    options = {"any": cc.options_for(cached), "each": cc.options_for(each)}
    assert options["any"].dynamic and options["any"].persist and not options["any"].loop
    assert options["each"].loop and options["each"].persist and not options["each"].dynamic
    assert cc.options_for(_settings()) == cc.CompileOptions()


def test_the_graph_cache_is_bounded_and_resettable():
    cache = cc._Bounded(2)
    for k in "abc":
        cache.put(k, k.upper())
    assert list(cache) == ["b", "c"] and cache.get_recent("a") is None
    assert cache.get_recent("b") == "B" and list(cache) == ["c", "b"]  # b used last
    assert len(cc._COMPILED) <= cc.CACHE_SIZE
    cc._COMPILED.put("probe", None)
    cc.reset_caches()
    assert len(cc._COMPILED) == len(cc._FAILED) == len(cc._WARNED) == 0


def test_the_uncompiled_driver_with_chunks_equals_the_solver_bitwise():
    """``CompiledStep(compile=False)`` runs the driver (segments, padding rows, chunked calls
    with masked surplus steps) eagerly: the very numbers of the Solver."""
    problem = _problem()
    settings = _settings(iterations=11, binarise=0.3)
    init = initial_parameters(problem, settings)
    objective = mosse_loss(problem, settings, None)
    solver = Solver(objective, settings)
    lr = {"v": settings.lr, "z": settings.lr_sensing}
    want = solver.solve(dict(init), lr)
    step = cc.CompiledStep(objective, solver.config(lr), compile=False, rows=5,
                           options=cc.CompileOptions(loop=False, chunk=4))
    state = step.run(step.init(init), settings.iterations)
    assert int(state.iteration) == settings.iterations
    got = step.params(state)
    for k in want.params:
        torch.testing.assert_close(got[k], want.params[k], atol=1e-14, rtol=0)


class _Recorder:
    def __init__(self):
        self.events = []

    def on_start(self, state, total):
        self.events.append(("start", state.iteration, total))

    def on_step(self, state):
        self.events.append(("step", state.iteration))

    def on_end(self, state):
        self.events.append(("end", state.iteration))


# ------------------------------------------------------------------ broad parity (slow)
@pytest.mark.slow
def test_every_built_in_method_compiled_equals_eager_float64():
    problem = _problem()
    settings = _shared_settings()
    for method in es.method_names():
        eager, compiled = _eager_and_compiled(problem, method, settings)
        _plans_close(eager, compiled)


@pytest.mark.slow
@pytest.mark.parametrize("build", [{"dynamics": "double_integrator"},
                                   {"dynamics": "unicycle"}], ids=["double", "unicycle"])
def test_dynamics_compiled_equal_eager_float64(build, traced_only):
    problem = _problem(**build)
    settings = _settings(control_weight=0.1)
    for method in ("mosse_systematic_polish", "uniform"):
        eager, compiled = _eager_and_compiled(problem, method, settings)
        _plans_close(eager, compiled)


SKID = skid_plugin("lab_skid_compiled")


@pytest.mark.slow
def test_a_registered_user_dynamics_compiles_and_equals_eager(tmp_path, monkeypatch, traced_only):
    """The registered user dynamics of ``tests/test_registry.py`` compiles (no fallback)."""
    (tmp_path / "lab_skid_plugin.py").write_text(textwrap.dedent(SKID))
    monkeypatch.syspath_prepend(str(tmp_path))
    import lab_skid_plugin  # noqa: F401

    problem = _problem(dynamics="lab_skid_compiled")
    for method in ("mosse_systematic_polish", "uniform"):
        eager, compiled = _eager_and_compiled(problem, method, _settings())
        _plans_close(eager, compiled)


@pytest.mark.slow
@pytest.mark.parametrize("feature", ["pooled", "several sensors at once", "past", "plateau"])
def test_compiled_features_equal_eager_float64(feature, traced_only):
    problem, settings = _problem(), _settings()
    if feature == "pooled":
        settings = _settings(normalisation="pooled")
    elif feature == "several sensors at once":
        problem = _problem(one_sensor_at_a_time=False)
    elif feature == "past":
        from ergosense.core.problem import PastStatistics

        g = torch.Generator().manual_seed(0)
        past = PastStatistics(raw=0.05 * torch.rand(3, 4, K, K, dtype=torch.float64,
                                                    generator=g),
                              totals=torch.tensor([[2.0, 1.0, 3.0, 10.0]] * 3,
                                                  dtype=torch.float64))
        problem = dataclasses.replace(problem, past=past).with_counts([5, 0, 3])
    else:
        settings = dataclasses.replace(settings, stop_patience=3, stop_tolerance=0.05)
    eager, compiled = _eager_and_compiled(problem, "mosse_free", settings)
    _plans_close(eager, compiled)
    if feature == "plateau":
        assert (compiled.record.stopped_at >= 0).all()
        assert compiled.record.iterations < ITERATIONS  # every setup stopped: early end


@pytest.mark.slow
def test_compiled_divergence_guard_and_callbacks_equal_the_solver():
    """A setup made non-finite mid-run goes back to its previous iterate, is held and flagged,
    in the compiled step as in the eager one; callbacks and history see the same run."""
    problem = _problem()
    settings = _shared_settings(log_every=10)
    objective = mosse_loss(problem, settings, None)
    lr = {"v": settings.lr, "z": settings.lr_sensing}
    init = initial_parameters(problem, settings)
    solver = Solver(objective, settings)
    eager = solver.init(dict(init), lr)
    solver.run(eager, 5)
    step = cc.CompiledStep(objective, solver.config(lr))
    state = step.run(step.init(init), 5)
    poked = []
    for st in (eager.step, state):
        v = st.params["v"].clone()
        v[1, 0, 3, 0] = float("nan")
        poked.append(st._replace(params={**st.params, "v": v}))
    eager.step = poked[0]
    solver.run(eager, 4)
    state = step.run(poked[1], 4)
    assert eager.diverged.tolist() == state.diverged.tolist() == [False, True, False]
    assert eager.diverged_at.tolist() == state.diverged_at.tolist() == [-1, 5, -1]
    # the loop carries neither Adam's step counts nor the held flags: both restored after it
    assert state.stopped.tolist() == eager.step.stopped.tolist() == [False] * 3
    for k in init:
        torch.testing.assert_close(state.params[k], eager.params[k], atol=1e-12, rtol=0)
        assert float(state.adam_steps[k]) == float(eager.step.adam_steps[k]) == 9.0
    assert torch.isfinite(state.params["v"]).all()
    records = []
    for mode in ("false", "true"):
        rec = _Recorder()
        traj = optimise_mosse(problem, dataclasses.replace(settings, compile=mode),
                              callbacks=[rec])
        records.append((traj.record, rec.events))
    (a, a_events), (b, b_events) = records
    assert a_events == b_events and len(a_events) == ITERATIONS + 2
    assert a.history.shape == b.history.shape == (ITERATIONS // 10, 3)
    np.testing.assert_allclose(a.history, b.history, rtol=1e-12)


@pytest.mark.slow
def test_compiled_float32_after_300_steps_and_a_second_batch_size_in_the_bucket():
    settings = SolverSettings(grouped=False)  # 300 iterations
    options = cc.CompileOptions(bucket=True)
    counts = []
    for S in (5, 7):  # both padded to 8 rows: one graph
        problem = _problem(S=S, teams=[np.ones((2, 3), bool)], dtype=torch.float32)
        objective = mosse_loss(problem, settings, None)
        init = initial_parameters(problem, settings)
        lr = {"v": settings.lr, "z": settings.lr_sensing}
        want = Solver(objective, settings).solve(dict(init), lr)
        ctx = _strict()
        try:
            got = cc.minimise(Solver(objective, settings), dict(init), lr, mode="true",
                              options=options)
        finally:
            ctx.__exit__(None, None, None)
        counts.append(_graphs())
        np.testing.assert_allclose(got.loss, want.loss, rtol=1e-4)
        torch.testing.assert_close(got.params["v"], want.params["v"], atol=5e-3, rtol=0)
    assert counts[1] == counts[0]


@pytest.mark.parametrize("kind", ["plain", "mosse"])
def test_each_kind_is_compiled_and_packaged_with_its_inductor_settings(kind, monkeypatch,
                                                                       tmp_path):
    """``torch.compile`` and a package build both get the kind's inductor settings
    (``compile_options.KIND_INDUCTOR_CONFIGS``)."""
    import ergosense.core.artifacts as artifacts
    from ergosense.core.losses import make_objective

    problem = _problem(S=2, teams=[np.ones((1, 3), bool)] * 2)
    settings = _settings(iterations=3)
    solver = Solver(make_objective(problem, settings, kind), settings)
    lr = {"v": settings.lr, "z": settings.lr_sensing} if kind == "mosse" else {"v": settings.lr}
    params = initial_parameters(problem, settings)
    params = {k: params[k] for k in lr}
    expected = cc.inductor_configs(kind)
    assert (expected == {"realize_reads_threshold": 1}) is (kind == "mosse")
    seen = {}

    def compile_(fn, **kw):
        seen["compile"] = dict(kw.get("options") or {})

        def stop(*args, **kwargs):
            raise RuntimeError("stop after the compile's settings")

        return stop

    def build(fn, args, scope, package, inductor=None, dims=None):
        seen["build"] = dict(inductor or {})
        raise RuntimeError("stop after the build's settings")

    monkeypatch.setattr(torch, "compile", compile_)
    monkeypatch.setattr(artifacts, "build", build)
    monkeypatch.setenv("ERGOSENSE_CACHE_DIR", str(tmp_path))
    cc.reset_caches()
    try:
        for options in (cc.CompileOptions(), cc.CompileOptions(persist=True)):
            step = cc.CompiledStep(solver.loss_fn, solver.config(lr), options=options)
            with pytest.raises(RuntimeError, match="stop after"):
                step.run(step.init(params), 1)
    finally:
        cc.reset_caches()
    assert {k: seen["compile"][k] for k in expected} == expected
    assert "realize_reads_threshold" in seen["compile"] or not expected
    assert seen["build"] == expected
