"""Tests of ergosense.maps: synthetic, terrain (shadow, slope, entropy, setups), files, figure."""

from __future__ import annotations

import math
import sys
import warnings

import numpy as np
import pytest

from ergosense.maps import (
    DEM,
    TERRAIN_OBJECTIVES,
    cast_shadow,
    cell_centres,
    entropy_map,
    gaussian_peaks,
    gp_posterior_variance,
    load_dem,
    load_elevation,
    load_maps,
    plot_maps,
    predictive_entropy,
    resample,
    shade_map,
    slope_angle,
    slope_map,
    synthetic_maps,
    terrain_gradient,
    terrain_maps,
    threshold_entropy,
)

# ------------------------------------------------------------------------------------------
# Synthetic maps (SPEC 8)
# ------------------------------------------------------------------------------------------


def test_synthetic_shape_nonnegative_and_seeded():
    a = synthetic_maps(4, n_maps=3, grid=(20, 30), seed=5)
    assert a.shape == (4, 3, 20, 30) and a.dtype == np.float64
    assert np.all(a >= 0) and np.all(a.sum(axis=(2, 3)) > 0)
    np.testing.assert_array_equal(a, synthetic_maps(4, n_maps=3, grid=(20, 30), seed=5))
    assert not np.allclose(a, synthetic_maps(4, n_maps=3, grid=(20, 30), seed=6))
    assert not np.allclose(a[0], a[1])


def test_synthetic_setup_independent_of_batch():
    batch = synthetic_maps([0, 7, 3], grid=16, seed=2)
    alone = synthetic_maps([7], grid=16, seed=2)
    np.testing.assert_array_equal(batch[1], alone[0])
    np.testing.assert_array_equal(batch[2], synthetic_maps(5, grid=16, seed=2)[3])


def test_synthetic_peak_count_width_margin():
    _, infos = synthetic_maps(10, n_peaks=(2, 4), margin=0.2, domain=(2.0, 1.0), return_info=True)
    for info in infos:
        for c, w in zip(info.centres, info.widths, strict=True):
            assert 2 <= len(c) <= 4
            assert np.all(c[:, 0] >= 0.4) and np.all(c[:, 0] <= 1.6)
            assert np.all(c[:, 1] >= 0.2) and np.all(c[:, 1] <= 0.8)
            assert np.all((w >= 0.05) & (w <= 0.15))


def test_gaussian_peak_off_centre_lands_at_ij():
    # Peak at x1 = 0.81 L1 (east), x2 = 0.3 L2 on a non-square grid and domain.
    G1, G2, L1, L2 = 40, 25, 2.0, 1.0
    m = gaussian_peaks([[0.81 * L1, 0.3 * L2]], 0.05, 1.0, grid=(G1, G2), domain=(L1, L2))
    i, j = np.unravel_index(np.argmax(m), m.shape)
    assert (i, j) == (int(0.81 * G1), int(0.3 * G2)) == (32, 7)
    assert m[32, 7] > 100 * m[12, 20]  # not transposed (x1 <-> x2 swapped would peak here)
    x1, x2 = cell_centres((G1, G2), (L1, L2))
    assert x1[i] == pytest.approx((i + 0.5) * L1 / G1) and x2[j] == pytest.approx((j + 0.5) / G2)


def test_synthetic_peak_lands_at_right_cell():
    maps, infos = synthetic_maps(
        6, n_maps=2, grid=(48, 32), n_peaks=1, width=0.05, return_info=True, seed=1
    )
    for m, info in zip(maps, infos, strict=True):
        for n in range(2):
            c = info.centres[n][0]
            i, j = np.unravel_index(np.argmax(m[n]), m[n].shape)
            assert (i, j) == (int(c[0] * 48), int(c[1] * 32))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"setups": 0}, "setups"),
        ({"setups": [-1]}, "setup ids"),
        ({"setups": 2, "n_peaks": (3, 1)}, "n_peaks"),
        ({"setups": 2, "width": (0.0, 0.1)}, "width"),
        ({"setups": 2, "margin": 0.5}, "margin"),
        ({"setups": 2, "grid": 1}, "grid"),
        ({"setups": 2, "domain": (1.0, -1.0)}, "domain"),
    ],
)
def test_synthetic_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        synthetic_maps(**kwargs)


