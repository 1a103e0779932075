"""Randomised experiment setups: teams, team sizes, maps per dataset (SPEC 8)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from _jobs import N_OBJ, job_cfg

from ergosense.experiment import setups
from ergosense.maps import TERRAIN_OBJECTIVES

# =========================================================================== setups


@pytest.mark.parametrize("n_sensors", [1, 2, 3, 5])
def test_team_for_single_and_homogeneous(n_sensors):
    single = setups.team_for("single", 1, n_sensors, seed=0, setup=0)
    assert single.shape == (1, n_sensors) and single.dtype == bool and single.all()
    homo = setups.team_for("homogeneous", 4, n_sensors, seed=0, setup=3)
    assert homo.shape == (4, n_sensors) and homo.all()


def test_team_for_single_rejects_a_team():
    with pytest.raises(ValueError, match="single"):
        setups.team_for("single", 3, 3, seed=0, setup=0)


def test_team_for_heterogeneous_covers_every_sensor_and_agent():
    seen = set()
    for n_sensors in (1, 2, 3, 4):
        for size in (1, 2, 3, 5, 10):
            for setup in range(15):
                team = setups.team_for("heterogeneous", size, n_sensors, seed=7, setup=setup)
                assert team.shape == (size, n_sensors) and team.dtype == bool
                assert team.any(axis=1).all(), "an agent carries no sensor"
                assert team.any(axis=0).all(), "a sensor is carried by no agent"
                again = setups.team_for("heterogeneous", size, n_sensors, seed=7, setup=setup)
                np.testing.assert_array_equal(team, again)
                if n_sensors == 3 and size == 3:
                    seen.add(team.tobytes())
    assert len(seen) > 5, "heterogeneous teams should vary with the setup id"
    # the seed matters too
    a = [setups.team_for("heterogeneous", 5, 3, seed=0, setup=s).tobytes() for s in range(10)]
    b = [setups.team_for("heterogeneous", 5, 3, seed=1, setup=s).tobytes() for s in range(10)]
    assert a != b


def test_team_for_heterogeneous_is_not_always_homogeneous():
    teams = [setups.team_for("heterogeneous", 4, 3, seed=0, setup=s) for s in range(20)]
    assert any(not t.all() for t in teams)


@pytest.mark.parametrize("bad", ["nope", "Single", ""])
def test_team_for_bad_scenario_names_the_value(bad):
    with pytest.raises(ValueError, match=re.escape(repr(bad))):
        setups.team_for(bad, 2, 3, seed=0, setup=0)


def test_setup_plan_cycles_over_sizes():
    ids, sizes = setups.setup_plan(25, range(3, 11), per_size=False)
    np.testing.assert_array_equal(ids, np.arange(25))
    counts = {m: int((sizes == m).sum()) for m in range(3, 11)}
    assert set(counts) == set(range(3, 11)) and min(counts.values()) >= 3
    assert sum(counts.values()) == 25
    np.testing.assert_array_equal(sizes, [3 + s % 8 for s in range(25)])


def test_setup_plan_per_size():
    ids, sizes = setups.setup_plan(4, [2, 5, 3], per_size=True)
    assert len(ids) == 12 and len(set(ids.tolist())) == 12
    np.testing.assert_array_equal(ids, np.arange(12))
    for m in (2, 5, 3):
        assert int((sizes == m).sum()) == 4
    np.testing.assert_array_equal(sizes, [2] * 4 + [5] * 4 + [3] * 4)


@pytest.mark.parametrize("args", [(0, [3], False), (2, [], False), (2, [0], False),
                                  (-1, [3], True)])
def test_setup_plan_rejects_bad_input(args):
    with pytest.raises(ValueError):
        setups.setup_plan(*args)


@pytest.mark.parametrize("scenario", ["single", "homogeneous", "heterogeneous"])
def test_make_setups_same_for_every_method(scenario):
    made = []
    for method in ("uniform", "heuristic", "mosse_free_polish"):
        cfg = job_cfg(f"scenario={scenario}", f"method={method}")
        made.append(setups.make_setups(cfg["dataset"], cfg["scenario"], setups=cfg["setups"],
                                       seed=cfg["seed"], domain=cfg["problem"]["domain"]))
    first = made[0]
    expected_sizes = [1, 1] if scenario == "single" else [2, 3]
    np.testing.assert_array_equal(first.team_sizes, expected_sizes)
    assert first.maps.shape == (2, N_OBJ, 16, 16)
    for other in made[1:]:
        np.testing.assert_array_equal(other.ids, first.ids)
        np.testing.assert_array_equal(other.maps, first.maps)
        for a, b in zip(other.teams, first.teams, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(other.starts, first.starts, strict=True):
            np.testing.assert_array_equal(a, b)
        assert other.objective_names == first.objective_names


def test_make_setups_depends_on_seed():
    cfg = job_cfg("scenario=heterogeneous")
    a = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    b = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=1, domain=(1.0, 1.0))
    assert not np.array_equal(a.maps, b.maps)
    assert not np.array_equal(a.starts[0], b.starts[0])


def test_make_setups_terrain():
    cfg = job_cfg("dataset=terrain", "scenario=homogeneous")
    s = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    assert s.maps.shape == (2, len(TERRAIN_OBJECTIVES), 16, 16)
    assert s.objective_names == tuple(TERRAIN_OBJECTIVES)
    assert np.isfinite(s.maps).all() and (s.maps >= 0).all()
    assert {"sun_azimuth", "sun_elevation"} <= set(s.info)
    assert np.all((s.info["sun_azimuth"] >= 90) & (s.info["sun_azimuth"] <= 270))


def test_make_setups_files(tmp_path):
    rng = np.random.default_rng(0)
    grids = [rng.random((16, 16)) + 0.1 for _ in range(2)]
    paths = []
    for i, g in enumerate(grids):
        np.save(tmp_path / f"m{i}.npy", g)
        paths.append(str(tmp_path / f"m{i}.npy"))
    cfg = job_cfg("dataset=files", f"dataset.paths=[{paths[0]},{paths[1]}]",
                  "dataset.objective_names=[heat,gas]", "scenario=heterogeneous")
    s = setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))
    assert s.maps.shape == (2, 2, 16, 16)
    for k in range(2):
        np.testing.assert_allclose(s.maps[k], np.stack(grids))
    assert s.objective_names == ("heat", "gas")
    for team in s.teams:
        assert team.shape[1] == 2 and team.any(0).all() and team.any(1).all()


def test_make_setups_files_without_paths():
    cfg = job_cfg("dataset=files")
    with pytest.raises(ValueError, match="paths"):
        setups.make_setups(cfg["dataset"], cfg["scenario"], setups=2, seed=0, domain=(1.0, 1.0))


def test_make_setups_bad_names():
    cfg = job_cfg()
    with pytest.raises(ValueError, match="'marsh'"):
        setups.make_setups({**cfg["dataset"], "name": "marsh"}, cfg["scenario"], setups=2, seed=0,
                           domain=(1.0, 1.0))
    with pytest.raises(ValueError, match="'crowd'"):
        setups.make_setups(cfg["dataset"], {**cfg["scenario"], "name": "crowd"}, setups=2, seed=0,
                           domain=(1.0, 1.0))


