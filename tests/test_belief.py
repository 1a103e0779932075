"""Gaussian-process beliefs (ergosense.belief): reduced-rank GP and exact GP."""

import math

import numpy as np
import pytest
import torch
from scipy.linalg import cho_factor, cho_solve

from ergosense.belief import (
    exact_posterior,
    grid_centres,
    kernel_matrix,
    lookup_map,
    posterior_variance,
    reduced_rank_posterior,
    reduced_rank_prior,
    spectral_density,
    truncated_kernel,
)

F64 = torch.float64


def _data(B=3, n=20, G=(12, 10), seed=0, lengths=(1.0, 1.0)):
    g = torch.Generator().manual_seed(seed)
    prior = torch.rand(B, *G, generator=g, dtype=F64)
    x = torch.rand(B, n, 2, generator=g, dtype=F64) * torch.tensor(lengths, dtype=F64)
    y = torch.randn(B, n, generator=g, dtype=F64)
    mask = torch.rand(B, n, generator=g) < 0.7
    mask[:, 0] = True
    return prior, x, y, mask


def _grid_points(G, lengths, B):
    x1, x2 = grid_centres(G, lengths)
    pts = torch.stack(torch.meshgrid(x1, x2, indexing="ij"), dim=-1).reshape(1, -1, 2)
    return pts.expand(B, -1, -1)


def _basis_np(x, K, lengths):
    """Brute-force ``F_k(x)`` ``(P, K*K)``, index ``k1 K + k2``, straight from the definition."""
    out = np.empty((x.shape[0], K * K))
    for k1 in range(K):
        for k2 in range(K):
            h = math.sqrt(lengths[0] * (1 if k1 == 0 else 0.5))
            h *= math.sqrt(lengths[1] * (1 if k2 == 0 else 0.5))
            out[:, k1 * K + k2] = (
                np.cos(k1 * math.pi * x[:, 0] / lengths[0])
                * np.cos(k2 * math.pi * x[:, 1] / lengths[1]) / h
            )
    return out


def _spectrum_np(K, lengths, ell, sf2, kernel):
    k = np.arange(K)
    w2 = (k[:, None] * math.pi / lengths[0]) ** 2 + (k[None, :] * math.pi / lengths[1]) ** 2
    if kernel == "se":
        S = sf2 * 2 * math.pi * ell**2 * np.exp(-0.5 * ell**2 * w2)
    else:
        S = sf2 * 10 * math.pi * 5**2.5 * ell**-5 * (5 / ell**2 + w2) ** -3.5
    return S.reshape(-1)


def _closed_form(prior, x, y, q, K, lengths, ell, sf2, sn2, kernel):
    """Float64 function-space GP with the truncated kernel ``sum_k S_k F_k F_k'`` (numpy)."""
    S = _spectrum_np(K, lengths, ell, sf2, kernel)
    fx, fq = _basis_np(x, K, lengths), _basis_np(q, K, lengths)
    Knn = (fx * S) @ fx.T + sn2 * np.eye(len(x))
    Kqn = (fq * S) @ fx.T
    kqq = ((fq**2) * S).sum(axis=1)
    G1, G2 = prior.shape
    cell = lambda p: prior[  # noqa: E731
        np.minimum((p[:, 0] * G1 / lengths[0]).astype(int), G1 - 1),
        np.minimum((p[:, 1] * G2 / lengths[1]).astype(int), G2 - 1),
    ]
    c = cho_factor(Knn, lower=True)
    mean = cell(q) + Kqn @ cho_solve(c, y - cell(x))
    var = kqq - np.einsum("qi,iq->q", Kqn, cho_solve(c, Kqn.T))
    return mean, np.sqrt(np.clip(var, 0, None))