# ------------------------------------------------------------------------------------------
# Cast shadow
# ------------------------------------------------------------------------------------------

EL = 20.0  # sun elevation, degrees
TAN = math.tan(math.radians(EL))


def _pillar(shape, at, h):
    z = np.zeros(shape)
    z[at] = h
    return z


@pytest.mark.parametrize(
    ("az", "step"),
    [(0.0, (0, -1)), (90.0, (-1, 0)), (180.0, (0, 1)), (270.0, (1, 0))],
)
def test_pillar_shadow_length_axis_azimuths_nonsquare(az, step):
    dx, dy = 30.0, 50.0
    h = 377.0
    at = (40, 40)
    sh = cast_shadow(_pillar((81, 81), at, h), dx, dy, az, EL)
    cell = dx if step[0] else dy
    length = h / TAN  # horizontal shadow length, metres
    n = int(length / cell)
    expected = np.zeros_like(sh)
    for k in range(1, n + 1):
        expected[at[0] + k * step[0], at[1] + k * step[1]] = True
    np.testing.assert_array_equal(sh, expected)
    # measured length agrees with h / tan(e) within one cell
    assert 0 <= length - n * cell < cell


@pytest.mark.parametrize(("az", "step"), [(45.0, (-1, -1)), (225.0, (1, 1)), (135.0, (-1, 1))])
def test_pillar_shadow_diagonal_square_cells(az, step):
    d = 25.0
    h = 200.0
    at = (30, 30)
    sh = cast_shadow(_pillar((61, 61), at, h), d, d, az, EL)
    n = int(h / TAN / (d * math.sqrt(2)))
    expected = np.zeros_like(sh)
    for k in range(1, n + 1):
        expected[at[0] + k * step[0], at[1] + k * step[1]] = True
    np.testing.assert_array_equal(sh, expected)


@pytest.mark.parametrize("az", [30.0, 60.0, 120.0, 160.0])
def test_wall_shadow_general_azimuth_nonsquare(az):
    """A wall of height h east of i_w: shadow reaches east-west distance h sin(A) / tan(e)."""
    dx, dy, h, i_w = 20.0, 35.0, 150.0, 50
    G1, G2 = 60, 400
    z = np.zeros((G1, G2))
    z[i_w:] = h
    sh = cast_shadow(z, dx, dy, az, EL)
    sin_a, cos_a = math.sin(math.radians(az)), math.cos(math.radians(az))
    reach = h * sin_a / TAN  # east-west extent of the shadow, metres
    for i in range(i_w):
        t = (i_w - i) * dx / sin_a  # along-ray distance to the wall
        dj = t * cos_a / dy
        js = [j for j in range(G2) if 0 <= j + dj <= G2 - 1]  # rays that reach the wall
        assert sh[i, js].all() == ((i_w - i) * dx < reach), (i, az)
        assert sh[i, js].any() == ((i_w - i) * dx < reach), (i, az)
    assert not sh[i_w:].any()


def test_flat_ground_fully_lit_and_shade_values():
    z = np.full((20, 30), 123.0)
    for az in (0.0, 45.0, 200.0):
        assert not cast_shadow(z, 10.0, 20.0, az, 5.0).any()
    s = shade_map(_pillar((41, 41), (20, 20), 100.0), 10.0, 10.0, 90.0, 30.0, floor=0.05)
    assert set(np.unique(s)) == {0.05, 1.0}
    assert s[19, 20] == 0.05 and s[21, 20] == 1.0  # sun in the east: shadow to the west


