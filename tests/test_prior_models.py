"""The inaccurate prior's error models (``prior.model``, SPEC 10): statistics, seeds, errors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _jobs import ROWS, job_cfg
from scipy import ndimage

from ergosense.core.seeding import PRIOR_STREAMS
from ergosense.experiment import io
from ergosense.experiment.job import run_job
from ergosense.experiment.setups import exact_prior, make_setups, planning_prior, prior_strength
from ergosense.maps import synthetic_maps
from ergosense.maps.perturb import PRIOR_MODELS, perturb_maps, shift_field, warp_maps

G = 32


def _bump(centre, width=3.0, grid=(G, G), offset=0.0):
    """A Gaussian bump in cell units, ``offset`` added everywhere."""
    ii, jj = np.meshgrid(np.arange(grid[0]), np.arange(grid[1]), indexing="ij")
    return offset + np.exp(-((ii - centre[0]) ** 2 + (jj - centre[1]) ** 2) / (2 * width**2))


@pytest.fixture(scope="module")
def maps():
    return synthetic_maps(4, n_maps=3, grid=G, seed=7)  # (4, 3, G, G)


def test_multiplicative_numbers_unchanged(maps):
    """The default model is the former ``phi * exp(a z)`` with stream 3, draw for draw."""
    out = perturb_maps(maps, 0.7, 3.0, 11, [0, 5, 2, 9])
    for k, s in enumerate([0, 5, 2, 9]):
        z = np.random.default_rng([11, s, 3]).standard_normal(maps.shape[1:])
        z = ndimage.gaussian_filter(z, sigma=(0, 3.0, 3.0), mode="reflect")
        z = (z - z.mean(axis=(-2, -1), keepdims=True)) / z.std(axis=(-2, -1), keepdims=True)
        np.testing.assert_array_equal(out[k], maps[k] * np.exp(0.7 * z))
    assert PRIOR_STREAMS["prior_multiplicative"] == 3


@pytest.mark.parametrize("a", [0.05, 0.1, 0.2])
def test_additive_residual_std_is_a_times_max(a):
    """Unclipped (a map high above 0): ``(phi~ - phi) / max(phi)`` has zero mean, std ``a``."""
    phi = np.stack([_bump((10, 20), offset=10.0), _bump((5, 5), width=6.0, offset=8.0)])[None]
    out = perturb_maps(phi, a, 4.0, 3, [1], model="additive")
    assert out.min() > 0  # nothing clipped: the residual is the model's alone
    res = (out - phi) / phi.max(axis=(-2, -1), keepdims=True)
    np.testing.assert_allclose(res.std(axis=(-2, -1)), a, rtol=1e-9)
    np.testing.assert_allclose(res.mean(axis=(-2, -1)), 0.0, atol=1e-9)
    # smooth: neighbouring cells' residuals are strongly correlated at length 4
    r = res[0, 0]
    assert np.corrcoef(r[:-1].ravel(), r[1:].ravel())[0, 1] > 0.9


def test_additive_is_clipped_at_zero(maps):
    """Where ``phi + a max(phi) z`` is negative the prior is 0, elsewhere exactly the formula."""
    a = 0.5
    out = perturb_maps(maps, a, 4.0, 5, np.arange(4), model="additive")
    z = np.stack([
        ndimage.gaussian_filter(np.random.default_rng([5, s, PRIOR_STREAMS["prior_additive"]])
                                .standard_normal(maps.shape[1:]), sigma=(0, 4, 4), mode="reflect")
        for s in range(4)])
    z = (z - z.mean(axis=(-2, -1), keepdims=True)) / z.std(axis=(-2, -1), keepdims=True)
    raw = maps + a * maps.max(axis=(-2, -1), keepdims=True) * z
    assert (raw < 0).mean() > 0.1  # the clip is exercised
    assert out.min() == 0.0
    np.testing.assert_allclose(out, np.maximum(raw, 0.0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("shift,length", [(1.0, 4.0), (3.0, 6.0), (5.5, 2.0)])
def test_shift_field_is_at_most_shift_cells(shift, length):
    d = shift_field(np.random.default_rng(0), (G, 24), length, shift)
    norm = np.sqrt((d**2).sum(0))
    assert d.shape == (2, G, 24)
    assert norm.max() == pytest.approx(shift, rel=1e-12)  # attained, never exceeded
    assert norm.mean() > 0.2 * shift  # a warp, not a single displaced cell


def test_pure_integer_shift_is_exact():
    phi = np.random.default_rng(1).random((2, G, G))
    d = np.broadcast_to(np.array([2.0, -3.0])[:, None, None], (2, G, G))
    out = warp_maps(phi, d)
    np.testing.assert_array_equal(out[:, 2:, :-3], phi[:, :-2, 3:])


def test_pure_shift_of_a_bump_against_the_analytic_map():
    """A constant displacement ``d`` moves a Gaussian bump's centre by ``d`` (bilinear error)."""
    d = np.array([2.5, -1.7])
    out = warp_maps(_bump((14.0, 17.0))[None], np.broadcast_to(d[:, None, None], (2, G, G)))[0]
    expected = _bump((14.0 + d[0], 17.0 + d[1]))
    # bilinear interpolation error <= (h^2 / 8) (max|f_ii| + max|f_jj|) = 1 / (4 width^2), h = 1
    assert np.abs(out - expected).max() <= 1 / (4 * 3.0**2)
    ii, jj = np.meshgrid(np.arange(G), np.arange(G), indexing="ij")
    centroid = np.array([(out * ii).sum(), (out * jj).sum()]) / out.sum()
    np.testing.assert_allclose(centroid, [14.0 + d[0], 17.0 + d[1]], atol=0.05)