# --------------------------------------------------------------------------------------------
# Reduced-rank GP
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kernel", ["se", "matern52"])
def test_reduced_rank_matches_closed_form_truncated_kernel(kernel):
    lengths = (1.0, 1.5)
    prior, x, y, mask = _data(lengths=lengths)
    B, K = prior.shape[0], 10
    ell, sf2, sn2 = [0.2, 0.3, 0.25], [1.0, 2.0, 0.5], [1e-2, 1e-3, 1e-1]
    post = reduced_rank_posterior(
        prior, x, y, mask, n_basis=K, length_scale=torch.tensor(ell, dtype=F64), signal_var=sf2[1],
        noise_var=torch.tensor(sn2, dtype=F64), lengths=lengths, kernel=kernel,
    )
    q = _data(B, 30, seed=1, lengths=lengths)[1]
    mean, sd = post.predict(q)
    gmean, gsd = post.predict_grid()
    qg = _grid_points(prior.shape[1:], lengths, B)
    for b in range(B):
        xb, yb = x[b][mask[b]].numpy(), y[b][mask[b]].numpy()
        on_grid = (qg[b], gmean[b].reshape(-1), gsd[b].reshape(-1))
        for pts, m, s in ((q[b], mean[b], sd[b]), on_grid):
            rm, rs = _closed_form(
                prior[b].numpy(), xb, yb, pts.numpy(), K, lengths, ell[b], sf2[1], sn2[b], kernel
            )
            np.testing.assert_allclose(m.numpy(), rm, rtol=0, atol=1e-10)
            np.testing.assert_allclose(s.numpy(), rs, rtol=0, atol=1e-10)


def test_truncated_kernel_and_weights_cov_are_consistent():
    prior, x, y, mask = _data(B=2, n=15)
    kw = dict(n_basis=8, length_scale=0.3, signal_var=1.5)
    post = reduced_rank_posterior(prior, x, y, mask, noise_var=0.05, **kw)
    q = _data(2, 7, seed=3)[1]
    phi = torch.stack([torch.from_numpy(_basis_np(q[b].numpy(), 8, (1.0, 1.0))) for b in range(2)])
    var = torch.einsum("bqm,bmn,bqn->bq", phi, post.weights_cov(), phi)
    np.testing.assert_allclose(post.predict(q)[1] ** 2, var, atol=1e-12)
    S = torch.from_numpy(_spectrum_np(8, (1.0, 1.0), 0.3, 1.5, "se"))
    expect = (phi * S) @ phi.transpose(1, 2)
    np.testing.assert_allclose(truncated_kernel(q, q, **kw), expect, atol=1e-12)


@pytest.mark.parametrize(("ell", "K"), [(0.1, 24), (0.07, 32)])
def test_reduced_rank_matches_exact_se_in_the_interior(ell, K):
    # Interior: observations and queries >= 0.3 from the walls (3 l or more), where the mirror
    # images of the Neumann kernel weigh exp(-2 (0.3)^2 / l^2) <= 2e-8, and pi K l >= 7 puts the
    # truncation beyond the SE spectrum's bulk: agreement within 1e-6.
    g = torch.Generator().manual_seed(4)
    B, n = 2, 25
    x = 0.3 + 0.4 * torch.rand(B, n, 2, generator=g, dtype=F64)
    y = torch.randn(B, n, generator=g, dtype=F64)
    q = 0.3 + 0.4 * torch.rand(B, 40, 2, generator=g, dtype=F64)
    prior = torch.zeros(B, 8, 8, dtype=F64)
    post = reduced_rank_posterior(
        prior, x, y, n_basis=K, length_scale=ell, signal_var=1.0, noise_var=1e-2
    )
    mean, sd = post.predict(q)
    emean, evar = exact_posterior(x, y, None, q, length_scale=ell, signal_var=1.0, noise_var=1e-2)
    np.testing.assert_allclose(mean, emean, atol=1e-6)
    np.testing.assert_allclose(sd, evar.sqrt(), atol=1e-6)