def test_shadow_on_real_dem_faces_away_from_sun():
    dem = load_dem()
    z = dem.elevation[:150, :150]
    gx, gy = terrain_gradient(z, dem.dx_m, dem.dy_m)
    for az in (0.0, 135.0, 270.0):
        sh = cast_shadow(z, dem.dx_m, dem.dy_m, az, 20.0)
        rise = gx * math.sin(math.radians(az)) + gy * math.cos(math.radians(az))
        assert 0.01 < sh.mean() < 0.5
        assert (rise[sh] > 0).mean() > 0.85  # shadowed ground rises towards the sun


@pytest.mark.parametrize("el", [0.0, 90.0, -5.0])
def test_shadow_rejects_bad_sun_elevation(el):
    with pytest.raises(ValueError, match="sun_elevation"):
        cast_shadow(np.zeros((5, 5)), 1.0, 1.0, 90.0, el)


# ------------------------------------------------------------------------------------------
# Slope
# ------------------------------------------------------------------------------------------


def test_slope_plane_exact_everywhere_nonsquare():
    dx, dy = 74.4, 92.7
    a, b = 0.31, -0.17
    i, j = np.meshgrid(np.arange(23), np.arange(17), indexing="ij")
    z = 250.0 + a * (i + 0.5) * dx + b * (j + 0.5) * dy
    gx, gy = terrain_gradient(z, dx, dy)
    np.testing.assert_allclose(gx, a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gy, b, rtol=0, atol=1e-12)
    theta = slope_angle(z, dx, dy)
    np.testing.assert_allclose(theta, math.atan(math.hypot(a, b)), rtol=0, atol=1e-12)
    phi = slope_map(z, dx, dy, floor=0.05)
    np.testing.assert_allclose(phi, 0.05, atol=1e-12)  # uniform slope: all at the floor, > 0


def test_slope_objective_high_where_slope_low():
    # flat west half, steep east half (a ramp), square cells
    i = np.arange(40)[:, None] * np.ones((1, 10))
    z = np.where(i < 20, 0.0, (i - 20) * 5.0)
    phi = slope_map(z, 10.0, 10.0)
    assert phi[:15].min() == pytest.approx(1.0)
    assert phi[25:].max() == pytest.approx(0.05)
    assert np.all((phi >= 0.05) & (phi <= 1.0))
    np.testing.assert_allclose(slope_map(np.zeros((5, 5)), 1.0, 1.0), 1.0)
    crit = slope_map(z, 10.0, 10.0, critical_slope=45.0)  # atan(0.5) = 26.6 deg < 45
    assert crit[25:].max() == pytest.approx(0.05 + 0.95 * (1 - math.atan(0.5) / (math.pi / 4)))


# ------------------------------------------------------------------------------------------
# Entropy
# ------------------------------------------------------------------------------------------


def test_gp_variance_prior_and_posterior():
    q = np.array([[0.0, 0.0], [0.5, 0.5], [5.0, 5.0]])
    var = gp_posterior_variance(q, q[:1], length_scale=0.3, noise_var=1e-4)
    assert var[0] < 1e-3 and var[1] < var[2] and var[2] == pytest.approx(1.0)
    np.testing.assert_allclose(gp_posterior_variance(q, q[:0], length_scale=1.0), 1.0)


def test_predictive_entropy_formula_and_clip():
    var = np.array([1.0, 1e-3])
    H = predictive_entropy(var, n_outputs=3)
    assert H[0] == pytest.approx(1.5 * math.log(2 * math.pi * math.e))
    assert H[1] == 0.0


def test_threshold_rule():
    H = np.array([[0.0, 1.0], [2.9, 3.0], [4.0, 2.0]])
    h = threshold_entropy(H, 0.75)
    np.testing.assert_allclose(h, [[0.0, 0.25], [0.725, 1.0], [1.0, 0.5]])
    np.testing.assert_array_equal(threshold_entropy(np.zeros((2, 2))), 1.0)


