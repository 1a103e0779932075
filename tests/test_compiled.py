"""The compiled optimiser step (``ergosense.core.compiled``) against the eager engine.

The step's mathematics is checked without compiling (``compile=False`` runs the same function
eagerly, in float64, for every objective feature); a few cases are compiled (one graph per
shape and settings, ~5-15 s each), and the slow ones are marked ``slow``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import warnings

import numpy as np
import pytest
import torch

import ergosense.core.compiled as cc
import ergosense.methods as methods
from ergosense import (
    ObjectiveSettings,
    SolverSettings,
    make_problem,
    optimise_mosse,
    optimise_plain,
)
from ergosense.core.optimise import mosse_loss
from ergosense.core.solver import Solver
from ergosense.maps import synthetic_maps

T, K = 20, 4
ITERATIONS = 60
# torch's compiler itself uses a deprecated torch.jit API
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated")


def _problem(S=3, teams=None, dtype=torch.float64, seed=1, **kw):
    maps = synthetic_maps(S, 3, 16, seed=seed)
    teams = np.ones((1, 3), dtype=bool) if teams is None else teams
    return make_problem(maps, teams, 0.25, K=K, T=T, dtype=dtype, **kw)


def _settings(iterations=ITERATIONS, **objective):
    return SolverSettings(iterations=iterations, compile="false",
                          objective=ObjectiveSettings(**objective))


def _engine(problem, settings, kind, targets=None):
    """The eager engine's parameters: ``{"v": (S, M, T-1, C), "z": (S, N + 1, M, T)}``."""
    flat = dataclasses.replace(settings, grouped=False)
    if kind == "plain":
        t = optimise_plain(problem, flat)
        return {"v": t.parameters}, t
    t = optimise_mosse(problem, flat, targets=targets)
    return {"v": t.parameters, "z": t.logits.permute(0, 3, 1, 2)}, t


def _step(problem, settings, kind, targets=None, compile=False, **options):
    init = cc.initial_parameters(problem, settings)
    if kind == "plain":
        init = {"v": init["v"]}
    step = cc.CompiledStep(problem, settings, kind, targets=targets, compile=compile,
                           options=cc.CompileOptions(**options))
    return step, step.init(init)


def _assert_params_close(got, want, atol):
    for k in want:
        assert got[k].shape == want[k].shape
        torch.testing.assert_close(got[k], want[k], atol=atol, rtol=0)


def _graphs() -> int:
    import torch._dynamo.utils

    return int(torch._dynamo.utils.counters["stats"]["unique_graphs"])


# ------------------------------------------------------------------- the step's mathematics
FEATURES = {
    "default": ({}, {}),
    "binarise ramp": ({"binarise": 0.5}, {}),
    "pooled normalisation": ({"normalisation": "pooled"}, {}),
    "control term": ({"control_weight": 0.3}, {}),
    "weights": ({"beta": 0.01, "budget_weight": 3.0, "boundary_weight": 50.0}, {}),
    "several sensors at once": ({}, {"one_sensor_at_a_time": False}),
    "double integrator": ({"control_weight": 0.1}, {"dynamics": "double_integrator"}),
    "unicycle": ({}, {"dynamics": "unicycle"}),
}


@pytest.mark.parametrize("feature", list(FEATURES))
@pytest.mark.parametrize("kind", ["plain", "mosse"])
def test_eager_step_equals_engine_float64(kind, feature):
    objective, build = FEATURES[feature]
    problem = _problem(**build)
    settings = _settings(**objective)
    want, _ = _engine(problem, settings, kind)
    step, state = _step(problem, settings, kind)
    state = step.run(state, ITERATIONS)
    assert int(state.it) == ITERATIONS
    _assert_params_close(step.params(state), want, atol=1e-12)


def test_eager_step_equals_engine_with_targets_temperature_and_padded_agents():
    rng = np.random.default_rng(3)
    teams = [rng.uniform(size=(m, 3)) < 0.6 for m in (1, 2, 3)]
    for t in teams:  # every agent one sensor at least, every sensor on some agent
        t[np.arange(len(t)), rng.integers(0, 3, len(t))] = True
        t[0] = True
    problem = _problem(teams=teams)
    settings = dataclasses.replace(_settings(binarise=0.2), temperature=0.7)
    targets = methods.sensor_targets(problem, "equal")
    for kind in ("plain", "mosse"):
        want, _ = _engine(problem, settings, kind, targets=targets)
        step, state = _step(problem, settings, kind, targets=targets)
        state = step.run(state, ITERATIONS)
        _assert_params_close(step.params(state), want, atol=1e-12)


