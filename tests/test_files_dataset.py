"""The ``files`` dataset: per-setup windows of user maps, mixed with DEM-derived layers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _config import resolved

from ergosense.experiment import io, setups
from ergosense.experiment.job import run_job
from ergosense.maps import DEM, TERRAIN_OBJECTIVES, dem_window, load_maps, resample, terrain_maps
from ergosense.maps.files import derived_layers, file_maps, random_window

SHAPE = (40, 30)
CELL = 30.0


def _elevation() -> np.ndarray:
    """A smooth positive elevation grid ``SHAPE`` (metres), usable as a map too."""
    i, j = np.meshgrid(np.arange(SHAPE[0]), np.arange(SHAPE[1]), indexing="ij")
    return 300.0 + 60.0 * np.sin(i / 6.0) * np.cos(j / 4.0) + 2.0 * i


def _ramp() -> np.ndarray:
    """``1 + 0.5 i + 2 j``: linear in the cell centres of ``SHAPE``."""
    i, j = np.meshgrid(np.arange(SHAPE[0]), np.arange(SHAPE[1]), indexing="ij")
    return 1.0 + 0.5 * i + 2.0 * j


@pytest.fixture
def files(tmp_path):
    z = _elevation()
    out = {"dem": tmp_path / "dem.npy", "ramp": tmp_path / "ramp.npy",
           "entropy": tmp_path / "my_entropy.npy", "small": tmp_path / "small.npy"}
    np.save(out["dem"], z)
    np.save(out["ramp"], _ramp())
    np.save(out["entropy"], np.random.default_rng(0).random(SHAPE) + 0.1)
    np.save(out["small"], np.ones((20, 15)))
    return {k: str(v) for k, v in out.items()}


def _dataset(**keys) -> dict:
    return {"name": "files", "grid": 8, **keys}


# --------------------------------------------------------------------------- windows


def test_windows_are_seeded_per_setup_and_batch_independent(files):
    kw = {"paths": [files["ramp"]], "grid": 8, "window": 0.5, "return_info": True}
    maps, _, infos = file_maps([0, 1, 2, 3], seed=3, **kw)
    again, _, same = file_maps([0, 1, 2, 3], seed=3, **kw)
    np.testing.assert_array_equal(maps, again)
    assert [i.window_offset for i in infos] == [i.window_offset for i in same]
    assert len({i.window_offset for i in infos}) > 1
    assert all(i.window_cells == (20, 15) and i.source_shape == SHAPE for i in infos)
    alone, _, (info,) = file_maps([2], seed=3, **kw)
    np.testing.assert_array_equal(alone[0], maps[2])
    assert info.window_offset == infos[2].window_offset
    _, _, other = file_maps([0, 1, 2, 3], seed=4, **kw)
    assert [i.window_offset for i in other] != [i.window_offset for i in infos]
    for i in infos:
        assert i.window_offset == random_window(SHAPE, 0.5, 3, i.setup)[0]


def test_window_crops_and_resamples_a_ramp(files):
    maps, _, infos = file_maps([0, 1, 2], [files["ramp"]], grid=(10, 5), window=0.5, seed=1,
                               return_info=True)
    for k, info in enumerate(infos):
        (i0, j0), (w1, w2) = info.window_offset, info.window_cells
        # new cell centres in source-cell index coordinates (cell c is centred at c)
        ci = i0 + (np.arange(10) + 0.5) * w1 / 10 - 0.5
        cj = j0 + (np.arange(5) + 0.5) * w2 / 5 - 0.5
        expected = 1.0 + 0.5 * ci[:, None] + 2.0 * cj[None, :]
        np.testing.assert_allclose(maps[k, 0], expected, rtol=0, atol=1e-12)  # integer ratios
    # a non-integer ratio (area averages over partial cells) and up-sampling (linear)
    for grid, atol in (((7, 9), 0.25), ((40, 30), 1e-12)):
        maps, _, infos = file_maps([0], [files["ramp"]], grid=grid, window=0.5, seed=1,
                                   return_info=True)
        (i0, j0), (w1, w2) = infos[0].window_offset, infos[0].window_cells
        ci = (np.arange(grid[0]) + 0.5) * w1 / grid[0] - 0.5
        cj = (np.arange(grid[1]) + 0.5) * w2 / grid[1] - 0.5
        inner_i = (ci >= 0) & (ci <= w1 - 1)  # linear interpolation is clamped at the ends
        inner_j = (cj >= 0) & (cj <= w2 - 1)
        expected = 1.0 + 0.5 * (i0 + ci[:, None]) + 2.0 * (j0 + cj[None, :])
        np.testing.assert_allclose(maps[0, 0][np.ix_(inner_i, inner_j)],
                                   expected[np.ix_(inner_i, inner_j)], rtol=0, atol=atol)


def test_window_is_shared_by_every_layer_of_a_setup(files, tmp_path):
    z = _elevation()
    np.save(tmp_path / "dem_as_map.npy", z)
    dem = DEM(z, CELL, CELL, "test dem")
    maps, names, infos = file_maps(
        [0, 1, 2], [str(tmp_path / "dem_as_map.npy"), files["ramp"]], elevation=dem,
        derived=["shade", "slope"], grid=8, window=0.5, seed=2, return_info=True,
    )
    assert names == ("dem_as_map", "ramp", "shade", "slope")
    terrain, tinfos = terrain_maps([0, 1, 2], grid=8, window=0.5, seed=2, elevation=dem,
                                   return_info=True)
    for k, info in enumerate(infos):
        assert info.window_offset == tinfos[k].window_offset
        assert info.window_offset == random_window(SHAPE, 0.5, 2, k)[0]
        assert info.terrain is not None and info.terrain.sun_azimuth == tinfos[k].sun_azimuth
        window = (info.window_offset, info.window_cells)
        np.testing.assert_array_equal(maps[k, 0], resample(dem_window(z, *window), 8))
        np.testing.assert_array_equal(maps[k, 1], resample(dem_window(_ramp(), *window), 8))
        np.testing.assert_array_equal(maps[k, 2:], terrain[k, 1:])
    # without derived layers the DEM only fixes the grid; the windows are the same
    _, _, plain = file_maps([0, 1, 2], [files["ramp"]], elevation=dem, derived=[], grid=8,
                            window=0.5, seed=2, return_info=True)
    assert [i.window_offset for i in plain] == [i.window_offset for i in infos]
    assert all(i.terrain is None for i in plain)


def test_window_without_mass_is_an_error(tmp_path):
    m = np.zeros(SHAPE)
    m[0, 0] = 1.0
    np.save(tmp_path / "corner.npy", m)
    with pytest.raises(ValueError, match=r"\[.corner.\] are zero everywhere in the window of"):
        file_maps(range(20), [str(tmp_path / "corner.npy")], grid=4, window=0.1)


@pytest.mark.parametrize("window", [0.0, 1.5, float("nan"), "wide"])
def test_bad_window(files, window):
    with pytest.raises(ValueError, match=r"window must be a fraction in \(0, 1\]"):
        file_maps(2, [files["ramp"]], window=window)


# --------------------------------------------------------------------------- the dataset


def test_window_one_keeps_whole_maps(files):
    paths = [files["ramp"], files["entropy"]]
    old = np.broadcast_to(load_maps(paths), (3, 2, *SHAPE)).copy()
    for keys in ({}, {"window": 1.0}):
        maps, names, info = setups.dataset_maps(_dataset(paths=paths, **keys), np.arange(3), 0,
                                                (1.0, 1.0))
        np.testing.assert_array_equal(maps, old)  # whole maps, `grid` unused
        assert names == ("objective_1", "objective_2")
        np.testing.assert_array_equal(info["window_offset"], np.zeros((3, 2)))
        np.testing.assert_array_equal(info["window_cells"], np.tile(SHAPE, (3, 1)))


def test_paths_with_window_are_resampled_to_grid(files):
    ds = _dataset(paths=[files["ramp"], files["entropy"]], window=0.5)
    maps, names, info = setups.dataset_maps(ds, np.arange(3), 5, (1.0, 1.0))
    assert maps.shape == (3, 2, 8, 8) and names == ("objective_1", "objective_2")
    for k in range(3):
        window = info["window_offset"][k].astype(int), info["window_cells"][k].astype(int)
        assert tuple(window[1]) == (20, 15)
        np.testing.assert_array_equal(maps[k, 0], resample(dem_window(_ramp(), *window), 8))


def test_elevation_only_equals_terrain_maps(files):
    dem = DEM(_elevation(), CELL, CELL, "test")
    for window in (0.5, 1.0):
        ds = _dataset(elevation_path=files["dem"], dx=CELL, dy=CELL, window=window)
        maps, names, info = setups.dataset_maps(ds, np.arange(2), 0, (1.0, 1.0))
        expected, tinfo = terrain_maps(2, grid=8, window=window, elevation=dem, return_info=True)
        np.testing.assert_array_equal(maps, expected)
        assert names == TERRAIN_OBJECTIVES
        assert set(info) == {"window_offset", "window_cells", "sun_azimuth", "sun_elevation",
                             "shadow_fraction"}
        np.testing.assert_array_equal(info["window_offset"], [t.window_offset for t in tinfo])
    np.testing.assert_array_equal(info["window_cells"], np.tile(SHAPE, (2, 1)))  # whole DEM


def test_mixed_layers_order_and_names(files):
    ds = _dataset(paths=[files["entropy"]], elevation_path=files["dem"], dx=CELL, dy=CELL,
                  derived=["slope", "shade"], window=0.5)
    maps, names, info = setups.dataset_maps(ds, np.arange(2), 0, (1.0, 1.0))
    assert names == ("my_entropy", "slope", "shade") and maps.shape == (2, 3, 8, 8)
    terrain = terrain_maps(2, grid=8, window=0.5, elevation=DEM(_elevation(), CELL, CELL, "t"))
    np.testing.assert_array_equal(maps[:, 1], terrain[:, 2])
    np.testing.assert_array_equal(maps[:, 2], terrain[:, 1])
    user = np.load(files["entropy"])
    for k in range(2):
        window = info["window_offset"][k].astype(int), info["window_cells"][k].astype(int)
        np.testing.assert_array_equal(maps[k, 0], resample(dem_window(user, *window), 8))
    assert {"sun_azimuth", "sun_elevation"} <= set(info)
    # names: one per user map (derived names follow) or one per objective
    _, names, _ = setups.dataset_maps({**ds, "objective_names": ["heat"]}, np.arange(1), 0,
                                      (1.0, 1.0))
    assert names == ("heat", "slope", "shade")
    _, names, _ = setups.dataset_maps({**ds, "objective_names": ["a", "b", "c"]}, np.arange(1), 0,
                                      (1.0, 1.0))
    assert names == ("a", "b", "c")
    with pytest.raises(ValueError, match=r"have 2 entries; expected 1 \(one per user map\) or 3 "
                                         r"\(one per objective: the 1 user maps, then the "
                                         r"derived layers \['slope', 'shade'\]\)"):
        setups.dataset_maps({**ds, "objective_names": ["a", "b"]}, np.arange(1), 0, (1.0, 1.0))
    with pytest.raises(ValueError, match=r"have 3 entries; expected 1 \(one per user map\)$"):
        file_maps(1, [files["ramp"]], names=["x", "y", "z"], grid=4)
    # default with an elevation model: all three derived layers after the user maps
    _, names, _ = setups.dataset_maps({**ds, "derived": None}, np.arange(1), 0, (1.0, 1.0))
    assert names == ("my_entropy", *TERRAIN_OBJECTIVES)
    # a user stem equal to a derived name is made unique
    dem = DEM(_elevation(), CELL, CELL, "t")
    _, names = file_maps(1, [files["dem"]], elevation=dem, derived=None, grid=4)
    assert names == ("dem", *TERRAIN_OBJECTIVES)


def test_mismatched_shapes_name_both(files):
    ds = _dataset(paths=[files["small"]], elevation_path=files["dem"], dx=CELL, dy=CELL)
    with pytest.raises(ValueError, match=r"shape \(20, 15\) are not co-registered with the "
                       r"elevation model .*dem\.npy of shape \(40, 30\)"):
        setups.dataset_maps(ds, np.arange(2), 0, (1.0, 1.0))


@pytest.mark.parametrize(("derived", "match"), [
    (["shade", "aspect"], r"unknown derived layer 'aspect' in derived=\['shade', 'aspect'\]; "
                          r"expected names among \['entropy', 'shade', 'slope'\]"),
    (["slope", "slope"], r"repeats \['slope'\]; expected each layer at most once"),
])
def test_bad_derived_names(files, derived, match):
    ds = _dataset(paths=[files["entropy"]], elevation_path=files["dem"], dx=CELL, dy=CELL,
                  derived=derived)
    with pytest.raises(ValueError, match=match):
        setups.dataset_maps(ds, np.arange(2), 0, (1.0, 1.0))


def test_derived_needs_an_elevation_model(files):
    with pytest.raises(ValueError, match=r"derived layers \['shade'\] need an elevation model"):
        setups.dataset_maps(_dataset(paths=[files["entropy"]], derived=["shade"]), np.arange(2),
                            0, (1.0, 1.0))
    with pytest.raises(ValueError, match="no objective maps"):
        setups.dataset_maps(_dataset(elevation_path=files["dem"], dx=CELL, dy=CELL, derived=[]),
                            np.arange(2), 0, (1.0, 1.0))
    assert derived_layers(None, elevation=False) == ()
    assert derived_layers("shade") == ("shade",)


def test_terrain_dataset_honours_derived():
    ds = {**resolved(["dataset=terrain", "dataset.grid=8"])["dataset"], "derived": ["slope"]}
    maps, names, _ = setups.dataset_maps(ds, np.arange(1), 0, (1.0, 1.0))
    assert names == ("slope",) and maps.shape == (1, 1, 8, 8)


# --------------------------------------------------------------------------- end to end


def test_run_job_with_windows(files, tmp_path):
    cfg = resolved([
        "dataset=files", f"dataset.paths=[{files['ramp']},{files['entropy']}]",
        "dataset.window=0.5", "dataset.grid=8", "setups=2", "iterations=2", "problem.T=8",
        "problem.K=3", "budget=[0.5]", "combine.strategy=equal", "method=uniform",
        "progress=false",
    ])
    assert cfg["dataset"]["derived"] is None
    assert run_job(cfg, tmp_path / "job", cache_dir=tmp_path / "cache") == "done"
    plan = io.read_npz(tmp_path / "job" / "plan.npz")
    assert plan["maps"].shape == (2, 2, 8, 8)
    expected = [random_window(SHAPE, 0.5, cfg["seed"], s) for s in plan["setup_ids"]]
    np.testing.assert_array_equal(plan["info_window_offset"], [w[0] for w in expected])
    np.testing.assert_array_equal(plan["info_window_cells"], [w[1] for w in expected])


def test_a_map_file_edited_in_place_is_new_input(files, tmp_path):
    """The job hash and the cell cache cover the contents of the files a config names, not only
    their paths: after a map file is overwritten, re-running into the same job folder with the
    same cache recomputes (a fresh run's numbers), where it used to skip, or read the old
    file's trajectory from the cache. A config without files hashes as before."""
    from ergosense.experiment.config import input_fingerprint, job_hash

    path = str(tmp_path / "edited.npy")
    np.save(path, np.load(files["ramp"]))
    overrides = ["dataset=files", f"dataset.paths=[{path},{files['entropy']}]",
                 "dataset.grid=8", "setups=2", "iterations=5", "problem.T=8", "problem.K=3",
                 "budget=[0.5]", "combine.strategy=equal", "method=uniform", "progress=false"]
    cfg = resolved(overrides)
    job, cache = tmp_path / "job", tmp_path / "cache"
    assert run_job(cfg, job, cache_dir=cache) == "done"
    before = io.read_npz(job / "plan.npz")["positions"]
    assert run_job(cfg, job, cache_dir=cache) == "skipped"  # the same files: skipped
    np.save(path, np.load(files["ramp"])[::-1] ** 2 + 0.1)  # a different map, same path
    assert run_job(cfg, job, cache_dir=cache) == "done"
    after = io.read_npz(job / "plan.npz")["positions"]
    assert run_job(cfg, tmp_path / "fresh", cache_dir=tmp_path / "fresh_cache") == "done"
    np.testing.assert_array_equal(after, io.read_npz(tmp_path / "fresh" / "plan.npz")["positions"])
    assert not np.array_equal(before, after)
    recorded = json.loads((job / "job.json").read_text())["_input_files"]
    assert set(recorded) == {path, files["entropy"]}
    assert input_fingerprint(resolved(["setups=2"])) == {}  # no files: the hash as before
    assert job_hash(cfg) != job_hash(resolved([*overrides[:1], f"dataset.paths=[{path}]",
                                               *overrides[2:]]))


def test_layer_names_from_files(tmp_path):
    m = np.ones((4, 3))
    np.save(tmp_path / "heat.npy", m)
    np.save(tmp_path / "stack.npy", np.stack([m, m]))
    np.savez(tmp_path / "gas.npz", day=m, night=np.stack([m, m]))
    np.savez(tmp_path / "one.npz", m)
    paths = [tmp_path / n for n in ("heat.npy", "stack.npy", "gas.npz", "one.npz")]
    maps, names = load_maps(paths, return_names=True)
    assert maps.shape == (7, 4, 3)
    assert names == ("heat", "stack_1", "stack_2", "gas_day", "gas_night_1", "gas_night_2", "one")
    _, names = file_maps(1, [tmp_path / "heat.npy", tmp_path / "heat.npy"], grid=4)
    assert names == ("heat", "heat_2")


def test_a_text_file_named_npy_is_named_as_not_a_npy_file(tmp_path):
    np.save(tmp_path / "a.npy", np.ones((8, 8)))
    (tmp_path / "b.npy").write_text("1 2\n3 4\n")
    with pytest.raises(ValueError, match=r"cannot read .*b\.npy as \.npy: it is not a NumPy "
                                         r"\.npy file \(no \.npy header\); a text grid is read "
                                         r"from \.csv or \.txt"):
        load_maps([tmp_path / "a.npy", tmp_path / "b.npy"])


def test_a_range_of_one_value_is_named(tmp_path):
    from ergosense.maps import synthetic_maps

    with pytest.raises(ValueError, match=r"n_peaks must be a number or a range \[lo, hi\], got "
                                         r"\[2\]"):
        synthetic_maps([0], n_peaks=[2])
    with pytest.raises(ValueError, match=r"sun_azimuth must be a number or a range \[lo, hi\]"):
        terrain_maps([0], sun_azimuth=[10.0, 20.0, 30.0])