def test_entropy_map_lower_near_samples():
    G = 32
    samples = np.array([[5, 5], [25, 10], [16, 28]])
    feats = np.zeros((1, G, G))  # constant feature: a purely spatial GP
    h = entropy_map(feats, samples, length_scale=(0.1, 0.5), threshold=0.75)
    assert h.shape == (G, G) and np.all(np.isfinite(h)) and np.all(h >= 0) and h.sum() > 0
    vals = h[h < 1.0]
    assert vals.size and vals.max() < 0.75  # everything >= 75 % of max became 1
    assert np.all(h[samples[:, 0], samples[:, 1]] < 0.2)
    assert h[16, 5] == 1.0 and h[0, 31] == 1.0  # far from every sample
    # A cell with the sampled cell's remote feature is less uncertain than one without.
    f = np.zeros((1, G, G))
    f[0, 28:, :] = 1.0
    f[0, 5, 5] = 1.0
    h2 = entropy_map(f, samples[:1], length_scale=(0.2, 0.2), threshold=1.0)
    assert h2[30, 30] < h2[2, 30]


def test_entropy_map_shapes_checked():
    with pytest.raises(ValueError, match="samples"):
        entropy_map(np.zeros((1, 8, 8)), [[8, 0]])
    with pytest.raises(ValueError, match="features"):
        entropy_map(np.zeros((8, 8)), [[0, 0]])


# ------------------------------------------------------------------------------------------
# DEM, resampling, terrain setups
# ------------------------------------------------------------------------------------------


def test_dem_orientation_metadata():
    """Row 0 of the matplotlib file is north: its latitude (key ``ymin``) is the larger one."""
    from matplotlib import cbook

    data = cbook.get_sample_data("jacksboro_fault_dem.npz")
    raw = np.asarray(data["elevation"], dtype=float)
    assert float(data["ymin"]) > float(data["ymax"])
    assert (float(data["ymin"]) - float(data["ymax"])) / float(data["dy"]) == pytest.approx(
        raw.shape[0]
    )
    assert float(data["xmax"]) > float(data["xmin"])  # column 0 is west
    dem = load_dem()
    assert dem.elevation.shape == (raw.shape[1], raw.shape[0])
    np.testing.assert_array_equal(dem.elevation[:, -1], raw[0])  # north edge = j = G2 - 1
    np.testing.assert_array_equal(dem.elevation[0], raw[::-1, 0])  # west edge = i = 0
    assert dem.dx_m == pytest.approx(74.4, abs=0.5) and dem.dy_m == pytest.approx(92.7, abs=0.5)


def test_dem_orientation_matches_matplotlib_lightsource():
    """Our ij gradients lit from azimuth A match matplotlib's hillshade (row 0 = north)."""
    from matplotlib import cbook
    from matplotlib.colors import LightSource

    raw = np.asarray(cbook.get_sample_data("jacksboro_fault_dem.npz")["elevation"], float)
    dem = load_dem()
    gx, gy = terrain_gradient(dem.elevation, dem.dx_m, dem.dy_m)
    for az in (0.0, 90.0, 200.0):
        ref = LightSource(azdeg=az, altdeg=30.0).hillshade(raw, dx=dem.dx_m, dy=dem.dy_m)
        ref_ij = ref[::-1].T
        a, e = math.radians(az), math.radians(30.0)
        sun = np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
        ours = (-gx * sun[0] - gy * sun[1] + sun[2]) / np.sqrt(gx**2 + gy**2 + 1)
        r = np.corrcoef(ours.ravel(), ref_ij.ravel())[0, 1]
        assert r > 0.95, (az, r)


def test_resample_conserves_mean_and_is_nonnegative():
    rng = np.random.default_rng(0)
    a = rng.random((3, 202, 172))
    b = resample(a, 64)
    assert b.shape == (3, 64, 64) and np.all(b >= 0)
    np.testing.assert_allclose(b.mean(axis=(1, 2)), a.mean(axis=(1, 2)), rtol=1e-12)
    np.testing.assert_allclose(resample(np.ones((5, 7)), (11, 3)), 1.0)
    np.testing.assert_array_equal(resample(a[0], a[0].shape), a[0])
    # area averaging of a 4x4 by 2x2 blocks
    x = np.arange(16.0).reshape(4, 4)
    np.testing.assert_allclose(resample(x, 2), [[2.5, 4.5], [10.5, 12.5]])