def test_eager_step_equals_engine_with_past_statistics_and_no_samples_left():
    from ergosense.core.problem import PastStatistics

    base = _problem()
    g = torch.Generator().manual_seed(0)
    past = PastStatistics(raw=0.05 * torch.rand(3, 4, K, K, dtype=torch.float64, generator=g),
                          totals=torch.tensor([[2.0, 1.0, 3.0, 10.0]] * 3, dtype=torch.float64))
    problem = dataclasses.replace(base, past=past).with_counts([5, 0, 3])
    settings = _settings()
    for kind in ("plain", "mosse"):
        want, _ = _engine(problem, settings, kind)
        step, state = _step(problem, settings, kind)
        state = step.run(state, ITERATIONS)
        _assert_params_close(step.params(state), want, atol=1e-12)


def test_chunked_calls_mask_the_surplus_iterations():
    problem = _problem()
    settings = _settings(iterations=7)
    want, _ = _engine(problem, settings, "mosse")
    step, state = _step(problem, settings, "mosse", loop=False, chunk=3)
    state = step.run(state, 7)  # calls of 3 + 3 + 3, the last two iterations masked
    assert int(state.it) == 7
    _assert_params_close(step.params(state), want, atol=1e-12)


def _diverge(solver_update, poke, after: int, more: int):
    for _ in range(after):
        solver_update()
    poke()
    for _ in range(more):
        solver_update()


def test_divergence_guard_restores_the_last_finite_iterate_and_freezes():
    """A setup made non-finite mid-run: back to its previous iterate, frozen, flagged; the other
    setups go on exactly as in the engine's Solver."""
    problem = _problem()
    settings = _settings(iterations=12)
    init = cc.initial_parameters(problem, settings)
    loss_fn = mosse_loss(problem, settings, None)
    solver = Solver(loss_fn, settings)
    es = solver.init({"v": init["v"], "z": init["z"]}, {"v": settings.lr, "z": settings.lr_sensing})

    def poke_engine():
        with torch.no_grad():
            es.params["v"][1, 0, 3, 0] = float("nan")

    _diverge(lambda: solver.update(es), poke_engine, 5, 4)
    step, state = _step(problem, settings, "mosse")
    state = step.run(state, 5)
    theta = state.theta.clone()
    theta[1, 3] = float("nan")  # v[1, 0, 3, 0]: coordinate 0, agent 0, step 3
    state = step.run(state._replace(theta=theta), 4)
    assert es.diverged.tolist() == state.diverged.tolist() == [False, True, False]
    assert es.diverged_at.tolist() == state.diverged_at.tolist() == [-1, 5, -1]
    got = step.params(state)
    _assert_params_close(got, {"v": es.params["v"].detach(), "z": es.params["z"].detach()},
                         atol=1e-12)
    assert torch.isfinite(got["v"]).all()


def test_plateau_rule_stops_setups_like_the_engine():
    problem = _problem()
    settings = dataclasses.replace(_settings(iterations=40), stop_patience=3,
                                   stop_tolerance=0.05)
    _, traj = _engine(problem, settings, "mosse")
    init = cc.initial_parameters(problem, settings)
    solver = Solver(mosse_loss(problem, settings, None), settings,
                    stopping=settings.stopping_rules())
    record = cc._solve_compiled(solver, problem, dict(init), {"v": settings.lr,
                                                              "z": settings.lr_sensing},
                                "mosse", None, cc.CompileOptions(), compile=False)
    np.testing.assert_array_equal(record.stopped_at, traj.record.stopped_at)
    assert (record.stopped_at >= 0).all()
    assert record.iterations == traj.record.iterations < 40  # every setup stopped: early end
    np.testing.assert_allclose(record.loss, traj.record.loss, rtol=1e-12)


# --------------------------------------------------------------- the hook: when it applies
def test_unsupported_cases_fall_back_to_the_eager_solver():
    problem = _problem()
    settings = _settings(iterations=5)

    def never(loss, iteration):  # a stopping rule the compiled step does not know
        return torch.zeros_like(loss, dtype=torch.bool)

    assert cc.unsupported(problem, settings, "mosse") is None
    assert cc.unsupported(problem, settings, "polish") is not None
    assert "stopping rule" in cc.unsupported(problem, settings, "mosse", stopping=[never])
    long = dataclasses.replace(settings, iterations=cc.MAX_ITERATIONS + 1)
    assert "iterations" in cc.unsupported(problem, long, "mosse")
    init = cc.initial_parameters(problem, settings)
    with pytest.warns(UserWarning, match="stopping rule"):
        record = cc.optimise_plain_compiled(problem, settings, init["v"], stopping=[never])
    want, _ = _engine(problem, settings, "plain")
    torch.testing.assert_close(record.params["v"], want["v"], atol=0, rtol=0)