def test_shift_model_moves_features_by_its_warp():
    """A seeded ``shift`` prior is ``phi(x - d(x))`` for the seeded warp ``d`` (against the
    analytic bump at the warped points), and a feature where the warp is strong really moves."""
    shift, length, seed, setup, w = 4.0, 8.0, 2, 6, 3.0
    d = shift_field(np.random.default_rng([seed, setup, PRIOR_STREAMS["prior_shift"]]),
                    (G, G), length, shift)
    norm = np.sqrt((d**2).sum(0))
    inner = np.zeros_like(norm, dtype=bool)
    inner[8:-8, 8:-8] = True
    strong = np.unravel_index(np.argmax(np.where(inner, norm, 0)), norm.shape)
    phi = np.stack([_bump(strong, width=w), _bump((G / 2, G / 2), width=w)])[None]
    out = perturb_maps(phi, 0.0, length, seed, [setup], model="shift", shift=shift)
    ii, jj = np.meshgrid(np.arange(G), np.arange(G), indexing="ij")
    for n, c in enumerate([strong, (G / 2, G / 2)]):
        expected = np.exp(-((ii - d[0] - c[0]) ** 2 + (jj - d[1] - c[1]) ** 2) / (2 * w**2))
        assert np.abs(out[0, n] - expected).max() <= 1 / (4 * w**2)  # bilinear error bound
    m0, m1 = phi[0, 0], out[0, 0]
    before = np.array([(m0 * ii).sum(), (m0 * jj).sum()]) / m0.sum()
    after = np.array([(m1 * ii).sum(), (m1 * jj).sum()]) / m1.sum()
    assert np.linalg.norm(after - before) > 0.4 * shift  # the feature actually moves
    assert np.linalg.norm(after - before) <= shift + 0.5
    assert out.min() >= 0 and out.max() <= phi.max() + 1e-12  # bilinear: a valid density


@pytest.mark.parametrize("model", PRIOR_MODELS)
def test_seeded_per_setup(maps, model):
    kw = {"model": model, "shift": 3.0}
    a = perturb_maps(maps, 0.5, 4.0, 1, [0, 1, 2, 3], **kw)
    np.testing.assert_array_equal(a, perturb_maps(maps, 0.5, 4.0, 1, [0, 1, 2, 3], **kw))
    # a setup's prior does not depend on its batch
    np.testing.assert_array_equal(a[2:3], perturb_maps(maps[2:3], 0.5, 4.0, 1, [2], **kw))
    # different setups (same truth) and different seeds differ
    same = np.repeat(maps[:1], 2, axis=0)
    b = perturb_maps(same, 0.5, 4.0, 1, [0, 1], **kw)
    assert not np.allclose(b[0], b[1])
    assert not np.allclose(a, perturb_maps(maps, 0.5, 4.0, 2, [0, 1, 2, 3], **kw))
    assert not np.allclose(a, maps)


def test_models_draw_from_their_own_streams(maps):
    """additive and multiplicative use different ``z`` (streams 9 and 3)."""
    m = perturb_maps(maps, 0.3, 4.0, 0, range(4))
    a = perturb_maps(maps, 0.3, 4.0, 0, range(4), model="additive")
    z_m = np.log(m / maps)[maps > 0.1]
    z_a = ((a - maps) / maps.max(axis=(-2, -1), keepdims=True))[maps > 0.1]
    assert abs(np.corrcoef(z_m, z_a)[0, 1]) < 0.5


