"""The hand-made backward passes (contraction, cosine tables) against plain autograd."""

import math

import numpy as np
import pytest
import torch

import ergosense.core.basis as basis
import ergosense.core.dynamics as dynamics
import ergosense.core.losses as losses
import ergosense.core.objective as objective
import ergosense.core.optimise as optimise
import ergosense.methods as methods
from ergosense import SolverSettings, evaluate, make_problem
from ergosense.core.metric import ergodic_metric
from ergosense.maps import synthetic_maps


def _reference_cosine_table(x, K, length):
    k = torch.arange(K, dtype=x.dtype, device=x.device)
    inv_h = torch.as_tensor(1.0 / basis.axis_norms(K, length), dtype=x.dtype, device=x.device)
    return torch.cos(x.unsqueeze(-1) * (k * (math.pi / length))) * inv_h


def _reference_pooled_outer_sum(x1, x2, w, K, lengths):
    """Plain autograd: per-axis tables and one einsum."""
    fx = _reference_cosine_table(x1, K, lengths[0])
    fy = _reference_cosine_table(x2, K, lengths[1])
    return torch.einsum("scp,spk,spl->sckl", w, fx, fy)


def _inputs(dtype=torch.float64, seed=0, S=3, C=4, P=17):
    g = torch.Generator().manual_seed(seed)
    x1 = (1.3 * torch.rand(S, P, dtype=dtype, generator=g)).requires_grad_()
    x2 = (0.7 * torch.rand(S, P, dtype=dtype, generator=g)).requires_grad_()
    w = torch.rand(S, C, P, dtype=dtype, generator=g).requires_grad_()
    return x1, x2, w


def _value_and_grads(fn, x1, x2, w, wrt):
    r = fn(x1, x2, w, 6, (1.3, 0.7))
    probe = torch.linspace(-1, 1, r.numel(), dtype=r.dtype).reshape(r.shape)
    return (r.detach(), *torch.autograd.grad((r * probe).sum(), wrt))


@pytest.mark.parametrize("wrt", ["all", "x1", "x2", "w", "x1w"])
def test_pooled_outer_sum_value_and_gradients_equal_autograd_float64(wrt):
    x1, x2, w = _inputs()
    chosen = {"all": (x1, x2, w), "x1": (x1,), "x2": (x2,), "w": (w,), "x1w": (x1, w)}[wrt]
    fast = _value_and_grads(basis.pooled_outer_sum, x1, x2, w, chosen)
    ref = _value_and_grads(_reference_pooled_outer_sum, x1, x2, w, chosen)
    for a, b in zip(fast, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)