@pytest.mark.parametrize(("src", "dst"), [((202, 172), (64, 64)), ((13, 40), (64, 7))])
def test_resample_equals_banded_matrix_product(src, dst):
    from ergosense.maps.dem import _resample_matrix

    a = np.random.default_rng(1).random((2, *src))
    m1, m2 = _resample_matrix(src[0], dst[0]), _resample_matrix(src[1], dst[1])
    np.testing.assert_allclose(resample(a, dst), m1 @ a @ m2.T, rtol=1e-13, atol=1e-15)
    # up-sampling is linear interpolation between cell centres: a linear ramp stays linear
    ramp = np.arange(src[0], dtype=float)[:, None] * np.ones((1, src[1]))
    up = resample(ramp, (3 * src[0], src[1]))[:, 0]
    centres = (np.arange(3 * src[0]) + 0.5) / 3 - 0.5
    np.testing.assert_allclose(up, np.clip(centres, 0, src[0] - 1), atol=1e-12)


def test_terrain_shape_order_reproducible_and_batch_independent():
    maps, infos = terrain_maps([0, 1, 2], grid=24, return_info=True, seed=3)
    assert TERRAIN_OBJECTIVES == ("entropy", "shade", "slope")
    assert maps.shape == (3, 3, 24, 24) and np.all(maps >= 0)
    assert np.all(maps.sum(axis=(2, 3)) > 0) and np.all(maps <= 1.0)
    np.testing.assert_array_equal(maps, terrain_maps(3, grid=24, seed=3))
    np.testing.assert_array_equal(maps[2], terrain_maps([2], grid=24, seed=3)[0])
    assert not np.allclose(maps[0], maps[1]) and not np.allclose(maps[1], maps[2])
    assert len({i.window_offset for i in infos}) == 3
    for info in infos:
        assert 90 <= info.sun_azimuth <= 270 and 15 <= info.sun_elevation <= 45
        assert info.entropy_samples.shape == (15, 2)
        assert info.window_cells == (202, 172)
    assert not np.allclose(maps, terrain_maps(3, grid=24, seed=4))
    # a subset of the layers, in any order, is the same maps (the unused ones not computed)
    some, some_infos = terrain_maps([0, 1, 2], grid=24, seed=3, layers=("slope", "entropy"),
                                    return_info=True)
    np.testing.assert_array_equal(some, maps[:, [2, 0]])
    assert [i.window_offset for i in some_infos] == [i.window_offset for i in infos]
    for bad in (("shade", "shade"), ("elevation",), ()):
        with pytest.raises(ValueError, match="bad terrain layers"):
            terrain_maps(1, grid=8, layers=bad)


def test_terrain_maps_consistent_with_building_blocks():
    (maps,), (info,) = terrain_maps([5], grid=(32, 20), return_info=True)
    dem = load_dem()
    (i0, j0), (w1, w2) = info.window_offset, info.window_cells
    z = dem.elevation[i0 : i0 + w1, j0 : j0 + w2]
    shade = shade_map(z, dem.dx_m, dem.dy_m, info.sun_azimuth, info.sun_elevation)
    np.testing.assert_allclose(maps[1], resample(shade, (32, 20)))
    np.testing.assert_allclose(maps[2], resample(slope_map(z, dem.dx_m, dem.dy_m), (32, 20)))
    e = maps[0]
    assert np.all(e[info.entropy_samples[:, 0], info.entropy_samples[:, 1]] < 0.5)
    assert np.any(e == 1.0)