def test_margin_makes_the_kernel_stationary_up_to_the_walls():
    # margin 3 l: images >= 0.6 away from every point of the domain; K = 36 on the 1.6-wide box
    g = torch.Generator().manual_seed(6)
    B = 2
    x = torch.rand(B, 30, 2, generator=g, dtype=F64)
    x[:, 0] = torch.tensor([0.0, 0.0], dtype=F64)
    y = torch.randn(B, 30, generator=g, dtype=F64)
    q = torch.rand(B, 40, 2, generator=g, dtype=F64)
    q[:, :4] = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 0.6], [0.3, 1.0]], dtype=F64)
    post = reduced_rank_posterior(torch.zeros(B, 8, 8, dtype=F64), x, y, n_basis=36,
                                  length_scale=0.1, signal_var=1.0, noise_var=1e-2, margin=0.3)
    mean, sd = post.predict(q)
    emean, evar = exact_posterior(x, y, None, q, length_scale=0.1, signal_var=1.0, noise_var=1e-2)
    np.testing.assert_allclose(mean, emean, atol=1e-6)
    np.testing.assert_allclose(sd, evar.sqrt(), atol=1e-6)
    kw = dict(n_basis=36, length_scale=0.1, signal_var=1.0, margin=(0.3, 0.3))
    np.testing.assert_allclose(truncated_kernel(q, q, **kw).diagonal(0, 1, 2), 1.0, atol=1e-7)


def test_prior_variance_at_the_walls_counts_the_mirror_images():
    # SE, many basis functions: variance s_f^2 inside, 2 s_f^2 on a wall, 4 s_f^2 in a corner
    prior = torch.zeros(1, 4, 4, dtype=F64)
    post = reduced_rank_prior(prior, n_basis=40, length_scale=0.1, signal_var=2.0, noise_var=1e-2)
    pts = torch.tensor([[[0.5, 0.5], [0.0, 0.5], [0.5, 1.0], [0.0, 0.0], [1.0, 1.0]]], dtype=F64)
    np.testing.assert_allclose(post.predict(pts)[1][0] ** 2, [2.0, 4.0, 4.0, 8.0, 8.0], rtol=1e-8)