def test_a_failing_compile_falls_back_once_and_is_not_retried(monkeypatch):
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        raise RuntimeError("no compiler here")

    monkeypatch.setattr(cc, "_loop_fn", broken)
    monkeypatch.setattr(cc, "_chunk_fn", broken)
    monkeypatch.setattr(cc, "_FAILED", {})
    monkeypatch.setattr(cc, "_WARNED", set())
    problem = _problem()
    settings = _settings(iterations=5)
    init = cc.initial_parameters(problem, settings)
    with pytest.warns(UserWarning, match="no compiler here"):
        record = cc.optimise_plain_compiled(problem, settings, init["v"])
    assert len(calls) == 2  # the while_loop step, then one call per iteration
    want, _ = _engine(problem, settings, "plain")
    torch.testing.assert_close(record.params["v"], want["v"], atol=0, rtol=0)
    cc.optimise_plain_compiled(problem, settings, init["v"])
    assert len(calls) == 2  # not tried again


def test_a_compile_failing_at_its_first_call_starts_the_callbacks_once(monkeypatch):
    """torch.compile compiles lazily: a failure surfaces in the first call of the step, and the
    eager fallback then runs; a progress callback must hear of one run, not of each try."""
    def compiles_lazily(*args, **kwargs):
        def first_call(*a, **k):
            raise RuntimeError("inductor failed")
        return first_call

    monkeypatch.setattr(cc, "_loop_fn", compiles_lazily)
    monkeypatch.setattr(cc, "_chunk_fn", compiles_lazily)
    monkeypatch.setattr(cc, "_COMPILED", {})  # the broken steps stay out of the real cache
    monkeypatch.setattr(cc, "_FAILED", {})
    monkeypatch.setattr(cc, "_WARNED", set())

    class Events:
        def __init__(self):
            self.seen = []

        def on_start(self, state, total):
            self.seen.append("start")

        def on_step(self, state):
            self.seen.append("step")

        def on_end(self, state):
            self.seen.append("end")

    events = Events()
    problem = _problem()
    settings = _settings(iterations=3)
    init = cc.initial_parameters(problem, settings)
    with pytest.warns(UserWarning, match="compiling failed"):
        cc.optimise_plain_compiled(problem, settings, init["v"], callbacks=[events])
    assert events.seen == ["start", "step", "step", "step", "end"]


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
    tiny, big = _problem(S=1), _problem(S=2)
    short, long = _settings(iterations=300), _settings(iterations=60000)
    assert cc.estimated_eager_seconds(tiny, short) < cc.AUTO_COMPILE_SECONDS
    assert cc.estimated_eager_seconds(big, short) > cc.estimated_eager_seconds(tiny, short)
    assert not cc.wanted(tiny, short, "auto")
    assert cc.wanted(tiny, long, "auto")  # one long solve pays for a compile
    # the choice depends on this solve alone: the same answer however often it is asked
    assert [cc.wanted(tiny, short, "auto") for _ in range(200)] == [False] * 200
    # a batch large enough to take AUTO_COMPILE_SECONDS eagerly compiles at 300 iterations
    per_point = cc.EAGER_POINT_SECONDS * short.iterations
    points = math.ceil(cc.AUTO_COMPILE_SECONDS / per_point)
    wide = types.SimpleNamespace(n_setups=math.ceil(points / (tiny.max_agents * tiny.T)),
                                 max_agents=tiny.max_agents, T=tiny.T)
    assert cc.wanted(wide, short, "auto")
    assert not cc.wanted(types.SimpleNamespace(n_setups=1, max_agents=1, T=tiny.T), short, "auto")


def test_settings_the_step_does_not_know_fall_back(monkeypatch):
    monkeypatch.setattr(cc, "_OBJECTIVE_FIELDS", cc._OBJECTIVE_FIELDS - {"binarise"})
    assert cc.unsupported(_problem(), _settings(), "mosse") is None  # binarise at its default
    assert "objective.binarise" in cc.unsupported(_problem(), _settings(binarise=0.5), "mosse")


# ------------------------------------------------------------------------ compiled graphs
def _compiled_equals_engine_float64_without_recompiles(kinds):
    problem = _problem()
    settings = _settings()
    optimisers = {"mosse": cc.optimise_mosse_compiled, "plain": cc.optimise_plain_compiled}
    for kind in kinds:
        optimise = optimisers[kind]
        want, traj = _engine(problem, settings, kind)
        init = cc.initial_parameters(problem, settings)
        args = (init["v"], init["z"]) if kind == "mosse" else (init["v"],)
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message="compiled step not used")
            record = optimise(problem, settings, *args)
        _assert_params_close(record.params, want, atol=1e-12)
        np.testing.assert_allclose(record.loss, traj.record.loss, rtol=1e-12)
        for name, value in traj.record.terms.items():
            np.testing.assert_allclose(record.terms[name], value, rtol=1e-10, atol=1e-14)
        assert record.iterations == ITERATIONS and not record.diverged.any()
        # the same shapes again (other maps): the compiled graph is reused, nothing recompiles
        before = _graphs()
        other = _problem(seed=7)
        step, state = _step(other, settings, kind, compile=True)
        state = step.run(state, 25)
        assert _graphs() == before


