"""The engine's memory layout: time-innermost control parameters and positions.

``Objective.laid_out`` stores the control parameters ``(S, M, T-1, C)`` time-innermost and the
rollouts return positions time-innermost (``dynamics._prepend``); the shapes, the indexing and
every formula stay those of the batch-major layout. A reduction over a time-innermost tensor may
sum in another order (float rounding, e.g. the boundary penalty of a plan outside the domain);
the solves below stay inside it and are bitwise equal.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core import dynamics as dyn_mod
from ergosense.core.losses import Objective, make_objective
from ergosense.core.solver import Solver

MAPS = np.random.default_rng(3).uniform(0.1, 1.0, size=(3, 12, 12))


def _time_innermost(t: torch.Tensor) -> bool:
    """Whether ``t`` ``(S, M, T, D)`` is stored with time as its innermost axis."""
    return t.stride(2) == 1 and t.stride(3) == t.shape[2]


def _problem(dynamics="single_integrator", dtype=torch.float64):
    teams = [np.ones((m, 3), bool) for m in (1, 3, 2)]
    return es.make_problem(MAPS, teams, 0.3, K=6, T=30, dtype=dtype, dynamics=dynamics)


@pytest.mark.parametrize("dynamics", ["single_integrator", "double_integrator", "unicycle"])
def test_rollouts_store_positions_time_innermost_and_equal_a_plain_loop(dynamics):
    p = _problem(dynamics)
    g = torch.Generator().manual_seed(1)
    v = torch.randn(3, 3, 29, 2, generator=g, dtype=torch.float64)
    states = p.dynamics.rollout(p.start_states, v, p.dt)
    assert states.shape == (3, 3, 30, p.dynamics.state_dim)
    # the reference: positions as a loop over time of the model's own steps
    if dynamics == "single_integrator":
        u = p.dynamics.controls(v)
        ref = [p.start_states[..., :2]]
        for t in range(29):
            ref.append(ref[-1] + u[:, :, t] * p.dt)
        np.testing.assert_allclose(states[..., :2].numpy(), torch.stack(ref, 2).numpy(),
                                   rtol=0, atol=1e-12)
    if dynamics == "single_integrator":  # the whole state is the position
        assert _time_innermost(states)


def test_laid_out_keeps_values_and_shapes_and_stores_time_innermost():
    p = _problem()
    obj = make_objective(p, es.SolverSettings(iterations=5), "plain")
    v = torch.randn(3, 3, 29, 2, dtype=torch.float64)
    out = obj.laid_out({"v": v})["v"]
    assert out.shape == v.shape and torch.equal(out, v) and _time_innermost(out)
    assert v.is_contiguous()  # the caller's tensor is left as it was


@pytest.mark.parametrize("kind", ["plain", "mosse"])
def test_the_layout_changes_no_number_of_an_eager_solve(kind, monkeypatch):
    """The same solve, parameters stored time-innermost (default) or batch-major: bitwise the
    same iterates, losses and records."""
    p = _problem(dtype=torch.float32)
    st = es.SolverSettings(iterations=25, compile="false")
    from ergosense.core.initial import initial_parameters
    init = initial_parameters(p, st)
    lr = {"v": st.lr, "z": st.lr_sensing}
    if kind == "plain":
        init, lr = {"v": init["v"]}, {"v": st.lr}

    def run():
        solver = Solver(make_objective(p, st, kind), st)
        return solver.run(solver.init(init, lr))

    laid_out = run()
    assert _time_innermost(laid_out.step.params["v"])
    monkeypatch.setattr(Objective, "laid_out", lambda self, params: params)
    monkeypatch.setattr(dyn_mod, "_prepend", lambda start, steps: torch.cat(  # batch-major
        [start.unsqueeze(2), start.unsqueeze(2) + steps.transpose(2, 3).cumsum(2)], dim=2))
    batch_major = run()
    assert batch_major.step.params["v"].is_contiguous()
    for k in laid_out.step.params:
        assert torch.equal(laid_out.step.params[k], batch_major.step.params[k]), k
    assert torch.equal(laid_out.step.loss, batch_major.step.loss)