def test_pooled_outer_sum_gradcheck_and_strided_weights():
    x1, x2, w = _inputs(S=2, C=3, P=5)
    assert torch.autograd.gradcheck(
        lambda a, b, c: basis.pooled_outer_sum(a, b, c, 4, (1.3, 0.7)), (x1, x2, w))
    # a non-contiguous weight tensor (a transposed view) gives the same values and gradients
    wt = w.detach().transpose(1, 2).contiguous().requires_grad_()
    a = _value_and_grads(basis.pooled_outer_sum, x1, x2, wt.transpose(1, 2), (x1, x2, wt))
    b = _value_and_grads(basis.pooled_outer_sum, x1, x2, w, (x1, x2, w))
    torch.testing.assert_close(a[0], b[0], rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(a[3], b[3].transpose(1, 2), rtol=1e-13, atol=1e-13)


def test_cosine_table_gradient_equals_autograd_float64():
    x = torch.rand(3, 17, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    x.requires_grad_()
    probe = torch.linspace(-1, 1, 3 * 17 * 6, dtype=torch.float64).reshape(3, 17, 6)
    a = torch.autograd.grad((basis.cosine_table(x, 6, 1.3) * probe).sum(), x)[0]
    b = torch.autograd.grad((_reference_cosine_table(x, 6, 1.3) * probe).sum(), x)[0]
    torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)


def test_channels_first_logits_give_the_same_decisions_and_gradients():
    from ergosense.core.optimise import channels_first_parameter
    from ergosense.core.sensing import relaxed_decisions

    g = torch.Generator().manual_seed(4)
    sensor_mask = torch.rand(3, 4, 3, generator=g) < 0.6
    agent_mask = torch.tensor([[1, 1, 1, 1], [1, 1, 0, 0], [1, 0, 0, 0]], dtype=torch.bool)
    logits = 3.0 * torch.randn(3, 4, 7, 4, dtype=torch.float64, generator=g)
    probe = torch.randn(3, 4, 7, 3, dtype=torch.float64, generator=g)
    out = []
    for channels_first in (False, True):
        if channels_first:
            leaf, z = channels_first_parameter(logits)
        else:
            leaf = z = logits.clone().requires_grad_()
        lam = relaxed_decisions(z, sensor_mask, agent_mask, temperature=0.7)
        (grad,) = torch.autograd.grad((lam * probe).sum(), leaf)
        out.append((lam.detach(), grad if not channels_first else grad.permute(0, 2, 3, 1)))
    torch.testing.assert_close(out[0][0], out[1][0], rtol=1e-14, atol=0)
    torch.testing.assert_close(out[0][1], out[1][1], rtol=1e-13, atol=1e-15)


def _reference_metric(calls, fb):
    def metric(positions, weights, xi, metric_weights, tables, pool=None, past_raw=None,
               past_totals=None):
        # the two-step path in plain autograd: einsum contraction, normalisation, metric
        assert pool is None and past_raw is None  # per-sensor normalisation, no mission
        calls.append(1)
        S, C, M, T = weights.shape
        w = weights.reshape(S, C, M * T)
        raw = _reference_pooled_outer_sum(positions[..., 0].reshape(S, -1),
                                          positions[..., 1].reshape(S, -1), w, fb.K,
                                          fb.domain.lengths)
        total = w.sum(-1)
        inv = torch.where(total > 0, 1 / torch.where(total > 0, total, 1.0), 0.0)
        return ergodic_metric(raw * inv[..., None, None], xi, fb.metric_weights(dtype=raw.dtype))
    return metric


def _reference_boundary(positions, lengths, agent_mask):
    upper = torch.as_tensor(lengths, dtype=positions.dtype)
    e2 = (torch.relu(-positions) ** 2 + torch.relu(positions - upper) ** 2).sum(-1).sum(-1)
    return (e2 * agent_mask).sum(-1) / (agent_mask.sum(-1).clamp_min(1) * positions.shape[2])


def _reference_decisions(logits, opts, onboard, temperature=1.0, exclusive=True,
                         all_open=False):
    """Masked softmax over the last axis of standard-layout logits ``(S, M, T, N + 1)``."""
    assert exclusive
    opts = torch.cat([onboard, torch.ones_like(onboard[..., :1])], -1).unsqueeze(2)
    return torch.softmax(torch.where(opts, logits / temperature, -math.inf), dim=-1)[..., :-1]


def _reference_bounded_controls(v, u_max, dim=-1):
    return v * (u_max / torch.sqrt(1.0 + (v * v).sum(dim, keepdim=True)))


def _standard_layout(t):
    leaf = t.detach().clone().requires_grad_()
    return leaf, leaf


@pytest.mark.parametrize("dtype,atol", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
def test_optimised_plans_equal_reference_path(monkeypatch, dtype, atol):
    """Whole optimisations (60 Adam steps) through the fast path (fused metric with hand-made
    backward, hand-made boundary penalty, channels-first logits and softmax, |v|^2 without a
    reduction) and through plain autograd in the standard layout end at the same plans: to
    round-off in float64, within float32 tolerance in float32."""

    maps = synthetic_maps(4, grid=16, seed=2)
    problem = make_problem(maps, np.ones((2, 3), bool), 0.3, K=6, T=25, dtype=dtype)
    settings = SolverSettings(iterations=60)
    fast = methods.solve(problem, "mosse_equal", settings)
    calls = []
    monkeypatch.setattr(objective, "pooled_metric", _reference_metric(calls, problem.basis))
    monkeypatch.setattr(objective, "boundary_penalty", _reference_boundary)
    monkeypatch.setattr(optimise, "channels_first_parameter", _standard_layout)
    monkeypatch.setattr(optimise, "logits_view", lambda z: z)  # the standard layout throughout
    monkeypatch.setattr(losses, "decisions", _reference_decisions)
    monkeypatch.setattr(dynamics, "bounded_controls", _reference_bounded_controls)
    ref = methods.solve(problem, "mosse_equal", settings)
    assert len(calls) >= settings.iterations  # the reference path really ran
    torch.testing.assert_close(fast.positions, ref.positions, rtol=0, atol=atol)
    torch.testing.assert_close(fast.relaxed, ref.relaxed, rtol=0, atol=atol)
    assert torch.equal(fast.samples, ref.samples)
    a = evaluate(problem, fast.positions, fast.samples)
    b = evaluate(problem, ref.positions, ref.samples)
    np.testing.assert_allclose(a.metric, b.metric, rtol=100 * atol)


def test_pooled_ergodic_metric_equals_coefficients_then_metric_float64():
    """The fused metric (normalisation and Phi folded into the backward) against the two-step
    autograd path, with an empty channel (c = 0) and a padded agent (zero weights)."""
    from ergosense.core.metric import pooled_ergodic_metric

    g = torch.Generator().manual_seed(5)
    S, M, T, C, K = 3, 2, 9, 4, 5
    fb = basis.FourierBasis(K, basis.Domain(1.3, 0.7))
    pos = (torch.rand(S, M, T, 2, dtype=torch.float64, generator=g)
           * torch.tensor([1.3, 0.7], dtype=torch.float64)).requires_grad_()
    w = torch.rand(S, C, M, T, dtype=torch.float64, generator=g)
    w[0, 1] = 0.0  # a channel without samples
    w[2, :, 1] = 0.0  # a padded agent
    w.requires_grad_()
    xi = torch.randn(S, C, K, K, dtype=torch.float64, generator=g) * 0.1
    out = []
    for fused in (True, False):
        if fused:
            phi = pooled_ergodic_metric(fb, pos, w, xi)
        else:  # plain autograd: einsum contraction, normalisation, metric
            phi = _reference_metric([], fb)(pos, w, xi, None, None)
        probe = torch.linspace(0.5, 2.0, phi.numel(), dtype=phi.dtype).reshape(phi.shape)
        out.append((phi.detach(), *torch.autograd.grad((phi * probe).sum(), (pos, w))))
    for a, b in zip(*out, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-13)
    # gradcheck away from the empty channel (c jumps from 0 when its weight becomes positive)
    w_pos = (w.detach() + 0.1).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda p, ww: pooled_ergodic_metric(fb, p, ww, xi), (pos, w_pos), eps=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match="weights must have shape"):
        pooled_ergodic_metric(fb, pos, w.permute(0, 2, 3, 1), xi)


def test_pooled_ergodic_metric_promotes_dtypes_and_differentiates_the_targets():
    """float32 positions with float64 targets give a float64 metric (as autograd's promotion
    would) and a working backward; the targets get ``dPhi/dxi`` like the two-step path."""
    from ergosense.core.metric import pooled_ergodic_metric

    g = torch.Generator().manual_seed(6)
    fb = basis.FourierBasis(4)
    pos = torch.rand(2, 2, 6, 2, generator=g).requires_grad_()  # float32
    w = torch.rand(2, 3, 2, 6, generator=g).requires_grad_()
    xi = (0.1 * torch.randn(2, 3, 4, 4, generator=g, dtype=torch.float64)).requires_grad_()
    phi = pooled_ergodic_metric(fb, pos, w, xi)
    assert phi.dtype == torch.float64
    gp, gw, gxi = torch.autograd.grad(phi.sum(), (pos, w, xi))
    assert gp.dtype == torch.float32 and gw.dtype == torch.float32
    ref = _reference_metric([], fb)(pos.double(), w.double(), xi, None, None)
    rp, rw, rxi = torch.autograd.grad(ref.sum(), (pos, w, xi))
    torch.testing.assert_close(phi, ref, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(gxi, rxi, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(gp, rp, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(gw, rw, rtol=1e-4, atol=1e-5)


def test_cached_tables_are_normal_tensors_and_weights_hands_out_copies():
    """Tables first built under inference mode still work with autograd later, and editing the
    tensor that ``FourierBasis.metric_weights`` returns changes nothing else."""
    fb = basis.FourierBasis(7, basis.Domain(1.7, 0.9))  # a size no other test uses
    with torch.inference_mode():
        fb.metric_weights()
        basis.axis_tables(7, (1.7, 0.9), torch.float64, "cpu")
    pos = torch.rand(1, 1, 5, 2, dtype=torch.float64).requires_grad_()
    w = torch.ones(1, 1, 5, 1, dtype=torch.float64)
    c = fb.trajectory_coefficients(pos, w)
    ergodic_metric(c, torch.zeros_like(c), fb.metric_weights()).sum().backward()  # no error
    assert pos.grad is not None
    fb.metric_weights().mul_(0.0)
    assert float(fb.metric_weights().sum()) > 0