def test_terrain_user_elevation_array_and_dem():
    i, j = np.meshgrid(np.arange(50), np.arange(40), indexing="ij")
    z = 100.0 * np.sin(i / 7.0) * np.cos(j / 5.0) + 0.5 * i
    a = terrain_maps(2, grid=16, elevation=z, dx=30.0, dy=30.0, window=0.8)
    b = terrain_maps(2, grid=16, elevation=DEM(z, 30.0, 30.0, "test"), window=0.8)
    assert a.shape == (2, 3, 16, 16)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="dx and dy"):
        terrain_maps(1, elevation=z)
    with pytest.raises(ValueError, match="window"):
        terrain_maps(1, elevation=z, dx=1.0, dy=1.0, window=1.5)


# ------------------------------------------------------------------------------------------
# User files
# ------------------------------------------------------------------------------------------


def _grid(seed=0, shape=(6, 5)):
    return np.random.default_rng(seed).random(shape) + 0.1


def test_roundtrip_npy_npz_csv_text(tmp_path):
    m = _grid()
    np.save(tmp_path / "a.npy", m)
    np.save(tmp_path / "stack.npy", np.stack([m, 2 * m]))
    np.savez(tmp_path / "b.npz", first=m, second=3 * m)
    np.savez(tmp_path / "c.npz", np.stack([m, m]))
    np.savetxt(tmp_path / "d.csv", m, delimiter=",")
    np.savetxt(tmp_path / "e.txt", m)  # whitespace
    np.testing.assert_array_equal(load_maps(tmp_path / "a.npy"), m[None])
    np.testing.assert_array_equal(load_maps(str(tmp_path / "stack.npy")), np.stack([m, 2 * m]))
    np.testing.assert_array_equal(load_maps(tmp_path / "b.npz"), np.stack([m, 3 * m]))
    assert load_maps(tmp_path / "c.npz").shape == (2, 6, 5)
    np.testing.assert_allclose(load_maps(tmp_path / "d.csv"), m[None], rtol=1e-15)
    np.testing.assert_allclose(load_maps(tmp_path / "e.txt"), m[None], rtol=1e-15)
    # text row i is grid index i (x1)
    assert load_maps(tmp_path / "d.csv")[0, 3, 1] == pytest.approx(m[3, 1])


def test_stack_of_several_files(tmp_path):
    paths = []
    for k in range(3):
        p = tmp_path / f"m{k}.csv"
        np.savetxt(p, _grid(k), delimiter=",")
        paths.append(p)
    out = load_maps(paths)
    assert out.shape == (3, 6, 5)
    np.testing.assert_allclose(out[2], _grid(2))


def test_nan_cells_become_zero_with_warning(tmp_path):
    m = _grid()
    m[0, :2] = np.nan
    p = tmp_path / "border.csv"
    np.savetxt(p, m, delimiter=",")
    with pytest.warns(RuntimeWarning, match=r"border\.csv.*2 NaN"):
        out = load_maps(p)
    assert np.all(np.isfinite(out)) and np.all(out[0, 0, :2] == 0)


@pytest.mark.parametrize(
    ("name", "writer", "exc", "match"),
    [
        ("neg.npy", lambda p: np.save(p, -_grid()), ValueError, r"neg\.npy.*negative"),
        ("zero.npy", lambda p: np.save(p, np.zeros((4, 4))), ValueError, r"zero\.npy.*zero"),
        ("line.npy", lambda p: np.save(p, np.ones(5)), ValueError, r"line\.npy.*shape \(5,\)"),
        ("deep.npy", lambda p: np.save(p, np.ones((2, 2, 2, 2))), ValueError, r"deep\.npy"),
        ("word.csv", lambda p: p.write_text("1,2\n3,abc\n"), ValueError, r"word\.csv.*numeric"),
        ("ws.txt", lambda p: p.write_text("1 2\nx y\n"), ValueError, r"ws\.txt.*numeric"),
        ("bad.npy", lambda p: p.write_bytes(b"not numpy"), ValueError, r"bad\.npy"),
        ("bad.npz", lambda p: p.write_bytes(b"not a zip"), ValueError, r"bad\.npz"),
        ("map.png", lambda p: p.write_bytes(b"x"), ValueError, r"extension '\.png'.*map\.png"),
        ("inf.npy", lambda p: np.save(p, np.full((3, 3), np.inf)), ValueError, r"inf\.npy"),
        ("empty.txt", lambda p: p.write_text(""), ValueError, r"empty\.txt"),
    ],
)
def test_bad_map_files(tmp_path, name, writer, exc, match):
    p = tmp_path / name
    writer(p)
    with pytest.raises(exc, match=match), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_maps(p)


