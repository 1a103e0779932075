"""The compiled optimiser step (``ergosense.core.compiled``) against the eager engine.

The step's mathematics is checked without compiling (``compile=False`` runs the same function
eagerly, in float64, for every objective feature); a few cases are compiled (one graph per
shape and settings, ~5-15 s each), and the slow ones are marked ``slow``.
"""

from __future__ import annotations

import dataclasses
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
    return SolverSettings(iterations=iterations, objective=ObjectiveSettings(**objective))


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
    state, losses = step.run(state, ITERATIONS)
    assert len(losses) == ITERATIONS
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
        state, _ = step.run(state, ITERATIONS)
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
        state, _ = step.run(state, ITERATIONS)
        _assert_params_close(step.params(state), want, atol=1e-12)


def test_chunked_calls_mask_the_surplus_iterations():
    problem = _problem()
    settings = _settings(iterations=7)
    want, _ = _engine(problem, settings, "mosse")
    step, state = _step(problem, settings, "mosse", chunk=3)
    state, losses = step.run(state, 7)  # calls of 3 + 3 + 3, the last two iterations masked
    assert int(state.it) == 7 and len(losses) == 7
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
    loss_fn = cc._engine_loss(problem, settings, "mosse", None)
    solver = Solver(loss_fn, settings)
    es = solver.init({"v": init["v"], "z": init["z"]}, {"v": settings.lr, "z": settings.lr_sensing})

    def poke_engine():
        with torch.no_grad():
            es.params["v"][1, 0, 3, 0] = float("nan")

    _diverge(lambda: solver.update(es), poke_engine, 5, 4)
    step, state = _step(problem, settings, "mosse")
    state, _ = step.run(state, 5)
    theta = state.theta.clone()
    theta[1, 3] = float("nan")  # v[1, 0, 3, 0]: coordinate 0, agent 0, step 3
    state, _ = step.run(state._replace(theta=theta), 4)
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
    solver = Solver(cc._engine_loss(problem, settings, "mosse", None), settings,
                    stopping=settings.stopping_rules())
    record = cc._solve_compiled(solver, problem, dict(init), {"v": settings.lr,
                                                              "z": settings.lr_sensing},
                                "mosse", None, cc.CompileOptions(), compile=False)
    np.testing.assert_array_equal(record.stopped_at, traj.record.stopped_at)
    assert (record.stopped_at >= 0).any()
    assert record.iterations == traj.record.iterations
    np.testing.assert_allclose(record.loss, traj.record.loss, rtol=1e-12)


# --------------------------------------------------------------- the hook: when it applies
def test_unsupported_cases_fall_back_to_the_eager_solver():
    mixed = _problem(teams=[np.ones((1, 3), bool), np.ones((2, 3), bool), np.ones((1, 3), bool)])
    settings = _settings(iterations=5)
    assert "team sizes" in cc.unsupported(mixed, settings, "mosse")
    assert cc.unsupported(_problem(), settings, "polish") is not None
    assert cc.unsupported(_problem(), settings, "mosse", stopping=[object()]) is not None
    assert cc.unsupported(_problem(), settings, "mosse") is None
    init = cc.initial_parameters(mixed, settings)
    with pytest.warns(UserWarning, match="team sizes"):
        record = cc.optimise_plain_compiled(mixed, settings, init["v"])
    want, traj = _engine(mixed, settings, "plain")
    torch.testing.assert_close(record.params["v"], want["v"], atol=0, rtol=0)


def test_modes():
    problem = _problem()
    assert not cc.wanted(problem, _settings(), "off")
    assert cc.wanted(problem, _settings(), "on")
    assert not cc.wanted(problem, _settings(), None)  # SolverSettings has no compile field: off
    with pytest.raises(ValueError, match="compile must be one of"):
        cc.wanted(problem, _settings(), "sometimes")
    assert cc.bucket_size(1) == 1 and cc.bucket_size(5) == 8 and cc.bucket_size(7) == 8
    assert cc.bucket_size(201) == 256 and cc.bucket_size(257) == 300


def test_auto_compiles_once_the_eager_time_would_have_paid_for_it():
    tiny = _problem(S=1)
    assert not cc.wanted(tiny, _settings(iterations=300), "auto")
    assert cc.wanted(tiny, _settings(iterations=60000), "auto")


# ------------------------------------------------------------------------ compiled graphs
def test_compiled_mosse_and_plain_equal_the_engine_float64_and_do_not_recompile():
    problem = _problem()
    settings = _settings()
    for kind, optimise in (("mosse", cc.optimise_mosse_compiled),
                           ("plain", cc.optimise_plain_compiled)):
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
        state, _ = step.run(state, 25)
        assert _graphs() == before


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
        state, _ = step.run(state, ITERATIONS)
        _assert_params_close(step.params(state), want, atol=1e-12)


@pytest.mark.slow
def test_compiled_padded_agents_and_chunks_float64():
    teams = [np.ones((m, 3), bool) for m in (1, 3, 2)]
    problem = _problem(teams=teams)
    settings = _settings()
    want, _ = _engine(problem, settings, "mosse")
    step, state = _step(problem, settings, "mosse", compile=True, chunk=4)
    state, _ = step.run(state, ITERATIONS)
    _assert_params_close(step.params(state), want, atol=1e-12)
