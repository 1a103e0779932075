"""The solver object: explicit state, stepping, callbacks, per-setup stopping, warm starts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core.solver import Plateau, Solver, SolverSettings

MAPS = np.random.default_rng(11).uniform(0.1, 1.0, size=(3, 10, 8))
TARGET = torch.tensor([[0.3, 0.1], [-0.2, 0.4], [0.9, -0.7]], dtype=torch.float64)


def quadratic(params, iteration):
    """``|p_s - target_s|^2`` per setup, with a second term for the record."""
    p = params["p"]
    loss = ((p - TARGET) ** 2).sum(-1)
    return loss, {"first": (p[:, 0] - TARGET[:, 0]) ** 2}


def start():
    return {"p": torch.tensor([[1.0, -2.0], [0.5, 3.0], [-1.5, 0.25]], dtype=torch.float64)}


def test_stepping_by_hand_equals_run():
    settings = SolverSettings(iterations=25)
    solver = Solver(quadratic, settings)
    by_run = solver.solve(start(), {"p": 0.1})
    state = solver.init(start(), {"p": 0.1})
    steps = 0
    while not solver.done(state):
        state = solver.update(state)
        steps += 1
    by_hand = solver.result(state)
    assert steps == 25 and by_hand.iterations == 25
    assert torch.equal(by_hand.params["p"], by_run.params["p"])
    np.testing.assert_array_equal(by_hand.loss, by_run.loss)
    assert set(by_hand.per_setup()) == {"loss", "first", "diverged", "diverged_at", "stopped_at"}


def test_run_in_pieces_equals_one_run():
    solver = Solver(quadratic, SolverSettings(iterations=30))
    whole = solver.solve(start(), {"p": 0.1})
    state = solver.init(start(), {"p": 0.1})
    solver.run(state, iterations=10)
    assert state.iteration == 10
    solver.run(state, iterations=7)
    solver.run(state)
    assert state.iteration == 30
    assert torch.equal(solver.result(state).params["p"], whole.params["p"])


class Recorder:
    def __init__(self, halt_at=None):
        self.events, self.halt_at = [], halt_at

    def on_start(self, state, total):
        self.events.append(("start", state.iteration, total, state.name))

    def on_step(self, state):
        self.events.append(("step", state.iteration))
        if self.halt_at is not None and state.iteration == self.halt_at:
            state.halt = True

    def on_end(self, state):
        self.events.append(("end", state.iteration))


def test_callbacks_see_every_step_and_can_halt():
    rec = Recorder()
    Solver(quadratic, SolverSettings(iterations=5), callbacks=[rec], name="toy").solve(
        start(), {"p": 0.1})
    assert rec.events == [("start", 0, 5, "toy"), *[("step", k) for k in range(1, 6)],
                          ("end", 5)]
    halting = Recorder(halt_at=3)
    result = Solver(quadratic, SolverSettings(iterations=50), callbacks=[halting]).solve(
        start(), {"p": 0.1})
    assert result.iterations == 3


def test_plateau_stops_each_setup_on_its_own_and_holds_it():
    """Setup 1 starts at its target (no improvement ever): it stops after ``patience`` steps,
    held at that iterate; the others end exactly as they do without it in the batch."""
    init = start()
    init["p"][1] = TARGET[1]

    def run(rows, iterations=40):
        def loss(params, it):
            p = params["p"]
            return ((p - TARGET[rows]) ** 2).sum(-1), {}

        return Solver(loss, SolverSettings(iterations=iterations),
                      stopping=[Plateau(patience=4, tolerance=1e-6)]).solve(
            {"p": init["p"][rows].clone()}, {"p": 0.1})

    result = run([0, 1, 2])
    assert result.stopped_at[1] == 4
    assert not result.diverged.any()
    # held at the iterate it stopped on (Adam moved it off the target in the first steps)
    free = Solver(quadratic, SolverSettings(iterations=4)).solve(init, {"p": 0.1})
    torch.testing.assert_close(result.params["p"][1], free.params["p"][1], rtol=0, atol=0)
    others = run([0, 2])
    torch.testing.assert_close(result.params["p"][[0, 2]], others.params["p"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.stopped_at[[0, 2]], others.stopped_at)


def test_every_setup_stopped_ends_the_run():
    init = {"p": TARGET.clone()}
    result = Solver(quadratic, SolverSettings(iterations=100),
                    stopping=[Plateau(patience=3)]).solve(init, {"p": 0.1})
    assert result.iterations < 10 and (result.stopped_at >= 0).all()


def test_early_stopping_is_off_by_default_and_a_setting():
    assert SolverSettings().stop_patience == 0 and SolverSettings().stopping_rules() == []
    p = es.make_problem(MAPS, np.ones((1, 3), bool), 0.3, K=4, T=15, dtype=torch.float64)
    long = es.optimise_plain(p, SolverSettings(iterations=1000, stop_patience=10,
                                               stop_tolerance=1e-2))
    assert long.record.iterations < 1000  # every setup plateaued before the end
    assert (long.record.stopped_at == long.record.iterations - 1).all()
    full = es.optimise_plain(p, SolverSettings(iterations=1000))
    assert full.record.iterations == 1000 and (full.record.stopped_at == -1).all()
    assert full.record.loss[0] < long.record.loss[0]
    with pytest.raises(ValueError, match="stop_patience"):
        SolverSettings(stop_patience=-1)


def test_solver_input_errors():
    solver = Solver(quadratic, SolverSettings(iterations=1))
    with pytest.raises(ValueError, match="params is empty"):
        solver.init({}, {})
    with pytest.raises(ValueError, match=r"no learning rate for parameter\(s\) \['p'\]"):
        solver.init(start(), {})
    with pytest.raises(ValueError, match="has 2 setups, expected 3"):
        solver.init({"p": TARGET, "q": TARGET[:2]}, {"p": 0.1, "q": 0.1})


def problem():
    teams = [np.ones((2, 3), bool), np.array([[1, 0, 1]], bool) | np.array([[0, 1, 0]], bool)]
    return es.make_problem(MAPS, teams, [0.3, 0.5], K=4, T=12, seeds=[1, 2],
                           dtype=torch.float64)


def test_warm_start_from_a_trajectory_or_a_plan_continues_where_it_ended():
    p = problem()
    s = SolverSettings(iterations=15)
    first = es.optimise_plain(p, s)
    again = es.optimise_plain(p, replace(s, iterations=0), init=first)
    torch.testing.assert_close(again.positions, first.positions, rtol=0, atol=0)
    np.testing.assert_allclose(again.record.loss, first.record.loss, rtol=1e-12)
    more = es.optimise_plain(p, s, init=first)
    assert np.all(more.record.loss <= first.record.loss + 1e-12)
    plan = es.solve(p, "mosse_equal", s)
    assert plan.parameters is not None and plan.logits is not None
    joint = es.optimise_mosse(p, replace(s, iterations=0), init=plan,
                              targets=es.methods.sensor_targets(p, "equal"))
    torch.testing.assert_close(joint.decisions, plan.relaxed, rtol=0, atol=1e-12)
    torch.testing.assert_close(joint.positions, plan.positions, rtol=0, atol=0)


def test_warm_start_shape_is_checked():
    p = problem()
    with pytest.raises(ValueError, match=r"warm-start v must have shape \(2, 2, 11, 2\)"):
        es.optimise_plain(p, SolverSettings(iterations=1), init=torch.zeros(2, 2, 5, 2))
    with pytest.raises(ValueError, match=r"warm-start logits must have shape \(2, 2, 12, 4\)"):
        es.optimise_mosse(p, SolverSettings(iterations=1),
                          init={"parameters": torch.zeros(2, 2, 11, 2),
                                "logits": torch.zeros(2, 2, 12, 3)})


def test_results_are_dataclasses_with_named_fields():
    p = problem()
    traj = es.optimise_mosse(p, SolverSettings(iterations=3))
    assert isinstance(traj, es.Trajectory)
    assert traj.positions.shape == (2, 2, 12, 2) and traj.parameters.shape == (2, 2, 11, 2)
    assert traj.decisions.shape == (2, 2, 12, 3) and traj.logits.shape == (2, 2, 12, 4)
    assert isinstance(traj.record, es.SolverResult) and traj.record.iterations == 3
    plan = es.solve(p, "mosse_free_polish", SolverSettings(iterations=6))
    assert isinstance(plan.polish_record, es.SolverResult)
    assert {"loss", "polish_loss", "polish_coverage"} <= set(plan.per_setup())


def test_the_compiled_steps_adam_with_looked_up_bias_corrections_is_torchs_adam():
    """The compiled step's Adam (``step._adam_looked_up``, bias corrections from a table) against
    ``torch.optim.Adam`` (single-tensor, float64) over 60 steps, and the table against
    ``1 - beta ** t`` in double, including past its end where the lookup is clamped."""
    from ergosense.core.step import ADAM_EPS, BETA1, BETA2, BIAS_STEPS, _adam_looked_up, bias_table

    table = bias_table(torch.device("cpu"))
    for t in (1, 2, 37, 300, BIAS_STEPS):
        assert table[0, t - 1].item() == 1 - BETA1 ** t
        assert table[1, t - 1].item() == (1 - BETA2 ** t) ** 0.5
    for t in (BIAS_STEPS, BIAS_STEPS + 1, 10 ** 6):  # the clamped entries are exact
        assert 1 - BETA1 ** t == 1.0 and 1 - BETA2 ** t == 1.0
    assert 1 - BETA2 ** (BIAS_STEPS - 1) < 1.0  # the table is no longer than it must be

    g = torch.Generator().manual_seed(3)
    p0 = torch.randn(4, 7, generator=g, dtype=torch.float64)
    ref = p0.clone().requires_grad_()
    opt = torch.optim.Adam([ref], lr=0.05, betas=(BETA1, BETA2), eps=ADAM_EPS, foreach=False)
    p, m, v = p0.clone(), torch.zeros_like(p0), torch.zeros_like(p0)
    t = torch.zeros((), dtype=torch.float64)
    for _ in range(60):
        grad = torch.randn(4, 7, generator=g, dtype=torch.float64)
        ref.grad = grad.clone()
        opt.step()
        t = t + 1
        _adam_looked_up(p, grad, m, v, t, 0.05, table)
    torch.testing.assert_close(p, ref.detach(), rtol=1e-14, atol=1e-14)
    far = torch.tensor(float(10 ** 6), dtype=torch.float64)  # past the table: corrections 1
    q, mq, vq = p0.clone(), torch.full_like(p0, 0.2), torch.full_like(p0, 0.3)
    grad = torch.ones_like(p0)
    _adam_looked_up(q, grad, mq, vq, far, 0.05, table)
    m1 = 0.2 * BETA1 + (1 - BETA1)
    v1 = 0.3 * BETA2 + (1 - BETA2)
    torch.testing.assert_close(q, p0 - 0.05 * m1 / (v1 ** 0.5 + ADAM_EPS), rtol=1e-14, atol=0)
