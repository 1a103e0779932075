"""Closed-loop missions (SPEC 10): past statistics, the belief, the rounds' constraints, and the
mission's invariances."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
import torch

import ergosense as es
from ergosense.core.objective import coverage_terms
from ergosense.maps import perturb_maps, synthetic_maps
from ergosense.mission import MapBelief, MissionSettings, past_statistics, run_mission
from ergosense.mission.loop import _top_up
from ergosense.mission.measurement import measure, noise_field

TRUTH = synthetic_maps(3, grid=16, seed=3)
PRIOR = perturb_maps(TRUTH, 0.5, 2.0, 0, np.arange(3))
TEAMS = [np.ones((1, 3), bool), np.array([[1, 0, 1], [0, 1, 0]], bool), np.ones((3, 3), bool)]


def problem(maps=PRIOR, budget=(0.3, 0.5, 0.25), T=16, dtype=torch.float64, **kw):
    return es.make_problem(maps, TEAMS, list(budget), K=4, T=T, seeds=[4, 5, 6], dtype=dtype,
                           **kw)


def mission(p, method="mosse_systematic_polish", rounds=3, truth=TRUTH, prior=PRIOR,
            plan_on="belief", **kw):
    settings = kw.pop("settings", es.SolverSettings(iterations=12))
    m = MissionSettings(enabled=True, rounds=rounds, **kw)
    E = p.n_setups
    return run_mission(p, truth[:E], prior[:E], method, settings, m, seed=0,
                       setup_ids=np.arange(E), element_setup=np.arange(E), plan_on=plan_on)


def test_past_statistics_make_the_terms_cover_the_whole_mission():
    """Coverage of the future part with the executed part as past sums == coverage of the whole
    trajectory, value and gradient (float64)."""
    p = problem()
    g = torch.Generator().manual_seed(0)
    x = torch.rand(3, 3, 16, 2, generator=g, dtype=torch.float64)
    onboard = (p.sensor_mask & p.agent_mask[..., None]).to(torch.float64)[:, :, None, :]
    lam = torch.rand(3, 3, 16, 3, generator=g, dtype=torch.float64) * onboard
    lam[:, :, :6] = (lam[:, :, :6] > 0.6).to(torch.float64) * onboard  # executed: binary
    for normalisation in ("per_sensor", "pooled"):
        whole = coverage_terms(p, x, lam, normalisation)
        sub = replace(p, T=10, past=past_statistics(p, x[:, :, :6], lam[:, :, :6] > 0))
        xf = x[:, :, 6:].clone().requires_grad_()
        lf = lam[:, :, 6:].clone().requires_grad_()
        part = coverage_terms(sub, xf, lf, normalisation)
        for a, b in zip(whole, part, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-14)
        xw = x.clone().requires_grad_()
        lw = lam.clone().requires_grad_()
        full = coverage_terms(p, xw, lw, normalisation)
        gw = torch.autograd.grad(full[0].sum() + full[1].sum(), (xw, lw))
        gp = torch.autograd.grad(part[0].sum() + part[1].sum(), (xf, lf))
        torch.testing.assert_close(gp[0], gw[0][:, :, 6:], rtol=1e-10, atol=1e-12)
        torch.testing.assert_close(gp[1], gw[1][:, :, 6:], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("trend_mean", [(0.0, 0.0), (0.3, -0.6)])
@pytest.mark.parametrize("residual", ["additive", "log"])
def test_belief_with_a_trend_equals_the_gp_with_the_trend_in_its_kernel(residual, trend_mean):
    """The marginalised linear trend (``closed_loop.trend``) against the brute-force GP whose
    kernel holds it, ``k + H diag(b) H^T``, and whose mean is ``H mu`` (``trend_mean``; Rasmussen
    & Williams sec. 2.7), in float64: the posterior map, its sd, the trend's learnt
    coefficients ``mu + diag(b) H^T K^-1 (r - H mu)`` and the evidence of every candidate of
    the fit."""
    from ergosense.belief.selection import evidence_grid
    from ergosense.mission.measurement import Observations

    prior = torch.as_tensor(PRIOR[:1], dtype=torch.float64)  # (1, 3, 16, 16)
    scale = prior.amax(dim=(-2, -1))
    c = 0.05 * scale
    s = MissionSettings(enabled=True, length_scale=0.15, kernel_sd=0.4, fit=False,
                        residual=residual, trend=True, trend_sd=(0.7, 1.3), trend_shared=0.0,
                        trend_mean=trend_mean)
    belief = MapBelief(prior, scale, [0.05, 0.1, 0.2], s, (1.0, 1.0))
    mu = np.array(trend_mean)
    g = np.random.default_rng(3)
    x = torch.as_tensor(g.uniform(0, 1, (3, 9, 2)))
    y = torch.as_tensor(g.uniform(0.05, 1, (3, 9))) * scale[0][:, None]
    mask = torch.ones(3, 9, dtype=torch.bool)
    mask[1, 6:] = False
    mean, sd = belief.posterior(Observations(x, y, mask))
    cells = (np.stack(np.meshgrid(np.arange(16), np.arange(16), indexing="ij"), -1)
             .reshape(-1, 2) + 0.5) / 16
    b = np.array([0.7, 1.3]) ** 2
    for i in range(3):
        n = int(mask[i].sum())
        xi, yi = x[i, :n].numpy(), y[i, :n].numpy()
        m_prior = PRIOR[0, i]
        S, ci = float(scale[0, i]), float(c[0, i])
        idx = np.minimum((xi * 16).astype(int), 15)
        m_train = m_prior[idx[:, 0], idx[:, 1]]
        if residual == "additive":
            feat = m_prior / S
            h_train, h_grid = m_train / S, feat.reshape(-1)
            r = (yi - m_train) / S
            noise = np.full(n, (0.05, 0.1, 0.2)[i] ** 2)
        else:
            feat = np.log(m_prior + ci)
            h_train, h_grid = np.log(m_train + ci), feat.reshape(-1)
            t = np.maximum(yi, 0) + ci
            r = np.log(t / (m_train + ci))
            # delta-method noise at the prior's value (closed_loop.noise_weight=prior)
            noise = (0.05, 0.1, 0.2)[i] ** 2 * (S / (m_train + ci)) ** 2
        w_train, w_grid = np.ones(n), np.ones(256)
        if residual == "log":  # the trend acts where the map is: m / (m + c)
            w_train, w_grid = m_train / (m_train + ci), (m_prior / (m_prior + ci)).reshape(-1)
        H = w_train[:, None] * np.stack([np.ones(n), h_train - feat.mean()], -1)
        Hq = w_grid[:, None] * np.stack([np.ones(256), h_grid - feat.mean()], -1)

        def k(a, b_):
            return 0.4 ** 2 * np.exp(-((a[:, None] - b_[None]) ** 2).sum(-1) / (2 * 0.15 ** 2))

        K = k(xi, xi) + H @ np.diag(b) @ H.T + np.diag(noise) + 1e-10 * 0.4 ** 2 * np.eye(n)
        ks = k(cells, xi) + Hq @ np.diag(b) @ H.T
        g_mean = Hq @ mu + ks @ np.linalg.solve(K, r - H @ mu)
        coef = mu + np.diag(b) @ H.T @ np.linalg.solve(K, r - H @ mu)
        learnt = belief.hyperparameters()
        np.testing.assert_allclose([learnt["trend_offset"][0, i], learnt["trend_slope"][0, i]],
                                   [coef[0], 1.0 + coef[1]], rtol=1e-8, atol=1e-12)
        g_var = 0.4 ** 2 + (Hq ** 2 * b).sum(-1) - np.einsum("qn,nm,qm->q", ks,
                                                              np.linalg.inv(K), ks)
        if residual == "additive":
            ref_mean, ref_sd = m_prior.reshape(-1) + S * g_mean, S * np.sqrt(g_var)
        else:
            base = m_prior.reshape(-1) + ci
            ref_mean = base * np.exp(g_mean) - ci
            ref_sd = base * np.exp(g_mean + g_var / 2) * np.sqrt(np.expm1(g_var))
        np.testing.assert_allclose(mean[0, i].reshape(-1).numpy(), ref_mean, rtol=1e-8,
                                   atol=1e-12)
        np.testing.assert_allclose(sd[0, i].reshape(-1).numpy(), ref_sd, rtol=1e-6,
                                   atol=1e-12)
        # the evidence with the trend marginalised, at two candidates of a grid
        for ell, sf, sn in ((0.08, 0.35, 0.05), (0.2, 1.0, 0.2)):
            Ky = (sf ** 2 * np.exp(-((xi[:, None] - xi[None]) ** 2).sum(-1) / (2 * ell ** 2))
                  + H @ np.diag(b) @ H.T + np.diag(sn ** 2 * noise / (0.05, 0.1, 0.2)[i] ** 2))
            ref = (-0.5 * r @ np.linalg.solve(Ky, r) - 0.5 * np.linalg.slogdet(Ky)[1]
                   - 0.5 * n * np.log(2 * np.pi))
            D = torch.as_tensor(noise / (0.05, 0.1, 0.2)[i] ** 2)[None]
            got = evidence_grid(torch.as_tensor(xi)[None], torch.as_tensor(r)[None],
                                torch.ones(1, n, dtype=torch.bool), length_scales=[ell],
                                signal_sds=[sf], noise_sds=[sn], noise_weight=D,
                                trend=(torch.as_tensor(H)[None], torch.as_tensor(b)[None]))
            np.testing.assert_allclose(got.item(), ref, rtol=1e-9)
            args = (torch.as_tensor(xi)[None], torch.as_tensor(r)[None],
                    torch.ones(1, n, dtype=torch.bool))
            kw = dict(length_scales=[ell], signal_sds=[sf], noise_sds=[sn], noise_weight=D)
            both = evidence_grid(*args, **kw, trend=(torch.as_tensor(H)[None],
                                                     torch.as_tensor(b)[None]),
                                 with_and_without=True)
            assert torch.equal(both[..., 1], got)  # the same numbers from one decomposition
            assert torch.equal(both[..., 0], evidence_grid(*args, **kw))


def test_belief_equals_a_closed_form_gp_with_the_prior_as_mean():
    prior = torch.as_tensor(PRIOR[:1], dtype=torch.float64)  # (1, 3, 16, 16)
    scale = prior.amax(dim=(-2, -1))
    s = MissionSettings(enabled=True, length_scale=0.15, kernel_sd=0.4, fit=False,
                        residual="additive", trend=False)
    belief = MapBelief(prior, scale, [0.05, 0.1, 0.2], s, (1.0, 1.0))
    g = np.random.default_rng(1)
    x = torch.as_tensor(g.uniform(0, 1, (3, 7, 2)))
    y = torch.as_tensor(g.uniform(0, 1, (3, 7)))
    from ergosense.mission.measurement import Observations

    mask = torch.ones(3, 7, dtype=torch.bool)
    mask[2, 5:] = False
    mean, sd = belief.posterior(Observations(x, y, mask))
    for i in range(3):
        n = int(mask[i].sum())
        xi, yi = x[i, :n].numpy(), y[i, :n].numpy()
        sf2 = (0.4 * float(scale[0, i])) ** 2
        sn2 = ([0.05, 0.1, 0.2][i] * float(scale[0, i])) ** 2

        def k(a, b, sf2=sf2):
            return sf2 * np.exp(-((a[:, None] - b[None]) ** 2).sum(-1) / (2 * 0.15 ** 2))

        cells = (np.stack(np.meshgrid(np.arange(16), np.arange(16), indexing="ij"), -1)
                 .reshape(-1, 2) + 0.5) / 16
        m_prior = PRIOR[0, i]
        idx = np.minimum((xi * 16).astype(int), 15)
        resid = yi - m_prior[idx[:, 0], idx[:, 1]]
        K = k(xi, xi) + (sn2 + 1e-10 * sf2) * np.eye(n)
        ks = k(cells, xi)
        ref_mean = m_prior.reshape(-1) + ks @ np.linalg.solve(K, resid)
        ref_var = sf2 - np.einsum("qn,nm,qm->q", ks, np.linalg.inv(K), ks)
        np.testing.assert_allclose(mean[0, i].reshape(-1).numpy(), ref_mean, rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(sd[0, i].reshape(-1).numpy() ** 2, np.clip(ref_var, 0, None),
                                   rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("noise_weight", ["prior", "observation"])
def test_log_belief_equals_a_closed_form_gp_on_the_log_ratio(noise_weight):
    """``residual=log``: a GP on ``log((max(y, 0) + c) / (prior + c))`` with per-observation
    noise std ``s_n S / (m + c)`` (``noise_weight=prior``) or ``s_n S / t`` (``observation``)
    (brute force, numpy), its median as the map, the log-normal sd."""
    prior = torch.as_tensor(PRIOR[:1], dtype=torch.float64)
    scale = prior.amax(dim=(-2, -1))
    s = MissionSettings(enabled=True, length_scale=0.15, kernel_sd=0.4, fit=False,
                        trend=False, noise_weight=noise_weight)
    belief = MapBelief(prior, scale, [0.05, 0.1, 0.2], s, (1.0, 1.0))
    g = np.random.default_rng(4)
    x = torch.as_tensor(g.uniform(0, 1, (3, 6, 2)))
    y = torch.as_tensor(g.uniform(-0.05, 1, (3, 6)))  # a negative reading is clipped at 0
    from ergosense.mission.measurement import Observations

    mean, sd = belief.posterior(Observations(x, y, torch.ones(3, 6, dtype=torch.bool)))
    cells = (np.stack(np.meshgrid(np.arange(16), np.arange(16), indexing="ij"), -1)
             .reshape(-1, 2) + 0.5) / 16
    for i in range(3):
        S = float(scale[0, i])
        c = 0.05 * S
        xi, yi = x[i].numpy(), y[i].numpy()
        m = PRIOR[0, i].astype(np.float64)
        idx = np.minimum((xi * 16).astype(int), 15)
        t = np.maximum(yi, 0) + c
        r = np.log(t / (m[idx[:, 0], idx[:, 1]] + c))
        at = t if noise_weight == "observation" else m[idx[:, 0], idx[:, 1]] + c
        sn2 = ([0.05, 0.1, 0.2][i] * S / at) ** 2

        def k(a, b):
            return 0.16 * np.exp(-((a[:, None] - b[None]) ** 2).sum(-1) / (2 * 0.15 ** 2))

        K = k(xi, xi) + np.diag(sn2 + 1e-10 * 0.16)
        ks = k(cells, xi)
        mu = ks @ np.linalg.solve(K, r)
        v = np.clip(0.16 - np.einsum("qn,nm,qm->q", ks, np.linalg.inv(K), ks), 0, None)
        base = m.reshape(-1) + c
        np.testing.assert_allclose(mean[0, i].reshape(-1).numpy(), base * np.exp(mu) - c,
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sd[0, i].reshape(-1).numpy(),
                                   base * np.exp(mu + v / 2) * np.sqrt(np.expm1(v)),
                                   rtol=1e-6, atol=1e-12)


def test_evidence_grid_equals_the_log_density_of_each_candidate():
    from ergosense.belief.selection import evidence_grid

    g = torch.Generator().manual_seed(0)
    x = torch.rand(3, 7, 2, generator=g, dtype=torch.float64)
    r = torch.randn(3, 7, generator=g, dtype=torch.float64)
    mask = torch.ones(3, 7, dtype=torch.bool)
    mask[1, 5:] = False
    mask[2, 1:] = False
    D = torch.rand(3, 7, generator=g, dtype=torch.float64) + 0.5
    ells, sds, noises = [0.1, 0.3], [0.5, 1.0], [0.1, 0.2]
    grid = evidence_grid(x, r, mask, length_scales=ells, signal_sds=sds, noise_sds=noises,
                         noise_weight=D)
    assert grid.shape == (3, 2, 2, 2)
    for (a, ell), (b, s), (c, v) in itertools.product(enumerate(ells), enumerate(sds),
                                                      enumerate(noises)):
        for e in range(3):
            m = mask[e]
            d2 = ((x[e][m][:, None] - x[e][m][None]) ** 2).sum(-1)
            K = s * s * torch.exp(-d2 / (2 * ell * ell)) + torch.diag(v * v * D[e][m])
            ref = torch.distributions.MultivariateNormal(torch.zeros(int(m.sum()),
                                                                     dtype=torch.float64),
                                                         K).log_prob(r[e][m])
            assert float(grid[e, a, b, c]) == pytest.approx(float(ref), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("with_trend", [False, True], ids=["no-trend", "trend"])
def test_loo_grid_equals_leaving_each_sample_out(with_trend):
    """``loo_grid`` (``closed_loop.fit_score=loo``) against the brute force: every real point
    predicted by the GP conditioned on the element's other real points (the trend in the
    kernel, ``K + H diag(b) H^T``; noise weights; padded points scattered), the log densities
    summed, for every candidate of a grid, in float64."""
    from ergosense.belief.selection import loo_grid

    g = torch.Generator().manual_seed(1)
    B, n = 3, 8
    x = torch.rand(B, n, 2, generator=g, dtype=torch.float64)
    r = torch.randn(B, n, generator=g, dtype=torch.float64)
    mask = torch.ones(B, n, dtype=torch.bool)
    mask[1, [0, 4, 5]] = False
    mask[2, 2:] = False
    x[1, 4] = torch.nan  # a padded point's values are ignored
    D = torch.rand(B, n, generator=g, dtype=torch.float64) + 0.5
    H = torch.randn(B, n, 2, generator=g, dtype=torch.float64)
    b = torch.tensor([[0.5, 0.2], [1.0, 0.1], [0.3, 0.3]], dtype=torch.float64)
    ells, sds, noises = [0.1, 0.4], [0.3, 1.2], [0.05, 0.3]
    trend = (H, b) if with_trend else None
    grid = loo_grid(x, r, mask, length_scales=ells, signal_sds=sds, noise_sds=noises,
                    noise_weight=D, trend=trend)
    assert grid.shape == (B, 2, 2, 2) and torch.isfinite(grid).all()
    for (a, ell), (c, s), (d, v) in itertools.product(enumerate(ells), enumerate(sds),
                                                      enumerate(noises)):
        for e in range(B):
            m = mask[e]
            xe, re = x[e][m], r[e][m]
            d2 = ((xe[:, None] - xe[None]) ** 2).sum(-1)
            K = s * s * torch.exp(-d2 / (2 * ell * ell)) + torch.diag(v * v * D[e][m])
            if with_trend:
                He = H[e][m]
                K = K + He @ torch.diag(b[e]) @ He.T
            ref = 0.0
            for p in range(int(m.sum())):
                o = torch.arange(int(m.sum())) != p
                k = K[p, o]
                mu = k @ torch.linalg.solve(K[o][:, o], re[o])
                var = K[p, p] - k @ torch.linalg.solve(K[o][:, o], k)
                ref += float(torch.distributions.Normal(mu, var.sqrt()).log_prob(re[p]))
            assert float(grid[e, a, c, d]) == pytest.approx(ref, rel=1e-8, abs=1e-8)
    if with_trend:  # both variants from one decomposition, as the evidence's
        both = loo_grid(x, r, mask, length_scales=ells, signal_sds=sds, noise_sds=noises,
                        noise_weight=D, trend=trend, with_and_without=True)
        assert torch.equal(both[..., 1], grid)
        torch.testing.assert_close(both[..., 0], loo_grid(
            x, r, mask, length_scales=ells, signal_sds=sds, noise_sds=noises, noise_weight=D),
            rtol=1e-12, atol=1e-12)


def test_fit_score_loo_chooses_the_candidate_of_largest_loo_score():
    """``closed_loop.fit_score=loo``: each pair's chosen ``(l, s_f, s_n)`` maximises
    :func:`loo_grid` of its residuals (additive, no trend, no hyperprior: the residuals are
    ``(y - m) / S``), and on residuals that are part smooth, part white, the two scores choose
    differently for some pair."""
    from ergosense.belief.selection import evidence_grid, loo_grid
    from ergosense.mission.measurement import Observations, map_values

    prior = torch.as_tensor(PRIOR[:2], dtype=torch.float64)  # (2, 3, 16, 16)
    E, N = prior.shape[:2]
    scale = prior.amax(dim=(-2, -1))
    g = np.random.default_rng(5)
    n = 30
    x = torch.as_tensor(g.uniform(0, 1, (E * N, n, 2)))
    m = map_values(prior.reshape(E * N, 16, 16), x, (1.0, 1.0))
    smooth = np.sin(6 * x[..., 0].numpy()) * np.cos(4 * x[..., 1].numpy())
    white = g.standard_normal((E * N, n))
    r = torch.as_tensor(0.3 * smooth + 0.15 * white)
    y = m + scale.reshape(-1, 1) * r
    obs = Observations(x, y, torch.ones(E * N, n, dtype=torch.bool))
    chosen = {}
    for score, fn in (("evidence", evidence_grid), ("loo", loo_grid)):
        s = MissionSettings(enabled=True, residual="additive", trend=False, fit_score=score,
                            hyperprior_sd=0.0, fit_max_points=n)
        belief = MapBelief(prior, scale, [0.05] * N, s, (1.0, 1.0))
        belief.posterior(obs)
        chosen[score] = belief.hyperparameters()
        ell = torch.as_tensor(s.fit_length_scales, dtype=torch.float64)
        ksd = torch.as_tensor(s.fit_kernel_sds, dtype=torch.float64)
        noise = 0.05 * torch.as_tensor(s.fit_noise_factors, dtype=torch.float64)
        grid = fn(x, r, obs.mask, length_scales=ell, signal_sds=ksd, noise_sds=noise)
        best = grid.reshape(E * N, -1).argmax(-1)
        L, S, V = grid.shape[1:]
        np.testing.assert_allclose(chosen[score]["length_scale"].reshape(-1),
                                   ell[best // (S * V)].numpy())
        np.testing.assert_allclose(chosen[score]["kernel_sd"].reshape(-1),
                                   ksd[(best // V) % S].numpy())
        np.testing.assert_allclose(chosen[score]["noise_sd"].reshape(-1),
                                   noise[best % V].numpy())
    assert not all(np.array_equal(chosen["evidence"][k], chosen["loo"][k])
                   for k in ("length_scale", "kernel_sd", "noise_sd"))
    with pytest.raises(ValueError, match="fit_score"):
        MissionSettings(enabled=True, fit_score="cv")


def _scattered_observations(E, N, counts, seed=2):
    """Observations of ``E N`` pairs with the given counts, real points scattered among padding
    (as rounds append them)."""
    from ergosense.mission.measurement import Observations

    g = np.random.default_rng(seed)
    n = 2 * max(counts) + 3
    mask = np.zeros((E * N, n), bool)
    for b, c in enumerate(counts):
        mask[b, np.sort(g.choice(n, c, replace=False))] = True
    x = torch.as_tensor(g.uniform(0, 1, (E * N, n, 2)))
    y = torch.as_tensor(g.uniform(0, 1, (E * N, n)))
    return Observations(x, y, torch.as_tensor(mask))


def test_count_groups_pad_little_and_compact_keeps_the_points():
    from ergosense.belief.groups import compact, count_groups, padded_count

    sizes = [padded_count(c) for c in range(1, 2000)]
    assert all(s >= c for c, s in zip(range(1, 2000), sizes, strict=True))
    assert all(s <= max(8, 1.5 * c) for c, s in zip(range(1, 2000), sizes, strict=True))
    assert padded_count(0) == 0 and sorted(set(sizes))[:6] == [8, 12, 16, 24, 32, 48]
    obs = _scattered_observations(2, 3, [0, 5, 30, 9, 13, 1])
    mask, x, y = compact(obs.mask, obs.x, obs.y)
    assert mask.shape[1] == padded_count(30)
    for b in range(6):
        c = int(obs.mask[b].sum())
        assert mask[b, :c].all() and not mask[b, c:].any()
        assert torch.equal(x[b, :c], obs.x[b][obs.mask[b]])
        assert torch.equal(y[b, :c], obs.y[b][obs.mask[b]])
        assert not x[b, c:].any() and not y[b, c:].any()
    groups = count_groups(mask)
    assert [n for _, n in groups] == [8, 12, 16, 32]  # counts 1 and 5 | 9 | 13 | 30
    assert sorted(sum((i.tolist() for i, _ in groups), [])) == [1, 2, 3, 4, 5]


def test_grouped_belief_equals_one_padded_batch_and_fits_by_brute_force():
    """The belief by count groups == one exact batch padded to the largest count (fit off), the
    fitted hyperparameters are each pair's argmax of the evidence over the grid (pairs without
    observations keep the configured ones), and an element's posterior does not depend on the
    other elements of its batch."""
    from ergosense.belief import exact_grid_posterior, log_marginal_likelihood
    from ergosense.mission.measurement import Observations, map_values

    prior = torch.as_tensor(PRIOR[:2], dtype=torch.float64)  # (2, 3, 16, 16)
    scale = prior.amax(dim=(-2, -1))
    counts = [0, 5, 30, 9, 13, 1]
    obs = _scattered_observations(2, 3, counts)
    lengths = (1.0, 1.0)
    flat = prior.reshape(6, 16, 16)
    fixed = MissionSettings(enabled=True, fit=False, residual="additive", trend=False)
    belief = MapBelief(prior, scale, [0.05], fixed, lengths)
    mean, sd = belief.posterior(obs)
    ref_mean, ref_var = exact_grid_posterior(
        obs.x, obs.y, obs.mask, belief.centres, length_scale=fixed.length_scale,
        signal_var=((fixed.kernel_sd * scale) ** 2).reshape(6),
        noise_var=((0.05 * scale) ** 2).reshape(6),
        mean_train=map_values(flat, obs.x, lengths), prior_map=flat)
    torch.testing.assert_close(mean.reshape(6, 16, 16), ref_mean, rtol=1e-11, atol=1e-12)
    torch.testing.assert_close(sd.reshape(6, 16, 16) ** 2, ref_var, rtol=1e-9, atol=1e-12)

    fitted = MissionSettings(enabled=True, residual="additive", fit_noise_factors=(1.0, 3.0),
                             trend=False)
    belief = MapBelief(prior, scale, [0.05], fitted, lengths)
    mean, sd = belief.posterior(obs)
    h = fitted.hyperprior_sd
    for b, c in enumerate(counts):
        e, i = divmod(b, 3)
        if c == 0:
            assert belief.length_scale[e, i] == fitted.length_scale
            assert belief.kernel_sd[e, i] == fitted.kernel_sd
            assert belief.noise_sd[e, i] == 0.05
            continue
        x = obs.x[b][obs.mask[b]][None]
        y = obs.y[b][obs.mask[b]][None]
        m = map_values(flat[b:b + 1], x, lengths)
        S = float(scale[e, i])
        score = {(ell, ksd, f * 0.05): float(log_marginal_likelihood(
            x, y, None, length_scale=ell, signal_var=(ksd * S) ** 2,
            noise_var=(f * 0.05 * S) ** 2, mean_train=m, jitter=0)[0])
            - (np.log(ell / fitted.length_scale) ** 2 + np.log(ksd / fitted.kernel_sd) ** 2
               + np.log(f) ** 2) / (2 * h * h)
            for ell in fitted.fit_length_scales for ksd in fitted.fit_kernel_sds
            for f in fitted.fit_noise_factors}
        got = (float(belief.length_scale[e, i]), float(belief.kernel_sd[e, i]),
               float(belief.noise_sd[e, i]))
        assert got == pytest.approx(max(score, key=score.get), rel=1e-12)
    sub = Observations(obs.x[3:], obs.y[3:], obs.mask[3:])
    for settings in (fitted, MissionSettings(enabled=True, fit_noise_factors=(1.0, 3.0))):
        mean, sd = MapBelief(prior, scale, [0.05], settings, lengths).posterior(obs)
        mean1, sd1 = MapBelief(prior[1:], scale[1:], [0.05], settings, lengths).posterior(sub)
        assert torch.equal(mean1[0], mean[1]) and torch.equal(sd1[0], sd[1])


def test_measurements_are_the_true_map_plus_seeded_noise():
    p = problem(T=8)
    x = p.starts[:, :, None].expand(3, 3, 8, 2)
    samples = torch.zeros(3, 3, 8, 3, dtype=torch.bool)
    samples[1, 1, 3, 1] = True
    eps = torch.as_tensor(noise_field(0, [0, 1, 2], 3, 8, 3))
    scale = torch.ones(3, 3)
    obs = measure(x, samples, torch.as_tensor(TRUTH), scale, torch.tensor([0.0, 0.5, 0.0]), eps,
                  (1.0, 1.0))
    b = 1 * 3 + 1
    assert obs.mask.sum() == 1 and bool(obs.mask[b, 0])
    cell = np.minimum((p.starts[1, 1].numpy() * 16).astype(int), 15)
    expected = TRUTH[1, 1, cell[0], cell[1]] + 0.5 * float(eps[1, 1, 3, 1])
    assert float(obs.y[b, 0]) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_array_equal(noise_field(0, [1], 3, 8, 3)[0], eps[1].numpy())
    # the documented stream: default_rng([seed, setup, 6, agent])
    np.testing.assert_array_equal(noise_field(4, [5], 2, 8, 3)[0, 1],
                                  np.random.default_rng([4, 5, 6, 1]).standard_normal((8, 3)))


@pytest.mark.parametrize("method", ["mosse_systematic_polish", "mosse_free", "uniform",
                                    "heuristic", "greedy"])
def test_every_round_keeps_the_budget_and_the_constraints(method):
    p = problem(budget=(0.9, 0.5, 0.25))
    m = mission(p, method, rounds=4)
    assert m.boundaries == [0, 4, 8, 12, 16]
    n = p.n_samples
    assert m.samples.sum(dim=(1, 2, 3)).tolist() == n.tolist()  # exactly n over the mission
    onboard = (p.sensor_mask & p.agent_mask[..., None])[:, :, None, :]
    assert not (m.samples & ~onboard).any()
    assert m.samples.sum(-1).max() <= 1  # one sensor per agent and time
    steps = torch.linalg.vector_norm(m.positions.diff(dim=2), dim=-1)
    assert float(steps[p.agent_mask].max()) <= p.u_max * p.dt * (1 + 1e-9)
    torch.testing.assert_close(m.positions[:, :, 0], p.starts)
    counts = [r.n_samples.sum(-1) for r in m.rounds]
    assert all(np.all(a <= b) for a, b in zip(counts, counts[1:], strict=False))
    assert counts[-1].tolist() == n.tolist()
    assert all(np.isfinite(r.metric).all() and np.isfinite(r.belief_rmse).all()
               for r in m.rounds)


def test_top_up_fills_free_onboard_slots_best_first():
    p = problem(T=4)
    samples = torch.zeros(3, 3, 4, 3, dtype=torch.bool)
    samples[1, 0, 0, 0] = True
    scores = torch.zeros(3, 3, 4, 3, dtype=torch.float64)
    scores[1, 0, 0, 2] = 9.0  # the slot is taken by another sensor: skipped
    scores[1, 1, 2, 1] = 5.0
    out = _top_up(samples, torch.tensor([0, 2, 0]), scores, p)
    assert out.sum().item() == 3 and bool(out[1, 1, 2, 1]) and not bool(out[1, 0, 0, 2])
    assert out.sum(-1).max() <= 1 and torch.equal(out[0], samples[0])


@pytest.mark.parametrize("plan_on, trend_mean", [("prior_map", (0.0, -0.6)),
                                                  ("belief", (0.0, 0.0))])
def test_one_round_is_the_offline_plan_on_the_prior(plan_on, trend_mean):
    """R = 1 on the prior map is the offline plan, bitwise; so is the closed loop's R = 1
    when the belief before any sample is the prior map (the trend's prior mean 0)."""
    p = problem().with_combined(np.full(3, 1 / 3))  # xi' as the mission recomputes it
    m = mission(p, rounds=1, plan_on=plan_on, trend_mean=trend_mean)
    offline = es.solve(p, "mosse_systematic_polish", es.SolverSettings(iterations=12))
    torch.testing.assert_close(m.positions, offline.positions, rtol=0, atol=0)
    assert torch.equal(m.samples, offline.samples)
    ev = es.evaluate(p.with_maps(TRUTH), offline.positions, offline.samples)
    np.testing.assert_allclose(m.rounds[0].metric, ev.metric, rtol=1e-12)


def test_round_zero_plans_on_the_belief_before_any_sample():
    """With the trend's prior mean (the default) the belief before any sample is the prior
    flattened, ``(m + c) exp(G mu) - c``: round 0 of the closed loop and of the belief held at
    it (``replan_prior``) plan on that map's planning map, the offline plan on the prior map
    as given."""
    from ergosense.mission.measurement import Observations

    p = problem().with_combined(np.full(3, 1 / 3))
    s = MissionSettings(enabled=True, rounds=1)
    assert s.prior_differs and not replace(s, trend_mean=(0.0, 0.0)).prior_differs
    prior = torch.as_tensor(PRIOR[:3], dtype=torch.float64)
    scale = prior.amax(dim=(-2, -1))
    b = MapBelief(prior, scale, s.noise_of(3), s, (1.0, 1.0))
    none = Observations(torch.zeros(9, 0, 2, dtype=torch.float64),
                        torch.zeros(9, 0, dtype=torch.float64), torch.zeros(9, 0, dtype=torch.bool))
    mean, sd = b.posterior(none)
    index = torch.arange(9)
    G = b._trend_grid(index).reshape(3, 3, 2, *prior.shape[-2:])
    c = 0.05 * scale[..., None, None]
    mu = torch.as_tensor(s.trend_mean, dtype=torch.float64)
    torch.testing.assert_close(mean, (prior + c) * torch.exp((G * mu[:, None, None]).sum(2)) - c,
                               rtol=1e-12, atol=1e-15)
    flattened = p.with_maps(b.planning_maps(mean, sd, 0).numpy())
    expected = es.solve(flattened, "mosse_systematic_polish", es.SolverSettings(iterations=12))
    for plan_on in ("belief", "prior"):
        m = mission(p, rounds=1, plan_on=plan_on)
        assert torch.equal(m.samples, expected.samples), plan_on
        torch.testing.assert_close(m.positions, expected.positions, rtol=0, atol=0)
    raw = mission(p, rounds=1, plan_on="prior_map")
    assert not torch.equal(raw.positions, expected.positions)


def test_a_shared_initial_belief_changes_no_mission():
    """A mission given another mission's belief before any sample (``initial_belief``, as the
    missions of one cell share it) is the mission that computes its own, bit for bit, whatever
    it plans on and whether it learns."""
    p = problem()
    settings = es.SolverSettings(iterations=8)
    # with prior samples the belief before any round is fitted to them
    for m in (MissionSettings(enabled=True, rounds=3),
              MissionSettings(enabled=True, rounds=3, prior_samples=4)):
        _shared_initial_belief_changes_nothing(p, settings, m)


def _shared_initial_belief_changes_nothing(p, settings, m):
    assert m.prior_differs  # the belief before any sample is not the prior map itself

    def run(plan_on, learn, initial=None, mission_settings=m):
        return run_mission(p, TRUTH[:3], PRIOR[:3], "mosse_systematic_polish", settings,
                           mission_settings, seed=0, setup_ids=np.arange(3),
                           element_setup=np.arange(3), plan_on=plan_on, learn=learn,
                           initial_belief=initial)

    first = run("belief", True)
    mean, sd = first.initial_belief
    assert mean.shape == sd.shape == (3, 3, *PRIOR.shape[-2:]) and mean.dtype == torch.float64
    one = replace(m, rounds=1, map="mean")
    for plan_on, learn, ms in (("belief", True, m), ("prior", False, m),
                               ("truth", False, m), ("prior_map", True, one)):
        own, shared = run(plan_on, learn, None, ms), run(plan_on, learn, first.initial_belief, ms)
        assert torch.equal(own.positions, shared.positions), plan_on
        assert torch.equal(own.samples, shared.samples), plan_on
        np.testing.assert_array_equal(own.belief_mean, shared.belief_mean)
        np.testing.assert_array_equal(own.belief_sd, shared.belief_sd)
        for a, b in zip(own.rounds, shared.rounds, strict=True):
            np.testing.assert_array_equal(a.metric, b.metric)
            np.testing.assert_array_equal(a.belief_rmse, b.belief_rmse)
            np.testing.assert_array_equal(a.posterior_sd, b.posterior_sd)
            for name, value in a.hyperparameters.items():
                np.testing.assert_array_equal(value, b.hyperparameters[name])


@pytest.mark.parametrize("method", ["mosse_systematic_polish", "uniform"])
def test_replanning_on_the_true_maps_costs_nothing(method):
    """The oracle control: R = 4 rounds planned on the true maps (later rounds warm-started, the
    mission's Adam steps 2x the offline plan's) end no more than 1 % worse than the offline plan
    on the true maps, median over setups."""
    maps = synthetic_maps(6, grid=16, seed=5)
    prior = perturb_maps(maps, 1.0, 2.0, 0, np.arange(6))
    teams = [np.ones((2, 3), bool)] * 6
    p = es.make_problem(prior, teams, 0.4, K=6, T=40, seeds=list(range(6)), dtype=torch.float64)
    settings = es.SolverSettings(iterations=150)

    def run(rounds):
        m = MissionSettings(enabled=True, rounds=rounds, replan_iterations=50)
        return run_mission(p, maps, prior, method, settings, m, seed=0, setup_ids=np.arange(6),
                           element_setup=np.arange(6), plan_on="truth", learn=False)

    one, four = run(1), run(4)
    ratio = four.rounds[-1].metric.mean(-1) / one.rounds[-1].metric.mean(-1)
    assert np.median(ratio) <= 1.01, ratio
    assert np.isnan(four.rounds[-1].belief_rmse).all()


def test_a_setups_rounds_do_not_depend_on_the_batch_and_rerun_is_identical():
    p = problem()
    full = mission(p, rounds=3)
    again = mission(p, rounds=3)
    assert torch.equal(full.positions, again.positions) and torch.equal(full.samples,
                                                                        again.samples)
    for s in range(3):
        sub = p.select([s])
        one = run_mission(sub, TRUTH[s:s + 1], PRIOR[s:s + 1], "mosse_systematic_polish",
                          es.SolverSettings(iterations=12), MissionSettings(enabled=True,
                                                                            rounds=3),
                          seed=0, setup_ids=np.array([s]), element_setup=np.array([0]))
        m = int(p.team_sizes[s])
        torch.testing.assert_close(one.positions[0], full.positions[s, :m], rtol=0, atol=1e-9)
        assert torch.equal(one.samples[0], full.samples[s, :m])
        np.testing.assert_allclose(one.rounds[-1].belief_rmse[0], full.rounds[-1].belief_rmse[s],
                                   rtol=1e-9)


def test_ucb_prior_samples_and_reduced_rank_run():
    p = problem()
    m = mission(p, rounds=2, map="ucb", kappa=2.0, prior_samples=4, belief="reduced_rank",
                n_basis=8, margin=0.2)
    assert m.samples.sum(dim=(1, 2, 3)).tolist() == p.n_samples.tolist()
    assert m.belief_mean.shape == (2, 3, 3, 16, 16)
    with pytest.raises(ValueError, match="closed_loop.rounds=20 needs T >= 21"):
        mission(p, rounds=20)
    with pytest.raises(ValueError, match="closed_loop.noise has 2 values; expected 1 or 3"):
        mission(p, rounds=2, noise=(0.1, 0.2))
    with pytest.raises(ValueError, match="unknown closed_loop.map 'max'"):
        MissionSettings(map="max")


@pytest.mark.parametrize("one_at_a_time", [True, False])
def test_top_up_equals_greedy_best_free_slot_first(one_at_a_time):
    """``_top_up`` (through the projection's slot rule) == adding one sample at a time at the
    best free slot, earliest first among ties (scores with ties, and no scores)."""
    p = problem(T=6, one_sensor_at_a_time=one_at_a_time)
    g = np.random.default_rng(3)
    samples = torch.as_tensor(g.uniform(size=(3, 3, 6, 3)) < 0.2)
    onboard = (p.sensor_mask & p.agent_mask[..., None])[:, :, None, :]
    samples &= onboard
    if one_at_a_time:
        first = samples.to(torch.int8).argmax(-1, keepdim=True)
        samples &= torch.zeros_like(samples).scatter_(-1, first, True)
    need = torch.tensor([2, 5, 40])  # the last more than there are free slots
    for scores in (None, torch.as_tensor(g.integers(0, 3, (3, 3, 6, 3)), dtype=torch.float64)):
        got = _top_up(samples, need, scores, p)
        ref = samples.clone()
        order = torch.zeros(3, 3, 6, 3, dtype=torch.float64) if scores is None else scores
        order = order - 1e-9 * torch.arange(6, dtype=torch.float64)[None, None, :, None]
        for e in range(3):
            for _ in range(int(need[e])):
                free = onboard[e].expand(3, 6, 3) & ~ref[e]
                if one_at_a_time:
                    free &= ~ref[e].any(-1, keepdim=True)
                if not free.any():
                    break
                k = int(torch.argmax(torch.where(free, order[e], -torch.inf)))
                ref[e].view(-1)[k] = True
        assert torch.equal(got, ref)


def test_a_trend_shared_by_the_sensors_equals_the_joint_gp_of_an_element():
    """``closed_loop.trend_shared``: each pair's trend coefficients ``beta_0 + e_i``, ``beta_0``
    common to an element's sensors. Against the brute-force GP of an element's sensors jointly
    (float64): block-diagonal per-sensor kernels holding ``H_i diag(b_e) H_i^T``, plus
    ``H diag(b_0) H^T`` across all of them; elements independent; a pair without observations
    still learns from its element's other sensors; the coefficients' prior mean ``mu``
    (``trend_mean``) is the mean ``H mu`` of every sensor's residual."""
    from ergosense.mission.measurement import Observations

    share = 0.6
    prior = torch.as_tensor(PRIOR[:2], dtype=torch.float64)  # (2, 3, 16, 16)
    scale = prior.amax(dim=(-2, -1))
    c = 0.05 * scale
    noises = (0.05, 0.1, 0.2)
    s = MissionSettings(enabled=True, length_scale=0.15, kernel_sd=0.4, fit=False,
                        trend=True, trend_sd=(0.7, 1.3), trend_shared=share,
                        trend_mean=(0.2, -0.5))
    belief = MapBelief(prior, scale, list(noises), s, (1.0, 1.0))
    mu = np.array([0.2, -0.5])
    g = np.random.default_rng(5)
    x = torch.as_tensor(g.uniform(0, 1, (6, 9, 2)))
    y = torch.as_tensor(g.uniform(0.05, 1, (6, 9))) * scale.reshape(6)[:, None]
    mask = torch.ones(6, 9, dtype=torch.bool)
    mask[1, 6:] = False
    mask[5] = False  # element 1, sensor 2: no observation
    mean, sd = belief.posterior(Observations(x, y, mask))
    cells = (np.stack(np.meshgrid(np.arange(16), np.arange(16), indexing="ij"), -1)
             .reshape(-1, 2) + 0.5) / 16
    b = np.array([0.7, 1.3]) ** 2
    b0, be = share * b, (1 - share) * b

    def k(a, b_):
        return 0.4 ** 2 * np.exp(-((a[:, None] - b_[None]) ** 2).sum(-1) / (2 * 0.15 ** 2))

    for e in range(2):
        parts = []
        for i in range(3):
            p = 3 * e + i
            n = int(mask[p].sum())
            xi, yi = x[p, :n].numpy(), y[p, :n].numpy()
            m_prior = PRIOR[e, i]
            ci = float(c[e, i])
            idx = np.minimum((xi * 16).astype(int), 15)
            m_train = m_prior[idx[:, 0], idx[:, 1]]
            feat = np.log(m_prior + ci)
            r = np.log((np.maximum(yi, 0) + ci) / (m_train + ci))
            noise = noises[i] ** 2 * (float(scale[e, i]) / (m_train + ci)) ** 2
            w_train, w_grid = m_train / (m_train + ci), (m_prior / (m_prior + ci)).reshape(-1)
            H = w_train[:, None] * np.stack([np.ones(n), np.log(m_train + ci) - feat.mean()], -1)
            Hq = w_grid[:, None] * np.stack([np.ones(256), feat.reshape(-1) - feat.mean()], -1)
            parts.append((xi, r, noise, H, Hq, m_prior, ci))
        sizes = [len(q[1]) for q in parts]
        offsets = np.cumsum([0] + sizes)
        H_all = np.concatenate([q[3] for q in parts])
        K = H_all @ np.diag(b0) @ H_all.T
        for i, (xi, r, noise, H, *_rest) in enumerate(parts):
            sl = slice(offsets[i], offsets[i + 1])
            K[sl, sl] += (k(xi, xi) + H @ np.diag(be) @ H.T + np.diag(noise)
                          + 1e-10 * 0.4 ** 2 * np.eye(len(r)))
        r_all = np.concatenate([q[1] for q in parts])
        for i, (xi, _r, _noise, H, Hq, m_prior, ci) in enumerate(parts):
            ks = Hq @ np.diag(b0) @ H_all.T
            ks[:, offsets[i]:offsets[i + 1]] += k(cells, xi) + Hq @ np.diag(be) @ H.T
            g_mean = Hq @ mu + ks @ np.linalg.solve(K, r_all - H_all @ mu)
            g_var = 0.4 ** 2 + (Hq ** 2 * b).sum(-1) - np.einsum("qn,nm,qm->q", ks,
                                                                  np.linalg.inv(K), ks)
            base = m_prior.reshape(-1) + ci
            np.testing.assert_allclose(mean[e, i].reshape(-1).numpy(),
                                       base * np.exp(g_mean) - ci, rtol=1e-8, atol=1e-12)
            np.testing.assert_allclose(sd[e, i].reshape(-1).numpy(),
                                       base * np.exp(g_mean + g_var / 2) * np.sqrt(np.expm1(g_var)),
                                       rtol=1e-6, atol=1e-12)
    # the pair without observations moved: it learnt from its element's other sensors
    assert not torch.allclose(mean[1, 2], prior[1, 2])


def test_a_shared_trend_with_one_member_is_the_unshared_trend():
    """One pair per set: ``beta_0 + e`` is one Gaussian of variance ``b_0 + b_e``, so the
    shared correction (:func:`ergosense.belief.exact.shared_trend`) gives the unshared
    posterior with the summed variance (float64)."""
    from ergosense.belief.exact import exact_grid_posterior, shared_trend

    g = np.random.default_rng(7)
    B, n = 4, 7
    x = torch.as_tensor(g.uniform(0, 1, (B, n, 2)))
    r = torch.as_tensor(g.normal(size=(B, n)))
    mask = torch.ones(B, n, dtype=torch.bool)
    mask[2, 4:] = False
    c = (torch.arange(8, dtype=torch.float64) + 0.5) / 8
    H = torch.as_tensor(g.normal(size=(B, n, 2)))
    Hg = torch.as_tensor(g.normal(size=(B, 2, 8, 8)))
    b0, be = torch.tensor([0.3, 0.8], dtype=torch.float64), torch.tensor([0.2, 0.5],
                                                                         dtype=torch.float64)
    kw = dict(length_scale=0.2, signal_var=0.5, noise_var=0.01, mean_train=torch.zeros(B, n),
              prior_map=torch.zeros(B, 8, 8))
    ref = exact_grid_posterior(x, r, mask, (c, c), **kw, trend=(H, Hg, (b0 + be).expand(B, 2)))
    mean, var, info = exact_grid_posterior(x, r, mask, (c, c), **kw,
                                           trend=(H, Hg, be.expand(B, 2)),
                                           trend_information=True)
    dm, dv, _ = shared_trend(*info[:3], torch.arange(B), b0)
    torch.testing.assert_close(mean + dm, ref[0], rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(var + dv, ref[1], rtol=1e-9, atol=1e-12)


def test_a_single_agent_mission_whose_first_round_is_one_step_long():
    """Regression: with one agent and a first round of one step, the executed past is one
    point and the basis' outer product was not a view-able tensor (a crash at round 1)."""
    p = es.make_problem(PRIOR[:1], [np.ones((1, 3), bool)], [0.5], K=4, T=4, seeds=[4],
                        dtype=torch.float64)
    m = run_mission(p, TRUTH[:1], PRIOR[:1], "mosse_systematic_polish",
                    es.SolverSettings(iterations=6), MissionSettings(enabled=True, rounds=3),
                    seed=0, setup_ids=np.arange(1), element_setup=np.arange(1))
    assert m.boundaries == [0, 1, 3, 4]
    assert m.samples.sum().item() == int(p.n_samples[0])


def test_mission_maps_and_settings_are_checked_by_name():
    p = problem()
    with pytest.raises(ValueError, match=r"prior_maps\[0, 0\] is zero everywhere"):
        mission(p, prior=np.zeros_like(PRIOR))
    with pytest.raises(ValueError, match=r"true_maps must have shape \(3, 3, G1, G2\) .* got "
                                         r"\(2, 3, 16, 16\)"):
        run_mission(p, TRUTH[:2], PRIOR, "uniform", es.SolverSettings(iterations=2),
                    MissionSettings(enabled=True, rounds=2), seed=0, setup_ids=np.arange(3),
                    element_setup=np.arange(3))
    assert MissionSettings(controls="oracle").controls == ("oracle",)
    assert MissionSettings(noise=np.float32(0.1)).noise == (np.float32(0.1),)
    with pytest.raises(TypeError, match=r"closed_loop.noise must be a number >= 0 or one per "
                                        r"sensor, got '0.1'"):
        MissionSettings(noise="0.1")


def test_the_reduced_rank_belief_reports_no_trend():
    p = problem()
    m = mission(p, "uniform", rounds=2, belief="reduced_rank")
    hyper = m.rounds[-1].hyperparameters
    assert not hyper["trend"].any() and np.isnan(hyper["trend_slope"]).all()
