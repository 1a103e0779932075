"""A user's prior from files (``dataset.prior_paths``): co-registered with ``dataset.paths``,
the same formats, checks and windows; used as read unless a perturbation is set."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _config import resolved

from ergosense.experiment import io, setups
from ergosense.experiment.job import run_job
from ergosense.maps import DEM, dem_window, load_maps, perturb_maps, resample
from ergosense.maps.files import file_maps, file_priors

SHAPE = (24, 18)
CELL = 30.0


def _grid(f):
    i, j = np.meshgrid(np.arange(SHAPE[0]), np.arange(SHAPE[1]), indexing="ij")
    return f(i, j)


@pytest.fixture
def files(tmp_path):
    """Truth maps and their priors: a ramp and its prior 2 x ramp + 1 (linear, so a resampled
    window of the prior is exactly 2 x that of the truth + 1), a bump and a shifted bump."""
    ramp = _grid(lambda i, j: 1.0 + 0.5 * i + 2.0 * j)
    bump = _grid(lambda i, j: 0.1 + np.exp(-((i - 8) ** 2 + (j - 9) ** 2) / 18.0))
    moved = _grid(lambda i, j: 0.1 + np.exp(-((i - 12) ** 2 + (j - 7) ** 2) / 18.0))
    dem = _grid(lambda i, j: 300.0 + 40.0 * np.sin(i / 5.0) * np.cos(j / 4.0) + 2.0 * i)
    out = {"ramp": ramp, "ramp_prior": 2 * ramp + 1, "bump": bump, "bump_prior": moved,
           "dem": dem}
    paths = {}
    for key, arr in out.items():
        paths[key] = str(tmp_path / f"{key}.npy")
        np.save(paths[key], arr)
    paths["bump_prior_csv"] = str(tmp_path / "bump_prior.csv")
    np.savetxt(paths["bump_prior_csv"], moved, delimiter=",")
    return paths


def _dataset(files, prior=("ramp_prior", "bump_prior"), **keys) -> dict:
    return {"name": "files", "grid": 8, "paths": [files["ramp"], files["bump"]],
            "prior_paths": [files[k] for k in prior], **keys}


def _make(dataset, n=3, seed=0):
    return setups.make_setups(dataset, {"name": "single", "team_sizes": [1]}, setups=n, seed=seed,
                              domain=(1.0, 1.0))


def _cfg_prior(**keys) -> dict:
    return {**resolved([])["prior"], **keys}


def test_whole_maps_prior_is_the_files_as_read(files):
    s = _make(_dataset(files, prior=("ramp_prior", "bump_prior_csv")))
    expected = load_maps([files["ramp_prior"], files["bump_prior_csv"]])
    assert s.prior.shape == s.maps.shape == (3, 2, *SHAPE)
    for k in range(3):
        np.testing.assert_array_equal(s.prior[k], expected)
        np.testing.assert_array_equal(s.maps[k], load_maps([files["ramp"], files["bump"]]))
    # planned on as read: the default strengths perturb nothing
    prior = _cfg_prior()
    assert prior["noise"] == 0.0 and prior["shift"] == 0.0
    np.testing.assert_array_equal(setups.planning_prior(s, prior, 0), s.prior)
    assert not setups.exact_prior(s, prior)


def test_windowed_prior_is_coregistered_with_the_truth(files):
    ds = _dataset(files, window=0.5, grid=(6, 5))
    s = _make(ds, n=4, seed=2)
    assert len({tuple(o) for o in s.info["window_offset"]}) > 1  # windows differ per setup
    # a linear prior resamples to the same linear function of the truth, cell for cell
    np.testing.assert_allclose(s.prior[:, 0], 2 * s.maps[:, 0] + 1, rtol=1e-12)
    moved = np.load(files["bump_prior"])
    for k in range(4):
        offset = s.info["window_offset"][k].astype(int)
        cells = s.info["window_cells"][k].astype(int)
        np.testing.assert_array_equal(s.prior[k, 1], resample(dem_window(moved, offset, cells),
                                                              (6, 5)))
    # the prior of a truth is the truth: identical files give identical maps in every window
    same = _make({**ds, "prior_paths": ds["paths"]}, n=4, seed=2)
    np.testing.assert_array_equal(same.prior, same.maps)
    np.testing.assert_array_equal(same.maps, s.maps)


def test_prior_with_an_elevation_model_and_derived_layers(files):
    dem = DEM(np.load(files["dem"]), CELL, CELL, "dem")
    paths = [files["ramp"]]
    maps, _, infos = file_maps([0, 1], paths, elevation=dem, derived=["slope"], grid=8,
                               window=0.5, seed=1, return_info=True)
    prior = file_priors([files["ramp_prior"]], paths, maps, infos)
    np.testing.assert_allclose(prior[:, 0], 2 * maps[:, 0] + 1, rtol=1e-12)
    np.testing.assert_array_equal(prior[:, 1], maps[:, 1])  # a derived layer is its own prior
    # the same through the dataset
    s = _make(_dataset(files, prior=("ramp_prior",), paths=paths, elevation_path=files["dem"],
                       dx=CELL, dy=CELL, derived=["slope"], window=0.5), n=2, seed=1)
    np.testing.assert_array_equal(s.prior, prior)


def test_a_set_perturbation_perturbs_the_file_prior(files):
    s = _make(_dataset(files))
    for keys in ({"noise": 0.5}, {"model": "additive", "noise": 0.3},
                 {"model": "shift", "shift": 2.0}):
        prior = _cfg_prior(**keys)
        out = setups.planning_prior(s, prior, 4)
        np.testing.assert_array_equal(
            out, perturb_maps(s.prior, prior["noise"], prior["length"], 4, s.ids,
                              model=prior["model"], shift=prior["shift"]))
        assert not np.allclose(out, s.prior)


# --------------------------------------------------------------------------- bad prior files


def _bad(tmp_path, name, arr):
    path = tmp_path / name
    np.save(path, arr)
    return str(path)


def test_count_mismatch_names_both_lists(files):
    with pytest.raises(ValueError, match=r"prior_paths has 1 file\(s\) \[.*ramp_prior\.npy'\] but "
                                         r"paths has 2 .*expected one prior file per map file"):
        _make(_dataset(files, prior=("ramp_prior",)))


def test_shape_mismatch_names_the_prior_file(files, tmp_path):
    small = _bad(tmp_path, "small_prior.npy", np.ones((12, 9)))
    with pytest.raises(ValueError, match=r"prior file .*small_prior\.npy holds 1 map\(s\) of "
                                         r"grid \(12, 9\), its map file .*bump\.npy 1 of grid "
                                         r"\(24, 18\)"):
        _make({**_dataset(files), "prior_paths": [files["ramp_prior"], small]})


def test_map_count_mismatch_names_the_prior_file(files, tmp_path):
    stack = _bad(tmp_path, "two_prior.npy", np.ones((2, *SHAPE)))
    with pytest.raises(ValueError, match=r"prior file .*two_prior\.npy holds 2 map\(s\).*its map "
                                         r"file .*ramp\.npy 1 of grid"):
        _make({**_dataset(files), "prior_paths": [stack, files["bump_prior"]]})


def test_missing_and_invalid_prior_files_are_named(files, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"map file not found: .*nowhere\.npy"):
        _make({**_dataset(files),
               "prior_paths": [files["ramp_prior"], str(tmp_path / "nowhere.npy")]})
    neg = _bad(tmp_path, "neg_prior.npy", -np.ones(SHAPE))
    with pytest.raises(ValueError, match=r"neg_prior\.npy contains negative values"):
        _make({**_dataset(files), "prior_paths": [neg, files["bump_prior"]]})
    zero = _bad(tmp_path, "zero_prior.npy", np.zeros(SHAPE))
    with pytest.raises(ValueError, match=r"zero_prior\.npy.* is zero everywhere"):
        _make({**_dataset(files), "prior_paths": [zero, files["bump_prior"]]})


def test_nan_prior_cells_become_zero_with_a_warning_naming_the_file(files, tmp_path):
    arr = np.load(files["bump_prior"])
    arr[:2, :3] = np.nan
    nan = _bad(tmp_path, "nan_prior.npy", arr)
    with pytest.warns(RuntimeWarning, match=r"nan_prior\.npy: 6 NaN cell\(s\) set to 0"):
        s = _make({**_dataset(files), "prior_paths": [files["ramp_prior"], nan]})
    assert (s.prior[:, 1, :2, :3] == 0).all() and (s.prior[:, 1, 2:] > 0).all()


def test_prior_without_mass_in_a_window_is_an_error(files, tmp_path):
    corner = np.zeros(SHAPE)
    corner[0, 0] = 1.0
    path = _bad(tmp_path, "corner_prior.npy", corner)
    with pytest.raises(ValueError, match=r"prior map 1 from .*corner_prior\.npy is zero everywhere "
                                         r"in the window of setup"):
        _make({**_dataset(files, window=0.2), "prior_paths": [files["ramp_prior"], path]}, n=10)


def test_prior_paths_need_the_files_dataset_and_map_files(files):
    with pytest.raises(ValueError, match=r"dataset\.prior_paths .* needs dataset 'files'.*got "
                                         r"dataset 'synthetic'"):
        setups.dataset_maps({**resolved([])["dataset"], "prior_paths": [files["ramp_prior"]]},
                            np.arange(2), 0, (1.0, 1.0))
    with pytest.raises(ValueError, match=r"dataset\.paths, which is empty"):
        _make({"name": "files", "grid": 8, "elevation_path": files["dem"], "dx": CELL,
               "dy": CELL, "window": 0.5, "prior_paths": [files["ramp_prior"]]}, n=1)


# --------------------------------------------------------------------------- end to end


def _job(files, tmp_path, *extra):
    cfg = resolved([
        "dataset=files", f"dataset.paths=[{files['ramp']},{files['bump']}]",
        f"dataset.prior_paths=[{files['ramp_prior']},{files['bump_prior']}]",
        "dataset.window=0.5", "dataset.grid=8", "setups=2", "iterations=2", "problem.T=8",
        "problem.K=3", "budget=[0.5]", "combine.strategy=equal", "method=uniform",
        "progress=false", *extra,
    ])
    d = tmp_path / "job"
    assert run_job(cfg, d, cache_dir=tmp_path / "cache") == "done"
    return cfg, io.read_npz(d / "plan.npz"), pd.read_parquet(d / "results.parquet")


def test_job_plans_on_the_file_prior_and_scores_on_the_truth(files, tmp_path):
    from test_job import _recompute

    cfg, plan, rows = _job(files, tmp_path)
    s = _make(cfg["dataset"], n=2, seed=cfg["seed"])
    np.testing.assert_allclose(plan["prior_maps"], s.prior.astype(np.float32))
    np.testing.assert_allclose(plan["maps"], s.maps.astype(np.float32))
    assert (rows["prior_noise"] == 0).all()
    rows = rows.set_index(["setup", "objective_index"]).sort_index()
    for e in range(len(plan["element_setup"])):
        setup = int(plan["setup_ids"][plan["element_setup"][e]])
        metrics, _, _ = _recompute(plan, e)  # against plan["maps"], the truth
        for i, value in enumerate(metrics):
            np.testing.assert_allclose(rows.loc[(setup, i), "metric"], value, rtol=1e-6)


def test_closed_loop_job_starts_from_the_file_prior(files, tmp_path):
    cfg, plan, rows = _job(files, tmp_path, "closed_loop.enabled=true", "closed_loop.rounds=2")
    s = _make(cfg["dataset"], n=2, seed=cfg["seed"])
    np.testing.assert_allclose(plan["prior_maps"], s.prior.astype(np.float32))
    assert sorted(rows["round"].unique()) == [0, 1]
    assert np.isfinite(rows["belief_rmse"]).all()