def test_missing_file_and_mismatched_shapes(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.npy"):
        load_maps(tmp_path / "nope.npy")
    np.save(tmp_path / "a.npy", _grid(0, (6, 5)))
    np.save(tmp_path / "b.npy", _grid(1, (5, 6)))
    with pytest.raises(ValueError, match=r"share a grid shape.*a\.npy.*b\.npy"):
        load_maps([tmp_path / "a.npy", tmp_path / "b.npy"])
    with pytest.raises(ValueError, match="no map files"):
        load_maps([])


def test_load_elevation_layouts_and_nan_fill(tmp_path):
    z = np.arange(20.0).reshape(4, 5)
    np.save(tmp_path / "z.npy", z)
    dem = load_elevation(tmp_path / "z.npy", dx=10.0, dy=20.0)
    np.testing.assert_array_equal(dem.elevation, z)
    assert (dem.dx_m, dem.dy_m) == (10.0, 20.0)
    raster = load_elevation(tmp_path / "z.npy", 10.0, 20.0, layout="raster")
    np.testing.assert_array_equal(raster.elevation, np.flipud(z).T)
    np.savez(tmp_path / "z.npz", elevation=z, other=z)
    np.testing.assert_array_equal(load_elevation(tmp_path / "z.npz", 1.0, 1.0).elevation, z)
    zn = z.copy()
    zn[0, 0] = np.nan
    np.savetxt(tmp_path / "zn.txt", zn)
    with pytest.warns(RuntimeWarning, match=r"zn\.txt.*1 NaN"):
        filled = load_elevation(tmp_path / "zn.txt", 1.0, 1.0).elevation
    assert filled[0, 0] in (z[0, 1], z[1, 0])
    with pytest.raises(ValueError, match=r"dx and dy.*z\.npy"):
        load_elevation(tmp_path / "z.npy")
    with pytest.raises(ValueError, match="dx"):
        load_elevation(tmp_path / "z.npy", dx=-1.0, dy=1.0)
    np.save(tmp_path / "allnan.npy", np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"allnan\.npy.*no valid"):
        load_elevation(tmp_path / "allnan.npy", 1.0, 1.0)
    with pytest.raises(FileNotFoundError, match=r"gone\.tif"):
        load_elevation(tmp_path / "gone.tif")


def test_geotiff_without_rasterio_says_how_to_install(tmp_path, monkeypatch):
    p = tmp_path / "dem.tif"
    p.write_bytes(b"II*\x00")
    monkeypatch.setitem(sys.modules, "rasterio", None)  # make `import rasterio` fail
    with pytest.raises(ImportError, match=r"pip install ergosense\[geotiff\]"):
        load_elevation(p)


# ------------------------------------------------------------------------------------------
# Figure
# ------------------------------------------------------------------------------------------


def test_plot_maps_saves_png(tmp_path):
    maps = synthetic_maps(1, grid=(16, 12))[0]
    fig = plot_maps(maps, names=["a", "b", "c"], domain=(2.0, 1.5), path=tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000
    ax = fig.axes[0]
    assert ax.get_title() == "a"
    assert tuple(ax.images[0].get_extent()) == (0.0, 2.0, 0.0, 1.5)
    np.testing.assert_array_equal(ax.images[0].get_array(), maps[0].T)
    with pytest.raises(ValueError, match="names"):
        plot_maps(maps, names=["a"])
