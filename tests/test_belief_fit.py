"""The belief's hyperparameter fit: the evidence subset, pooling, and the residual models
against the prior errors they are for (SPEC 10)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ergosense.maps import perturb_maps, synthetic_maps
from ergosense.mission import MapBelief, MissionSettings
from ergosense.mission.belief import _spread_subset
from ergosense.mission.measurement import Observations, map_values


def test_spread_subset_takes_evenly_spaced_points_of_each_row():
    mask = torch.zeros(3, 12, dtype=torch.bool)
    mask[0, :10] = True
    mask[1, :3] = True
    mask[2, :12] = True
    values = torch.arange(36, dtype=torch.float64).reshape(3, 12)
    v, m = _spread_subset(4, mask, values)
    assert m.tolist() == [[True] * 4, [True, True, True, False], [True] * 4]
    assert v[0].tolist() == [0.0, 2.0, 5.0, 7.0]      # floor(j 10 / 4)
    assert v[1, :3].tolist() == [12.0, 13.0, 14.0]    # fewer than the limit: all of them
    assert v[2].tolist() == [24.0, 27.0, 30.0, 33.0]  # floor(j 12 / 4)
    same = _spread_subset(12, mask, values)
    assert torch.equal(same[0], values) and torch.equal(same[1], mask)


def _observations(truth, count, noise, seed=0):
    """``count`` uniform noisy samples of each map ``truth`` ``(E, N, G, G)``."""
    E, N = truth.shape[:2]
    g = np.random.default_rng(seed)
    x = torch.as_tensor(g.uniform(0, 1, (E * N, count, 2)))
    t = torch.as_tensor(truth, dtype=torch.float64).reshape(E * N, *truth.shape[-2:])
    scale = t.amax(dim=(-2, -1))
    y = map_values(t, x, (1.0, 1.0)) + noise * scale[:, None] * torch.as_tensor(
        g.standard_normal((E * N, count)))
    return Observations(x, y, torch.ones(E * N, count, dtype=torch.bool))


def _prior_weighted_observations(truth, prior, count, noise, seed=0):
    """``count`` noisy samples of each map ``truth`` ``(E, N, G, G)`` at cells drawn with
    probability proportional to ``prior`` (where a planner on the prior puts them)."""
    E, N, G, _ = truth.shape
    g = np.random.default_rng(seed)
    pf = prior.reshape(E * N, -1)
    idx = np.stack([g.choice(G * G, count, p=row / row.sum()) for row in pf])
    x = torch.as_tensor(np.stack([idx // G + g.uniform(size=idx.shape),
                                  idx % G + g.uniform(size=idx.shape)], -1) / G)
    t = torch.as_tensor(truth, dtype=torch.float64).reshape(E * N, G, G)
    y = map_values(t, x, (1.0, 1.0)) + noise * t.amax(dim=(-2, -1))[:, None] * torch.as_tensor(
        g.standard_normal((E * N, count)))
    return Observations(x, y, torch.ones(E * N, count, dtype=torch.bool))


def test_the_log_belief_with_its_trend_learns_a_multiplicative_error_best():
    """Under ``phi * exp(a z)`` priors (a = 1), 40 samples per map where the prior puts mass:
    the log-ratio GP with its trend (the default) has a lower RMSE than without the trend and
    than the additive GP with its trend, and below half the prior's, on average over
    4 setups x 3 maps."""
    truth = synthetic_maps(4, grid=32, seed=2)
    prior = perturb_maps(truth, 1.0, 2.0, 0, np.arange(4))
    p = torch.as_tensor(prior, dtype=torch.float64)
    scale = p.amax(dim=(-2, -1))
    obs = _prior_weighted_observations(truth, prior, 40, 0.05)
    rmse = {}
    for residual, trend in (("log", True), ("log", False), ("additive", True)):
        b = MapBelief(p, scale, [0.05], MissionSettings(enabled=True, residual=residual,
                                                         trend=trend), (1.0, 1.0))
        mean, sd = b.posterior(obs)
        rmse[residual, trend] = float(b.errors(mean, sd, torch.as_tensor(truth))[0].mean())
    t = torch.as_tensor(truth, dtype=torch.float64)
    prior_rmse = float(((p - t).square().mean(dim=(-2, -1)).sqrt() / scale).mean())
    best = rmse["log", True]
    assert best < rmse["log", False] and best < rmse["additive", True], rmse
    assert best < 0.5 * prior_rmse, (rmse, prior_rmse)


def test_the_trend_is_chosen_by_evidence_and_leaves_empty_regions_empty():
    """``trend_select=evidence``: with 2 samples per map the evidence keeps the trend off for
    some pairs, with 40 it turns it on for most (``always``, the default: on for every pair);
    the trend acts where the map is (its features vanish with the prior)."""
    truth = synthetic_maps(3, grid=32, seed=4)
    prior = perturb_maps(truth, 1.0, 2.0, 0, np.arange(3))
    p = torch.as_tensor(prior, dtype=torch.float64)
    share = {}
    for count in (2, 40):
        always = MapBelief(p, p.amax(dim=(-2, -1)), [0.05], MissionSettings(enabled=True),
                           (1.0, 1.0))
        always.posterior(_prior_weighted_observations(truth, prior, count, 0.05))
        assert bool(always.trend_on.all())
        b = MapBelief(p, p.amax(dim=(-2, -1)), [0.05],
                      MissionSettings(enabled=True, trend_select="evidence"), (1.0, 1.0))
        mean, _ = b.posterior(_prior_weighted_observations(truth, prior, count, 0.05))
        share[count] = float(b.trend_on.double().mean())
        assert b.hyperparameters()["trend"].shape == (3, 3)
        # both trend features carry the factor m / (m + c): nearly 0 where the prior is
        features = b._trend_grid(torch.arange(9)).reshape(3, 3, 2, 32, 32)
        empty = p < 1e-6 * p.amax(dim=(-2, -1), keepdim=True)
        assert bool(empty.any())
        assert float(features.abs().amax(2)[empty].max()) < 1e-3
    assert share[2] < 1.0 and share[40] > 0.5, share


def test_pooled_fit_chooses_one_set_per_sensor():
    truth = synthetic_maps(3, grid=16, seed=1)
    prior = torch.as_tensor(perturb_maps(truth, 0.5, 2.0, 0, np.arange(3)), dtype=torch.float64)
    obs = _observations(truth, 20, 0.05)
    b = MapBelief(prior, prior.amax(dim=(-2, -1)), [0.05],
                  MissionSettings(enabled=True, fit_pool=True), (1.0, 1.0))
    b.posterior(obs)
    for name in ("length_scale", "kernel_sd", "noise_sd"):
        value = getattr(b, name)
        assert torch.equal(value, value[:1].expand_as(value)), name


def test_both_beliefs_are_grid_posteriors():
    from ergosense.belief import ExactGridPosterior, GridPosterior, reduced_rank_prior

    prior = torch.zeros(2, 8, 8, dtype=torch.float64)
    rr = reduced_rank_prior(prior, n_basis=6, length_scale=0.2, signal_var=1.0, noise_var=0.01)
    exact = ExactGridPosterior(prior, torch.ones_like(prior))
    for post in (rr, exact):
        assert isinstance(post, GridPosterior)
        mean, sd = post.predict_grid()
        assert mean.shape == sd.shape == (2, 8, 8)


def test_explore_mixes_the_variance_in_and_fades_by_the_last_round():
    """``map=explore``: round r plans on ``(1 - w_r) m + w_r |m| var / |var|``,
    ``w_r = explore_weight (1 - r / (R - 1))``; the last round plans on the mean map."""
    g = torch.Generator().manual_seed(0)
    mean = torch.rand(2, 3, 8, 8, generator=g, dtype=torch.float64)
    sd = torch.rand(2, 3, 8, 8, generator=g, dtype=torch.float64)
    prior = torch.ones(2, 3, 8, 8, dtype=torch.float64)
    kw = dict(enabled=True, floor=1e-9)
    plain = MapBelief(prior, torch.ones(2, 3), [0.05], MissionSettings(map="mean", **kw),
                      (1.0, 1.0), rounds=4)
    explore = MapBelief(prior, torch.ones(2, 3), [0.05],
                        MissionSettings(map="explore", explore_weight=0.6, **kw), (1.0, 1.0),
                        rounds=4)
    torch.testing.assert_close(explore.planning_maps(mean, sd, 3), plain.planning_maps(mean, sd))
    w = 0.6 * (1 - 1 / 3)
    var = sd.square()
    mass = mean.sum(dim=(-2, -1), keepdim=True)
    expected = (1 - w) * mean + w * mass * var / var.sum(dim=(-2, -1), keepdim=True)
    torch.testing.assert_close(explore.planning_maps(mean, sd, 1), expected)
    # the mixture keeps the map's mass
    torch.testing.assert_close(expected.sum(dim=(-2, -1)), mean.sum(dim=(-2, -1)))


def test_the_noise_weight_at_the_prior_removes_the_bias_near_zero():
    """An exact prior and 150 uniform samples per map, sensor noise 5 % of the maximum (as
    large as the log offset ``c``): weighting each observation's delta-method noise by its own
    clipped value trusts the samples that read high over those that read low, so the belief
    rises above the truth where the map is near 0; weighted at the prior's value the error
    there is smaller, and so is the RMSE (4 setups x 3 maps, fit and trend off to isolate the
    weight)."""
    truth = synthetic_maps(4, grid=32, seed=5)
    t = torch.as_tensor(truth, dtype=torch.float64)
    scale = t.amax(dim=(-2, -1))
    obs = _observations(truth, 150, 0.05, seed=3)
    low = t < 0.05 * scale[..., None, None]
    bias, rmse = {}, {}
    for weight in ("prior", "observation"):
        b = MapBelief(t, scale, [0.05], MissionSettings(enabled=True, fit=False, trend=False,
                                                         noise_weight=weight), (1.0, 1.0))
        mean, sd = b.posterior(obs)
        bias[weight] = float(((mean - t) / scale[..., None, None])[low].mean())
        rmse[weight] = float(b.errors(mean, sd, t)[0].mean())
    assert bias["observation"] > 0 and abs(bias["prior"]) < 0.5 * bias["observation"], bias
    assert rmse["prior"] < rmse["observation"], rmse


@pytest.mark.parametrize("bad, match", [
    ({"trend_shared": 1.0}, r"closed_loop.trend_shared must be in \[0, 1\), got 1.0"),
    ({"trend_shared": -0.1}, r"closed_loop.trend_shared must be in \[0, 1\), got -0.1"),
    ({"trend_select": "pair"}, r"closed_loop.trend_select.*'pair'.*always.*evidence"),
    ({"trend_mean": (0.0,)}, r"closed_loop.trend_mean must be two finite values .* \(0.0,\)"),
    ({"trend_mean": (0.0, float("nan"))}, r"closed_loop.trend_mean must be two finite values"),
])
def test_bad_trend_settings_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        MissionSettings(enabled=True, **bad)


def test_a_shared_trend_learns_a_single_robots_maps_better():
    """One robot's handful of samples per map (4 per map, where the prior puts mass, a = 1
    multiplicative priors): the trend shared by an element's three maps (``trend_shared=0.9``,
    the default) has a lower belief RMSE than independent pairs (``0``), mean over 6 setups x
    3 maps."""
    truth = synthetic_maps(6, grid=32, seed=11)
    prior = perturb_maps(truth, 1.0, 2.0, 0, np.arange(6))
    p = torch.as_tensor(prior, dtype=torch.float64)
    obs = _prior_weighted_observations(truth, prior, 4, 0.05, seed=3)
    rmse = {}
    for share in (0.0, 0.9):
        b = MapBelief(p, p.amax(dim=(-2, -1)), [0.05],
                      MissionSettings(enabled=True, trend_shared=share), (1.0, 1.0))
        mean, sd = b.posterior(obs)
        rmse[share] = float(b.errors(mean, sd, torch.as_tensor(truth))[0].mean())
    assert rmse[0.9] < rmse[0.0], rmse


@pytest.mark.parametrize("share", [0.0, 0.9])
def test_the_learnt_trend_recovers_a_known_offset_and_slope(share):
    """A truth built from the prior by the trend itself, ``log((y + c) / (m + c)) = w (alpha +
    delta h)`` with ``alpha = 0.3``, ``1 + delta = 0.4`` (an over-confident prior), 200 samples
    per map with little noise and a small residual GP: the rows' ``trend_offset`` and
    ``trend_slope`` are those values (within 0.05), whether the trend is shared or not; before
    any sample they are the coefficients' prior means (``trend_mean``: offset 0, slope 0.4 by
    default)."""
    truth0 = synthetic_maps(2, grid=32, seed=5)
    p = torch.as_tensor(perturb_maps(truth0, 1.0, 2.0, 0, np.arange(2)), dtype=torch.float64)
    scale = p.amax(dim=(-2, -1))
    s = MissionSettings(enabled=True, fit=False, kernel_sd=0.05, noise=(0.01,),
                        trend_shared=share)
    b = MapBelief(p, scale, [0.01], s, (1.0, 1.0))
    before = b.hyperparameters()
    assert np.all(before["trend_offset"] == s.trend_mean[0])
    assert np.all(before["trend_slope"] == 1.0 + s.trend_mean[1])
    index = torch.arange(6)
    w, wh = b._trend_grid(index).unbind(1)  # (6, 32, 32) each: w and w h
    c = (0.05 * scale).reshape(6, 1, 1)
    log_ratio = 0.3 * w + (0.4 - 1.0) * wh
    truth = ((p.reshape(6, 32, 32) + c) * torch.exp(log_ratio) - c).reshape(p.shape)
    b.posterior(_observations(truth.numpy(), 200, 0.01, seed=2))
    got = b.hyperparameters()
    np.testing.assert_allclose(got["trend_offset"], 0.3, atol=0.05)
    np.testing.assert_allclose(got["trend_slope"], 0.4, atol=0.05)


def test_a_bad_noise_weight_is_named():
    with pytest.raises(ValueError, match="closed_loop.noise_weight"):
        MissionSettings(noise_weight="sample")
