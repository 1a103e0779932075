"""The hand-made backward passes (contraction, cosine tables) against plain autograd."""

import math

import numpy as np
import torch

import ergosense.basis as basis
import ergosense.methods as methods
from ergosense import SolverSettings, evaluate, make_problem
from ergosense.maps import synthetic_maps


def _reference_outer_sum(w, fx, fy):
    S, P, C = w.shape
    return torch.einsum("spc,spk,spl->sckl", w, fx, fy).reshape(S, C * fx.shape[-1], -1)


def _reference_cosine_table(x, K, length):
    k = torch.arange(K, dtype=x.dtype, device=x.device)
    inv_h = torch.as_tensor(1.0 / basis.axis_norms(K, length), dtype=x.dtype, device=x.device)
    return torch.cos(x.unsqueeze(-1) * (k * (math.pi / length))) * inv_h


def test_fast_path_gradients_equal_autograd_reference_float64():
    g = torch.Generator().manual_seed(0)
    w = torch.rand(3, 17, 4, dtype=torch.float64, generator=g, requires_grad=True)
    x = torch.rand(3, 17, dtype=torch.float64, generator=g, requires_grad=True)
    y = torch.rand(3, 17, dtype=torch.float64, generator=g, requires_grad=True)
    out = []
    for outer, table in ((basis.weighted_outer_sum, basis.cosine_table),
                         (_reference_outer_sum, _reference_cosine_table)):
        r = outer(w, table(x, 6, 1.3), table(y, 6, 0.7))
        loss = (r * torch.linspace(-1, 1, r.numel(), dtype=r.dtype).reshape(r.shape)).sum()
        out.append((r.detach(), *torch.autograd.grad(loss, (w, x, y))))
    for a, b in zip(*out, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)


def test_optimised_metrics_equal_reference_path_float32(monkeypatch):
    """Whole optimisations (float32, 60 Adam steps) through the fast path and through plain
    autograd end at the same metrics within float32 tolerance."""
    maps = synthetic_maps(4, grid=16, seed=2)
    problem = make_problem(maps, np.ones((2, 3), bool), 0.3, K=6, T=25)
    settings = SolverSettings(iterations=60)
    fast = methods.solve(problem, "mosse_equal", settings)
    calls = []

    def counted(w, fx, fy):
        calls.append(1)
        return _reference_outer_sum(w, fx, fy)

    monkeypatch.setattr(basis, "weighted_outer_sum", counted)
    monkeypatch.setattr(basis, "cosine_table", _reference_cosine_table)
    ref = methods.solve(problem, "mosse_equal", settings)
    assert len(calls) >= settings.iterations  # the reference path really ran
    torch.testing.assert_close(fast.positions, ref.positions, rtol=0, atol=1e-3)
    a = evaluate(problem, fast.positions, fast.relaxed > 0.5).combined
    b = evaluate(problem, ref.positions, ref.relaxed > 0.5).combined
    np.testing.assert_allclose(a, b, rtol=1e-2)