def test_masked_padding_changes_nothing():
    prior, x, y, mask = _data(B=2, n=12)
    kw = dict(n_basis=9, length_scale=0.2, signal_var=1.0, noise_var=1e-2)
    ref = reduced_rank_posterior(prior, x, y, mask, **kw)
    pad = 5
    xp = torch.cat([x, torch.full((2, pad, 2), float("nan"), dtype=F64)], dim=1)
    yp = torch.cat([y, torch.full((2, pad), float("inf"), dtype=F64)], dim=1)
    mp = torch.cat([mask, torch.zeros(2, pad, dtype=torch.bool)], dim=1)
    perm = torch.randperm(12 + pad, generator=torch.Generator().manual_seed(0))
    got = reduced_rank_posterior(prior, xp[:, perm], yp[:, perm], mp[:, perm], **kw)
    for a, b in zip(ref.predict_grid(), got.predict_grid(), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # garbage in masked slots, the points only
    xg = torch.where(mask[..., None], x, torch.tensor(7.0, dtype=F64))
    got = reduced_rank_posterior(prior, xg, y * 0 + torch.where(mask, y, -1e9), mask, **kw)
    np.testing.assert_allclose(got.weights_mean(), ref.weights_mean(), rtol=0, atol=1e-13)
    assert got.n_obs.tolist() == mask.sum(1).tolist()


def test_batched_equals_per_element_loop():
    prior, x, y, mask = _data(B=3, n=16)
    ell, sf2, sn2 = torch.tensor([0.15, 0.25, 0.4]), torch.tensor([1.0, 0.3, 2.0]), 1e-2
    post = reduced_rank_posterior(prior, x, y, mask, n_basis=10, length_scale=ell,
                                  signal_var=sf2, noise_var=sn2, kernel="matern52")
    mean, sd = post.predict_grid()
    for b in range(3):
        one = reduced_rank_posterior(
            prior[b : b + 1], x[b : b + 1, mask[b]], y[b : b + 1, mask[b]], None, n_basis=10,
            length_scale=float(ell[b]), signal_var=float(sf2[b]), noise_var=sn2,
            kernel="matern52",
        )
        m1, s1 = one.predict_grid()
        np.testing.assert_allclose(mean[b], m1[0], atol=1e-12)
        np.testing.assert_allclose(sd[b], s1[0], atol=1e-12)


def test_no_observations_gives_the_prior():
    lengths = (2.0, 1.0)
    prior = _data(B=2, G=(9, 7))[0]
    K, ell, sf2 = 7, torch.tensor([0.3, 0.5]), torch.tensor([1.0, 0.4])
    post = reduced_rank_prior(prior, n_basis=K, length_scale=ell, signal_var=sf2,
                              noise_var=1e-2, lengths=lengths)
    empty = post.update(torch.zeros(2, 0, 2), torch.zeros(2, 0))
    masked = post.update(torch.rand(2, 3, 2), torch.rand(2, 3), torch.zeros(2, 3, dtype=bool))
    pts = _grid_points((9, 7), lengths, 2)
    for p in (post, empty, masked):
        mean, sd = p.predict_grid()
        np.testing.assert_array_equal(mean, prior)
        for b in range(2):
            S = _spectrum_np(K, lengths, float(ell[b]), float(sf2[b]), "se")
            sd0 = np.sqrt((_basis_np(pts[b].numpy(), K, lengths) ** 2 * S).sum(1))
            np.testing.assert_allclose(sd[b].reshape(-1), sd0, rtol=1e-12)
        assert torch.all(p.weights_mean() == 0)
    assert int(masked.n_obs.sum()) == 0


def test_dense_noise_free_observations_drive_the_sd_down():
    prior = torch.zeros(1, 32, 32, dtype=F64)
    u = torch.linspace(0.4, 0.6, 8, dtype=F64)
    x = torch.stack(torch.meshgrid(u, u, indexing="ij"), -1).reshape(1, -1, 2)
    post = reduced_rank_posterior(prior, x, torch.ones(1, 64, dtype=F64), n_basis=24,
                                  length_scale=0.1, signal_var=1.0, noise_var=1e-6)
    sd0 = reduced_rank_prior(prior, n_basis=24, length_scale=0.1, signal_var=1.0,
                             noise_var=1e-6).predict_grid()[1]
    mean, sd = post.predict_grid()
    near, far = (slice(13, 19), slice(13, 19)), (slice(0, 4), slice(0, 4))
    assert sd[0][near].max() < 0.01 * sd0[0][near].min()
    np.testing.assert_allclose(mean[0][near], 1.0, atol=1e-2)
    np.testing.assert_allclose(sd[0][far], sd0[0][far], rtol=1e-3)
    assert torch.all(sd <= sd0 * (1 + 1e-9))  # float64 rounding of a near-noise-free update


def test_incremental_update_equals_batch_update():
    prior, x, y, mask = _data(B=2, n=30)
    kw = dict(n_basis=10, length_scale=0.2, signal_var=1.0, noise_var=torch.tensor([1e-2, 0.1]))
    batch = reduced_rank_posterior(prior, x, y, mask, **kw)
    inc = reduced_rank_prior(prior, **kw)
    for sl in (slice(0, 7), slice(7, 8), slice(8, 30)):
        inc = inc.update(x[:, sl], y[:, sl], mask[:, sl])
    assert inc.n_obs.tolist() == batch.n_obs.tolist()
    for a, b in zip(batch.predict_grid(), inc.predict_grid(), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(batch.weights_cov(), inc.weights_cov(), atol=1e-12)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_planner_coefficients_are_the_prior_map_coefficients_plus_the_deviation(margin):
    lengths, G = (1.0, 2.0), (16, 20)
    prior, x, y, mask = _data(B=2, n=25, G=G, lengths=lengths)
    post = reduced_rank_posterior(prior, x, y, mask, n_basis=12, length_scale=0.25,
                                  signal_var=1.0, noise_var=1e-2, lengths=lengths, margin=margin)
    K = 5
    dev = post.deviation_coefficients(K)
    if margin == 0.0:  # the bases coincide: a slice of the weights
        np.testing.assert_array_equal(dev, post.weights_mean()[:, :K, :K])
    mean = post.predict_grid(sd=False)[0].numpy()
    pts = _grid_points(G, lengths, 1)[0].numpy()
    F = _basis_np(pts, K, lengths)  # (G1 G2, K^2)
    area = lengths[0] * lengths[1] / (G[0] * G[1])

    def coefficients(maps):  # the planner's raw cell sums
        return (maps.reshape(2, -1) @ F * area).reshape(2, K, K)

    np.testing.assert_allclose(coefficients(mean), coefficients(prior.numpy()) + dev.numpy(),
                               atol=1e-12)


def test_lookup_map():
    maps = torch.arange(12, dtype=F64).reshape(1, 3, 4)
    pts = torch.tensor([[[0.0, 0.0], [0.99, 0.99], [1 / 3 + 1e-9, 0.5], [0.5, 0.125]]], dtype=F64)
    np.testing.assert_array_equal(lookup_map(maps, pts), [[0.0, 11.0, 6.0, 4.0]])
    # the engine's one cell rule, also on cell edges and outside the box
    from ergosense.mission.measurement import map_values

    g = torch.Generator().manual_seed(0)
    edges = torch.cat([torch.rand(1, 200, 2, generator=g, dtype=F64) * 1.2 - 0.1,
                       torch.tensor([[[k / 3, j / 4] for k in range(4) for j in range(5)]],
                                    dtype=F64)], dim=1)
    np.testing.assert_array_equal(lookup_map(maps, edges), map_values(maps, edges, (1.0, 1.0)))
    # bilinear: exact for a linear map between the cell centres, clamped beyond them
    x1, x2 = grid_centres((3, 4))
    lin = (2 * x1[:, None] - x2[None, :])[None]
    inner = torch.tensor([[[0.3, 0.4], [0.6, 0.7], x1[1:2].tolist() + x2[2:3].tolist()]], dtype=F64)
    expect = 2 * inner[..., 0] - inner[..., 1]
    np.testing.assert_allclose(lookup_map(lin, inner, interpolation="bilinear"), expect,
                               atol=1e-14)
    corner = torch.tensor([[[0.0, 0.0]]], dtype=F64)
    np.testing.assert_allclose(lookup_map(lin, corner, interpolation="bilinear"), lin[:, :1, 0])


def test_bilinear_prior_lookup_enters_the_residuals():
    prior, x, y, mask = _data(B=1, n=10)
    kw = dict(n_basis=6, length_scale=0.3, signal_var=1.0, noise_var=1e-2)
    post = reduced_rank_posterior(prior, x, y, mask, interpolation="bilinear", **kw)
    shift = y - lookup_map(prior, x, interpolation="bilinear")
    zero = reduced_rank_posterior(torch.zeros_like(prior), x, shift, mask, **kw)
    np.testing.assert_allclose(post.weights_mean(), zero.weights_mean(), atol=1e-13)


@pytest.mark.parametrize("kernel", ["se", "matern52"])
def test_spectral_density_integrates_to_the_signal_variance(kernel):
    r = torch.linspace(0.0, 3000.0, 600_001, dtype=F64)
    S = spectral_density(r**2, length_scale=0.1, signal_var=2.5, kernel=kernel)
    assert torch.trapezoid(S * r, r).item() / (2 * math.pi) == pytest.approx(2.5, rel=1e-6)


def test_float32_is_close_to_float64():
    prior, x, y, mask = _data(B=2, n=20)
    kw = dict(n_basis=12, length_scale=0.2, signal_var=1.0, noise_var=1e-2)
    a = reduced_rank_posterior(prior, x, y, mask, **kw).predict_grid()
    b = reduced_rank_posterior(prior.float(), x.float(), y.float(), mask, dtype=torch.float32,
                               **kw).predict_grid()
    assert b[0].dtype == torch.float32 and b[1].dtype == torch.float32
    for u, v in zip(a, b, strict=True):
        np.testing.assert_allclose(u, v.double(), atol=1e-4)


# --------------------------------------------------------------------------------------------
# Exact GP
# --------------------------------------------------------------------------------------------


def _brute_exact(X, y, Xq, ell, sf2, sn2, mt, mq, kernel="se"):
    def k(a, b):
        r2 = (((a[:, None, :] - b[None, :, :]) / ell) ** 2).sum(-1)
        if kernel == "se":
            return sf2 * np.exp(-0.5 * r2)
        r = np.sqrt(5 * r2)
        return sf2 * (1 + r + r**2 / 3) * np.exp(-r)

    Kmat = k(X, X) + (sn2 + 1e-10 * sf2) * np.eye(len(X))
    Kinv = np.linalg.inv(Kmat)
    kq = k(Xq, X)
    return mq + kq @ Kinv @ (y - mt), np.clip(sf2 - np.einsum("qi,ij,qj->q", kq, Kinv, kq), 0, None)


@pytest.mark.parametrize("kernel", ["se", "matern52"])
def test_exact_posterior_matches_brute_force(kernel):
    g = torch.Generator().manual_seed(5)
    B, n, Q, F = 3, 14, 9, 3
    X = torch.rand(B, n, F, generator=g, dtype=F64)
    y = torch.randn(B, n, generator=g, dtype=F64)
    mask = torch.rand(B, n, generator=g) < 0.6
    mask[:, 0] = True
    X[~mask] = float("nan")  # padding must be ignored
    Xq = torch.rand(B, Q, F, generator=g, dtype=F64)
    mt = torch.randn(B, n, generator=g, dtype=F64)
    mq = torch.randn(B, Q, generator=g, dtype=F64)
    ell, sf2, sn2 = np.array([0.3, 0.5, 0.8]), 1.7, np.array([1e-2, 1e-3, 0.2])
    mean, var = exact_posterior(X, y, mask, Xq, length_scale=ell, signal_var=sf2,
                                noise_var=torch.from_numpy(sn2), mean_train=mt, mean_query=mq,
                                kernel=kernel)
    for b in range(B):
        m = mask[b].numpy()
        rm, rv = _brute_exact(X[b].numpy()[m], y[b].numpy()[m], Xq[b].numpy(), ell, sf2, sn2[b],
                              mt[b].numpy()[m], mq[b].numpy(), kernel)
        np.testing.assert_allclose(mean[b], rm, atol=1e-10)
        np.testing.assert_allclose(var[b], rv, atol=1e-10)
    # no training points: the prior
    m0, v0 = exact_posterior(X[:, :0], y[:, :0], None, Xq, length_scale=0.3, signal_var=sf2,
                             noise_var=0.0, mean_query=mq)
    np.testing.assert_array_equal(m0, mq)
    np.testing.assert_array_equal(v0, np.full((B, Q), sf2))
    np.testing.assert_allclose(
        kernel_matrix(Xq, Xq, length_scale=ell, signal_var=sf2, kernel=kernel).diagonal(0, 1, 2),
        np.full((B, Q), sf2))


def _old_gp_posterior_variance(query, train, *, length_scale, signal_var=1.0, noise_var=1e-2):
    """The numpy formula that :func:`posterior_variance` replaces, copied verbatim."""
    q = np.atleast_2d(np.asarray(query, dtype=np.float64))
    x = np.asarray(train, dtype=np.float64).reshape(-1, q.shape[1])
    ell = np.broadcast_to(np.asarray(length_scale, dtype=np.float64), (q.shape[1],))
    prior = np.full(q.shape[0], float(signal_var))
    if x.shape[0] == 0:
        return prior
    qs, xs = q / ell, x / ell

    def kern(a, b):
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
        return signal_var * np.exp(-0.5 * d2)

    K = kern(xs, xs) + (noise_var + 1e-10 * signal_var) * np.eye(x.shape[0])
    K_inv = cho_solve(cho_factor(K, lower=True), np.eye(x.shape[0]))
    kq = kern(qs, xs)
    reduction = np.einsum("mi,ij,mj->m", kq, K_inv, kq, optimize=False)
    return np.clip(prior - reduction, 0.0, None)


def test_posterior_variance_matches_the_old_formula():
    rng = np.random.default_rng(0)
    G = 24  # inputs: positions and two remote features, as the entropy map builds them
    i, j = np.meshgrid((np.arange(G) + 0.5) / G, (np.arange(G) + 0.5) / G, indexing="ij")
    X = np.stack([i.ravel(), j.ravel(), rng.random(G * G), rng.random(G * G)], axis=1)
    train = X[rng.choice(G * G, 15, replace=False)]
    ell = np.array([0.15, 0.15, 0.5, 0.5])
    for kw in (dict(), dict(signal_var=2.0, noise_var=1e-3), dict(noise_var=0.0)):
        got = posterior_variance(X, train, length_scale=ell, **kw)
        assert got.shape == (G * G,) and got.dtype == np.float64
        np.testing.assert_allclose(got, _old_gp_posterior_variance(X, train, length_scale=ell,
                                                                   **kw), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(posterior_variance(X, X[:0], length_scale=0.2), np.ones(G * G))
    one = posterior_variance(X[3], train, length_scale=0.3)
    np.testing.assert_allclose(one, _old_gp_posterior_variance(X[3], train, length_scale=0.3),
                               atol=1e-12)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


def test_bad_inputs_raise_clear_errors():
    prior, x, y, mask = _data(B=2, n=5)
    kw = dict(n_basis=6, length_scale=0.2, signal_var=1.0, noise_var=1e-2)
    with pytest.raises(ValueError, match=r"prior_map must have shape \(B, G1, G2\)"):
        reduced_rank_prior(prior[0], **kw)
    with pytest.raises(ValueError, match="n_basis must be an integer >= 1.*got 0"):
        reduced_rank_prior(prior, **{**kw, "n_basis": 0})
    with pytest.raises(ValueError, match="length_scale must be positive.*-0.1"):
        reduced_rank_prior(prior, **{**kw, "length_scale": -0.1})
    with pytest.raises(ValueError, match="noise_var must be positive.*0.0"):
        reduced_rank_prior(prior, **{**kw, "noise_var": 0.0})
    with pytest.raises(ValueError, match=r"signal_var must be a scalar or have shape \(2,\)"):
        reduced_rank_prior(prior, **{**kw, "signal_var": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="unknown kernel 'rbf'"):
        reduced_rank_prior(prior, **{**kw, "kernel": "rbf"})
    with pytest.raises(ValueError, match="unknown interpolation 'cubic'"):
        reduced_rank_prior(prior, **kw, interpolation="cubic")
    with pytest.raises(ValueError, match="lengths must be a pair"):
        reduced_rank_prior(prior, **kw, lengths=(1.0, -1.0))
    with pytest.raises(ValueError, match="prior_map contains NaN"):
        reduced_rank_prior(prior * float("nan"), **kw)
    with pytest.raises(ValueError, match="dtype must be torch.float32 or torch.float64"):
        reduced_rank_prior(prior, **kw, dtype=torch.float16)
    with pytest.raises(ValueError, match="margin must be a number >= 0.*-0.1"):
        reduced_rank_prior(prior, **kw, margin=-0.1)
    with pytest.raises(ValueError, match=r"K must be an integer >= 1.*got 0"):
        reduced_rank_prior(prior, **kw, margin=0.2).deviation_coefficients(0)
    post = reduced_rank_prior(prior, **kw)
    with pytest.raises(ValueError, match=r"x must have shape \(2, n, 2\)"):
        post.update(x[:1], y[:1])
    with pytest.raises(ValueError, match=r"y must have shape \(2, 5\)"):
        post.update(x, y[:, :3])
    with pytest.raises(ValueError, match="mask must be a bool tensor"):
        post.update(x, y, mask.int())
    with pytest.raises(ValueError, match=r"x has x1 = 1.5 outside the domain \[0, 1.0\]"):
        post.update(torch.where(mask[..., None], 1.5, x), y, mask)
    with pytest.raises(ValueError, match="y contains NaN/inf at unmasked"):
        post.update(x, y * float("nan"), mask)
    with pytest.raises(ValueError, match=r"K must be an integer in \[1, n_basis = 6\]"):
        post.deviation_coefficients(7)
    with pytest.raises(ValueError, match=r"x must have shape \(2, P, 2\)"):
        post.predict(x[..., :1])
    q = torch.rand(2, 4, 3, dtype=F64)
    ekw = dict(length_scale=0.2, signal_var=1.0, noise_var=1e-2)
    with pytest.raises(ValueError, match=r"query_x must have shape \(2, Q, 2\)"):
        exact_posterior(x, y, mask, q, **ekw)
    with pytest.raises(ValueError, match=r"length_scale must be a scalar, \(2,\) or \(2, 2\)"):
        exact_posterior(x, y, mask, x, **{**ekw, "length_scale": [0.1, 0.2, 0.3]})
    with pytest.raises(ValueError, match="noise_var must be finite numbers >= 0.*-1"):
        exact_posterior(x, y, mask, x, **{**ekw, "noise_var": -1.0})
    with pytest.raises(ValueError, match=r"mean_query must have shape \(2, 5\)"):
        exact_posterior(x, y, mask, x, **ekw, mean_query=y[:, :2])
    with pytest.raises(ValueError, match="train_x contains NaN/inf at unmasked"):
        exact_posterior(x * float("nan"), y, mask, x, **ekw)
    with pytest.raises(ValueError, match="length_scale must be positive"):
        posterior_variance(q[0], q[0], length_scale=0.0)
    with pytest.raises(ValueError, match=r"train must have shape \(n, 3\)"):
        posterior_variance(q[0], q[0, :, :2], length_scale=0.2)


def test_grid_posterior_and_shared_distances_equal_the_general_routes():
    from ergosense.belief import exact_grid_posterior, exact_posterior, log_marginal_likelihood

    g = torch.Generator().manual_seed(11)
    B, n, G1, G2 = 3, 9, 7, 5
    x = torch.rand(B, n, 2, generator=g, dtype=torch.float64)
    y = torch.randn(B, n, generator=g, dtype=torch.float64)
    mask = torch.ones(B, n, dtype=torch.bool)
    mask[1, 6:] = False
    prior = torch.rand(B, G1, G2, generator=g, dtype=torch.float64)
    mt = torch.rand(B, n, generator=g, dtype=torch.float64)
    c1 = (torch.arange(G1, dtype=torch.float64) + 0.5) / G1
    c2 = (torch.arange(G2, dtype=torch.float64) + 0.5) / G2
    ell = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64)
    sf2 = torch.tensor([0.5, 1.0, 2.0], dtype=torch.float64)
    sn2 = torch.tensor([0.01, 0.1, 0.05], dtype=torch.float64)
    mean, var = exact_grid_posterior(x, y, mask, (c1, c2), length_scale=ell, signal_var=sf2,
                                     noise_var=sn2, mean_train=mt, prior_map=prior)
    query = torch.stack(torch.meshgrid(c1, c2, indexing="ij"), -1).reshape(1, -1, 2)
    ref_m, ref_v = exact_posterior(x, y, mask, query.expand(B, -1, -1),
                                   length_scale=ell[:, None], signal_var=sf2, noise_var=sn2,
                                   mean_train=mt, mean_query=prior.reshape(B, -1))
    torch.testing.assert_close(mean.reshape(B, -1), ref_m, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(var.reshape(B, -1), ref_v, rtol=1e-10, atol=1e-12)
    xm = torch.where(mask[..., None], x, 0.0)
    sq = (xm[:, :, None] - xm[:, None]).square().sum(-1)
    a = log_marginal_likelihood(x, y, mask, length_scale=0.2, signal_var=sf2, noise_var=sn2,
                                mean_train=mt)
    b = log_marginal_likelihood(x, y, mask, length_scale=0.2, signal_var=sf2, noise_var=sn2,
                                mean_train=mt, correlation=torch.exp(-sq / (2 * 0.2 ** 2)))
    torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    # against the Gaussian density of the residuals
    k = 1
    m = int(mask[k].sum())
    X = x[k, :m].numpy()
    K = float(sf2[k]) * np.exp(-((X[:, None] - X[None]) ** 2).sum(-1) / (2 * 0.2 ** 2))
    K += (float(sn2[k]) + 1e-10 * float(sf2[k])) * np.eye(m)
    r = (y[k, :m] - mt[k, :m]).numpy()
    ref = -0.5 * r @ np.linalg.solve(K, r) - 0.5 * np.linalg.slogdet(K)[1] - 0.5 * m * np.log(
        2 * np.pi)
    assert float(a[k]) == pytest.approx(ref, rel=1e-12)