@pytest.mark.parametrize("model,noise,shift", [("multiplicative", 0.0, 3.0),
                                               ("additive", 0.0, 3.0), ("shift", 1.0, 0.0)])
def test_zero_strength_is_the_truth(maps, model, noise, shift):
    """Each model's own strength (``noise``, or ``shift`` for ``shift``) 0: an exact copy."""
    out = perturb_maps(maps, noise, 4.0, 0, range(4), model=model, shift=shift)
    np.testing.assert_array_equal(out, maps)
    prior = {"model": model, "noise": noise, "shift": shift, "length": 4.0}
    assert prior_strength(prior) == 0


@pytest.mark.parametrize("kwargs,match", [
    ({"model": "gaussian"}, r"unknown prior model 'gaussian'; expected one of \['additive', "
                            r"'multiplicative', 'shift'\]"),
    ({"model": "shift", "shift": -1.0}, r"prior shift must be a finite number >= 0 \(cells\), "
                                        r"got -1\.0"),
    ({"model": "shift", "shift": np.nan}, r"prior shift must be a finite number >= 0 \(cells\), "
                                          r"got nan"),
    ({"model": "additive", "shift": "far"}, r"prior shift must be a number >= 0, got 'far'"),
])
def test_bad_values_name_the_value(maps, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        perturb_maps(maps, 0.5, 4.0, 0, range(4), **kwargs)


def test_warp_needs_a_displacement_per_cell():
    with pytest.raises(ValueError, match=r"displacement must have shape \(2, 8, 8\), got \(2, 8\)"):
        warp_maps(np.ones((8, 8)), np.zeros((2, 8)))


def test_config_keys_and_planning_prior():
    cfg = job_cfg()
    assert cfg["prior"] == {"model": "multiplicative", "noise": 0.0, "length": 4.0, "shift": 0.0}
    cfg = job_cfg("prior.model=shift", "prior.shift=2.5")
    setups = make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=cfg["seed"],
                         domain=cfg["problem"]["domain"])
    prior = planning_prior(setups, cfg["prior"], cfg["seed"])
    np.testing.assert_array_equal(
        prior, perturb_maps(setups.maps, 0.0, 4.0, cfg["seed"], setups.ids, model="shift",
                            shift=2.5))
    assert not exact_prior(setups, cfg["prior"])
    bad = job_cfg("prior.model=Shift")
    with pytest.raises(ValueError, match=r"unknown prior model 'Shift'"):
        planning_prior(setups, bad["prior"], 0)


@pytest.mark.parametrize("overrides", [["prior.model=shift", "prior.shift=3"],
                                       ["prior.model=additive", "prior.noise=0.5"]])
def test_job_scores_a_perturbed_prior_against_the_truth(tmp_path, overrides):
    """Any model's prior is saved in plan.npz and the rows are the metrics on the true maps."""
    from test_job import assert_rows_recompute

    cfg = job_cfg("scenario=heterogeneous", "method=uniform", *overrides)
    d = tmp_path / "job"
    assert run_job(cfg, d, cache_dir=tmp_path / "cache") == "done"
    plan = io.read_npz(d / "plan.npz")
    assert "prior_maps" in plan and not np.allclose(plan["prior_maps"], plan["maps"])
    rows = pd.read_parquet(d / "results.parquet")
    assert len(rows) == ROWS and set(rows["prior_model"]) == {cfg["prior"]["model"]}
    assert_rows_recompute(rows, plan)


@pytest.mark.parametrize("model, used, unused", [("shift", "prior.shift=2", "prior.noise=0.7"),
                                                 ("additive", "prior.noise=0.4",
                                                  "prior.shift=3")])
def test_the_strength_a_model_does_not_use_changes_nothing_and_rows_record_it_as_0(
        tmp_path, model, used, unused):
    """A sweep may cross prior models with each model's strength (``prior.noise`` for the
    multiplicative and additive models, ``prior.shift`` for ``shift``): the other strength
    changes no number, and the rows record the strength the model applied, the other as 0."""
    rows = {}
    for name, extra in (("plain", []), ("unused", [unused])):
        cfg = job_cfg(f"prior.model={model}", used, *extra)
        assert run_job(cfg, tmp_path / name, cache_dir=tmp_path / f"cache_{name}") == "done"
        rows[name] = pd.read_parquet(tmp_path / name / "results.parquet")
    np.testing.assert_array_equal(rows["plain"]["metric"], rows["unused"]["metric"])
    key = "prior_noise" if model == "shift" else "prior_shift"
    applied = "prior_shift" if model == "shift" else "prior_noise"
    assert (rows["unused"][key] == 0.0).all()
    assert (rows["unused"][applied] == float(used.split("=")[1])).all()