def test_compiled_mosse_equals_the_engine_float64_and_does_not_recompile():
    _compiled_equals_engine_float64_without_recompiles(["mosse"])


@pytest.mark.slow
def test_compiled_plain_equals_the_engine_float64_and_does_not_recompile():
    _compiled_equals_engine_float64_without_recompiles(["plain"])


def test_compiled_float32_after_300_steps_and_a_second_batch_size_in_the_bucket():
    settings = SolverSettings()  # 300 iterations
    options = cc.CompileOptions(bucket=True)
    counts = []
    for S in (5, 7):  # both padded to 8 rows: one graph
        problem = _problem(S=S, dtype=torch.float32)
        want, traj = _engine(problem, settings, "mosse")
        init = cc.initial_parameters(problem, settings)
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message="compiled step not used")
            record = cc.optimise_mosse_compiled(problem, settings, init["v"], init["z"],
                                                options=options)
        counts.append(_graphs())
        assert record.params["v"].shape == want["v"].shape
        np.testing.assert_allclose(record.loss, traj.record.loss, rtol=1e-4)
        torch.testing.assert_close(record.params["v"], want["v"], atol=5e-3, rtol=0)
        torch.testing.assert_close(record.params["z"], want["z"], atol=5e-3, rtol=0)
    assert counts[1] == counts[0]


class _Recorder:
    def __init__(self):
        self.events = []

    def on_start(self, state, total):
        self.events.append(("start", state.iteration, total))

    def on_step(self, state):
        self.events.append(("step", state.iteration))

    def on_end(self, state):
        self.events.append(("end", state.iteration))


def test_compiled_solve_keeps_history_and_calls_callbacks_like_the_solver():
    problem = _problem()
    settings = dataclasses.replace(_settings(), log_every=10)  # the same graph as above
    init = cc.initial_parameters(problem, settings)
    records = []
    for use in ("false", "true"):
        rec = _Recorder()
        records.append((cc.optimise_mosse_compiled(problem, settings, init["v"], init["z"],
                                                   mode=use, callbacks=[rec]), rec.events))
    (eager, eager_events), (comp, comp_events) = records
    assert comp_events == eager_events
    assert comp_events[0] == ("start", 0, ITERATIONS) and len(comp_events) == ITERATIONS + 2
    assert comp.history.shape == eager.history.shape == (ITERATIONS // 10, 3)
    np.testing.assert_allclose(comp.history, eager.history, rtol=1e-12)
    before = _graphs()  # other segment ends (history every 7): the same graph
    again = cc.optimise_mosse_compiled(problem, dataclasses.replace(settings, log_every=7),
                                       init["v"], init["z"], mode="true")
    assert _graphs() == before and again.history.shape == (math.ceil(ITERATIONS / 7), 3)


@pytest.mark.slow
@pytest.mark.parametrize("feature", ["binarise ramp", "pooled normalisation", "double integrator",
                                     "several sensors at once"])
def test_compiled_features_equal_the_engine_float64(feature):
    objective, build = FEATURES[feature]
    problem = _problem(**build)
    settings = _settings(**objective)
    for kind in ("plain", "mosse"):
        want, _ = _engine(problem, settings, kind)
        step, state = _step(problem, settings, kind, compile=True)
        state = step.run(state, ITERATIONS)
        _assert_params_close(step.params(state), want, atol=1e-12)


@pytest.mark.slow
def test_one_call_per_iteration_does_not_recompile_across_iterations():
    """Without the while_loop the state goes out and back in every call: its layout must not
    change (a stride guard would recompile)."""
    problem = _problem()
    settings = _settings()
    want, _ = _engine(problem, settings, "mosse")
    step, state = _step(problem, settings, "mosse", compile=True, loop=False)
    state = step.run(state, 2)
    before = _graphs()
    state = step.run(state, ITERATIONS - 2)
    assert _graphs() == before
    _assert_params_close(step.params(state), want, atol=1e-12)


@pytest.mark.slow
def test_compiled_padded_agents_and_chunks_float64():
    teams = [np.ones((m, 3), bool) for m in (1, 3, 2)]
    problem = _problem(teams=teams)
    settings = _settings()
    want, _ = _engine(problem, settings, "mosse")
    step, state = _step(problem, settings, "mosse", compile=True, loop=False, chunk=4)
    state = step.run(state, ITERATIONS)
    _assert_params_close(step.params(state), want, atol=1e-12)
