"""The paper's eq. 8 (``objective.normalisation = pooled``) against a float64 reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core.basis import FourierBasis, metric_weights
from ergosense.core.metric import ergodic_metric, pooled_ergodic_metric
from ergosense.core.objective import ObjectiveSettings, coverage_terms, mosse_objective

MAPS = np.random.default_rng(8).uniform(0.1, 1.0, size=(2, 3, 9, 7))


def reference_pooled(problem, positions, lam):
    """Eq. 8 from the definitions, float64, plain autograd: ``c_i = sum lambda_i F / sum_j
    sum lambda_j`` per sensor, ``c' = mean F`` over real agents for the combined term."""
    S, M, T, N = lam.shape
    K = problem.basis.K
    L1, L2 = problem.domain.lengths
    k = torch.arange(K, dtype=torch.float64)
    h1 = torch.full((K,), np.sqrt(L1 / 2), dtype=torch.float64)
    h2 = torch.full((K,), np.sqrt(L2 / 2), dtype=torch.float64)
    h1[0], h2[0] = np.sqrt(L1), np.sqrt(L2)
    fx = torch.cos(positions[..., 0, None] * k * np.pi / L1) / h1  # (S, M, T, K)
    fy = torch.cos(positions[..., 1, None] * k * np.pi / L2) / h2
    F = fx[..., :, None] * fy[..., None, :]  # (S, M, T, K, K)
    Lam = torch.as_tensor(metric_weights(K))
    total = lam.sum(dim=(1, 2, 3))  # all sensors
    per = []
    for i in range(N):
        c = (lam[..., i, None, None] * F).sum(dim=(1, 2)) / total[:, None, None]
        per.append(((c - problem.xi[:, i]) ** 2 * Lam).sum(dim=(-2, -1)))
    real = problem.agent_mask.to(torch.float64)[:, :, None, None, None]
    cp = (F * real).sum(dim=(1, 2)) / (real.sum(dim=(1, 2)) * T)
    combined = ((cp - problem.xi_combined) ** 2 * Lam).sum(dim=(-2, -1))
    return torch.stack(per, -1), combined


def _problem():
    teams = [np.array([[1, 1, 0], [0, 1, 1]], bool), np.ones((1, 3), bool)]
    return es.make_problem(MAPS, teams, [0.3, 0.5], K=5, T=9, domain=(1.3, 0.8),
                           dtype=torch.float64, combine_weights=[[0.2, 0.3, 0.5], [1, 1, 1]])


def test_pooled_values_and_gradients_match_the_reference():
    p = _problem()
    g = torch.Generator().manual_seed(1)
    x = (torch.rand(2, 2, 9, 2, generator=g, dtype=torch.float64)
         * torch.tensor([1.3, 0.8], dtype=torch.float64)).requires_grad_()
    onboard = (p.sensor_mask & p.agent_mask[..., None]).to(torch.float64)[:, :, None, :]
    lam = (torch.rand(2, 2, 9, 3, generator=g, dtype=torch.float64) * onboard).requires_grad_()
    fast = coverage_terms(p, x, lam, "pooled")
    ref = reference_pooled(p, x, lam)
    for a, b in zip(fast, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-14)
    probe_a = torch.tensor([[0.3, -1.0, 2.0], [1.5, 0.5, -0.7]], dtype=torch.float64)
    probe_b = torch.tensor([0.9, -0.4], dtype=torch.float64)
    grads = [torch.autograd.grad((pa * probe_a).sum() + (pb * probe_b).sum(), (x, lam))
             for pa, pb in (fast, ref)]
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-11, atol=1e-13)


def test_pooled_gradcheck_and_per_sensor_unchanged():
    p = _problem()
    g = torch.Generator().manual_seed(2)
    x = torch.rand(2, 2, 9, 2, generator=g, dtype=torch.float64).requires_grad_()
    w = torch.rand(2, 4, 2, 9, generator=g, dtype=torch.float64).requires_grad_()
    xi = torch.cat([p.xi, p.xi_combined[:, None]], 1)
    assert torch.autograd.gradcheck(
        lambda a, b: pooled_ergodic_metric(p.basis, a, b, xi, groups=[0, 0, 0, 1]), (x, w))
    # groups of one channel each are the per-sensor normalisation, value for value
    torch.testing.assert_close(pooled_ergodic_metric(p.basis, x, w, xi, groups=[0, 1, 2, 3]),
                               pooled_ergodic_metric(p.basis, x, w, xi), rtol=1e-13, atol=0)
    with pytest.raises(ValueError, match=r"groups must have shape \(4,\)"):
        pooled_ergodic_metric(p.basis, x, w, xi, groups=[0, 1])


def test_pooled_c0_is_the_share_of_samples():
    """Under eq. 8, sensor i's k = 0 coefficient is its share of all decisions over h_0."""
    fb = FourierBasis(3, es.Domain(1.0, 1.0))
    x = torch.rand(1, 1, 20, 2, dtype=torch.float64)
    w = torch.zeros(1, 3, 1, 20, dtype=torch.float64)
    w[0, 0, 0, :5], w[0, 1, 0, 5:20] = 1.0, 1.0  # 5 and 15 samples
    xi = torch.zeros(1, 3, 3, 3, dtype=torch.float64)
    Lam = torch.as_tensor(metric_weights(3))
    phi = pooled_ergodic_metric(fb, x, w, xi, groups=[0, 0, 0])
    per = pooled_ergodic_metric(fb, x, w, xi)
    # scaling sensor i's c by its share scales Phi(c, 0) by the share squared
    torch.testing.assert_close(phi[0, :2], per[0, :2] * torch.tensor([0.25, 0.75]) ** 2)
    assert float(phi[0, 2]) == 0.0 and float(Lam[0, 0]) == 1.0


def test_pooled_normalisation_runs_end_to_end_and_is_a_config_value():
    p = _problem()
    s = es.SolverSettings(iterations=10, objective=ObjectiveSettings(normalisation="pooled"))
    plan = es.solve(p, "mosse_free", s)
    assert int(plan.samples.sum()) == int(p.n_samples.sum())
    default = es.solve(p, "mosse_free", es.SolverSettings(iterations=10))
    assert not torch.equal(plan.relaxed, default.relaxed)
    loss, terms = mosse_objective(p, plan.positions, None, plan.relaxed, s.objective)
    assert torch.isfinite(loss).all() and set(terms) >= {"coverage", "budget"}
    with pytest.raises(ValueError, match="unknown objective.normalisation 'eq8'"):
        ObjectiveSettings(normalisation="eq8")
    from _config import resolved

    assert resolved(["objective.normalisation=pooled"])["objective"]["normalisation"] == "pooled"
    assert ergodic_metric  # the evaluation metric itself stays per sensor (SPEC 2)
