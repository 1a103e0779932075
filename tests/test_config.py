"""Hydra config tree (conf/): every option of every group composes, values, typed-schema errors."""

from __future__ import annotations

import pytest
import yaml
from _config import CONF, compose_cfg, resolved
from hydra.errors import ConfigCompositionException, MissingConfigException
from hydra.types import RunMode

from ergosense import method_names

METHODS = sorted(method_names())
DATASETS = ("synthetic", "terrain", "files")
SCENARIOS = ("single", "homogeneous", "heterogeneous")
TINY = ["setups=2", "iterations=5", "problem.T=10", "problem.K=4", "dataset.grid=16",
        "team_sizes=[2,3]", "budget=[0.25,0.5]"]


def group_yaml(group: str, option: str) -> dict:
    return yaml.safe_load((CONF / group / f"{option}.yaml").read_text()) or {}


def group_options(group: str) -> set[str]:
    """A group's options: the method registry, else the packaged yaml files."""
    if group == "method":
        return set(METHODS)
    return {p.stem for p in (CONF / group).glob("*.yaml")}


# --------------------------------------------------------------------------- defaults


def test_default_config_values():
    cfg = resolved()
    assert cfg["method"] == {"name": "mosse_systematic_polish", "polish_iterations": None}
    assert cfg["dataset"]["name"] == "synthetic"
    assert cfg["scenario"] == {"name": "single", "team_sizes": [1], "per_size": False}
    assert cfg["budget"] == [0.1, 0.25, 0.5, 0.85]
    assert cfg["setups"] == 25
    assert cfg["team_sizes"] == [3, 4, 5, 6, 7, 8, 9, 10]
    assert cfg["per_size"] is False
    assert cfg["seed"] == 0 and cfg["iterations"] == 300
    expected_problem = {"K": 10, "T": 100, "dt": 0.1, "u_max": 0.5, "domain": [1.0, 1.0],
                        "dynamics": "single_integrator", "omega_max": 3.0}
    assert {k: cfg["problem"][k] for k in expected_problem} == expected_problem
    assert cfg["objective"]["beta"] == pytest.approx(1e-3)
    assert cfg["combine"]["strategy"] == "topsis"
    assert cfg["cache_dir"] is None and cfg["save_plans"] is True
    assert cfg["name"] == "default"


def test_tiny_overrides_apply():
    cfg = resolved(TINY)
    assert cfg["setups"] == 2 and cfg["iterations"] == 5
    assert cfg["problem"]["T"] == 10 and cfg["problem"]["K"] == 4
    assert cfg["dataset"]["grid"] == 16
    assert cfg["budget"] == [0.25, 0.5]
    assert isinstance(cfg["budget"][0], float)


def test_scalar_budget_is_allowed():
    assert resolved(["budget=0.3"])["budget"] == pytest.approx(0.3)


# --------------------------------------------------------------------------- groups


def test_method_group_lists_expected_options():
    mosse = {f"mosse_{p}{suffix}" for p in ("free", "equal", "weights", "systematic", "greedy")
             for suffix in ("", "_polish")}
    assert {"uniform", "heuristic", "greedy"} | mosse <= set(METHODS)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_option_composes(method):
    """The method group is generated from the registry: one option per registered method."""
    cfg = resolved([f"method={method}"])
    assert cfg["method"]["name"] == method
    assert set(cfg["method"]) == {"name", "polish_iterations"}
    assert cfg["method"]["polish_iterations"] is None


def test_no_method_files_to_keep_in_step():
    assert not (CONF / "method").exists()


def test_polish_iterations_overridable_in_any_method():
    assert resolved(["method=mosse_free_polish", "method.polish_iterations=7"])["method"][
        "polish_iterations"] == 7
    # the key is in the group schema, so a sweep over methods may set it for every option
    assert resolved(["method=uniform", "method.polish_iterations=3"])["method"][
        "polish_iterations"] == 3


@pytest.mark.parametrize("dataset", DATASETS)
def test_every_dataset_option_composes(dataset):
    cfg = resolved([f"dataset={dataset}"])
    assert cfg["dataset"]["name"] == dataset
    for key, value in group_yaml("dataset", dataset).items():
        assert cfg["dataset"][key] == value, key
    assert cfg["dataset"]["grid"] == 64 and cfg["dataset"]["n_maps"] == 3


def test_dataset_specific_values():
    syn = resolved(["dataset=synthetic"])["dataset"]
    assert syn["n_peaks"] == [1, 3] and syn["width"] == [0.05, 0.15] and syn["margin"] == 0.1
    ter = resolved(["dataset=terrain"])["dataset"]
    assert ter["window"] == 0.5 and ter["sun_azimuth"] == [90.0, 270.0]
    assert ter["sun_elevation"] == [15.0, 45.0] and ter["n_entropy_samples"] == 15
    fil = resolved(["dataset=files"])["dataset"]
    assert fil["paths"] == [] and fil["elevation_path"] is None
    assert fil["dx"] is None and fil["dy"] is None and fil["objective_names"] is None


def test_dataset_keys_of_one_option_overridable_in_another():
    cfg = resolved(["dataset=synthetic", "dataset.window=0.3", "dataset.paths=[a.npy,b.npy]"])
    assert cfg["dataset"]["window"] == 0.3
    assert cfg["dataset"]["paths"] == ["a.npy", "b.npy"]
    cfg = resolved(["dataset=files", "dataset.elevation_path=dem.npy", "dataset.dx=30.0"])
    assert cfg["dataset"]["elevation_path"] == "dem.npy" and cfg["dataset"]["dx"] == 30.0


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_option_composes(scenario):
    cfg = resolved([f"scenario={scenario}"])
    assert cfg["scenario"]["name"] == scenario
    assert set(cfg["scenario"]) == {"name", "team_sizes", "per_size"}


def test_single_scenario_ignores_top_level_team_sizes():
    cfg = resolved(["scenario=single", "team_sizes=[2,5]", "per_size=true"])
    assert cfg["scenario"]["team_sizes"] == [1]
    assert cfg["scenario"]["per_size"] is False


@pytest.mark.parametrize("scenario", ["homogeneous", "heterogeneous"])
def test_team_scenarios_pick_up_team_sizes_and_per_size(scenario):
    cfg = resolved([f"scenario={scenario}"])
    assert cfg["scenario"]["team_sizes"] == [3, 4, 5, 6, 7, 8, 9, 10]
    assert cfg["scenario"]["per_size"] is False
    cfg = resolved([f"scenario={scenario}", "team_sizes=[2,5]", "per_size=true"])
    assert cfg["scenario"]["team_sizes"] == [2, 5]
    assert cfg["scenario"]["per_size"] is True
    # the interpolation survives into the resolved dict the job sees (not a string)
    assert all(isinstance(m, int) for m in cfg["scenario"]["team_sizes"])


@pytest.mark.parametrize("launcher,target", [("local_parallel", "JoblibLauncher"),
                                             ("slurm", "SlurmLauncher")])
def test_launcher_options_compose(launcher, target):
    cfg = compose_cfg([f"hydra/launcher={launcher}"], hydra_keys=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    if launcher == "local_parallel":
        assert cfg.hydra.launcher.n_jobs == 2
    else:
        assert cfg.hydra.launcher.timeout_min == 60
        assert cfg.hydra.launcher.cpus_per_task == 1
        assert list(cfg.hydra.launcher.setup) == ["export OMP_NUM_THREADS=1"]


# --------------------------------------------------------------------------- presets


def test_quick_preset():
    cfg = compose_cfg(["experiment=quick"], hydra_keys=True)
    assert cfg.name == "quick" and cfg.setups == 6 and cfg.iterations == 150
    assert list(cfg.team_sizes) == [3, 4, 5] and cfg.problem.T == 60
    assert cfg.hydra.mode == RunMode.MULTIRUN
    params = dict(cfg.hydra.sweeper.params)
    assert set(params) == {"dataset", "scenario", "method"}
    assert params["dataset"].split(",") == ["synthetic", "terrain"]
    assert params["scenario"].split(",") == ["single", "homogeneous", "heterogeneous"]
    assert set(params["method"].split(",")) <= set(METHODS)
    assert {"uniform", "heuristic", "mosse_free", "mosse_systematic_polish"} <= set(
        params["method"].split(","))
    assert cfg.hydra.sweep.dir == "multirun/quick"
    # the preset's values reach the team scenarios
    plain = resolved(["experiment=quick", "scenario=homogeneous"])
    assert plain["scenario"]["team_sizes"] == [3, 4, 5]


def test_paper_preset():
    cfg = compose_cfg(["experiment=paper"], hydra_keys=True)
    assert cfg.name == "paper" and cfg.setups == 25
    assert list(cfg.team_sizes) == list(range(3, 11))
    assert list(cfg.budget) == [0.1, 0.25, 0.5, 0.85]
    assert cfg.hydra.mode == RunMode.MULTIRUN
    params = dict(cfg.hydra.sweeper.params)
    assert params["dataset"].split(",") == ["synthetic", "terrain"]
    assert params["scenario"].split(",") == ["single", "homogeneous", "heterogeneous"]
    methods = params["method"].split(",")
    assert set(methods) <= set(METHODS)
    assert {"uniform", "heuristic", "lawnmower", "random", "greedy", "mosse_free", "mosse_equal",
            "mosse_systematic", "mosse_systematic_polish"} == set(methods)
    assert cfg.hydra.sweep.dir == "multirun/paper"


GROUPS = ("method", "dataset", "scenario")
PRESETS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_sweeps_valid_options(preset):
    """Every preset is a multirun whose swept values all compose (first and last cell too)."""
    cfg = compose_cfg([f"experiment={preset}"], hydra_keys=True)
    assert cfg.name == preset
    assert cfg.hydra.mode == RunMode.MULTIRUN
    params = {k: str(v).split(",") for k, v in cfg.hydra.sweeper.params.items()}
    assert {"method", "dataset", "scenario"} <= set(params)
    for key, values in params.items():
        assert len(values) == len(set(values)) >= 1, key
        if key in GROUPS:
            assert set(values) <= group_options(key), key
        else:  # a plain key: every value must pass the typed schema
            for value in values:
                compose_cfg([f"experiment={preset}", f"{key}={value}"])
    for pick in (0, -1):
        cell = [f"{k}={v[pick]}" for k, v in params.items()]
        plain = resolved([f"experiment={preset}", *cell])
        for key in GROUPS:
            assert plain[key]["name"] == params[key][pick]


def test_preset_values_can_be_overridden_on_the_command_line():
    cfg = resolved(["experiment=quick", *TINY])
    assert cfg["setups"] == 2 and cfg["iterations"] == 5 and cfg["problem"]["T"] == 10


def test_no_preset_is_a_single_run():
    cfg = compose_cfg([], hydra_keys=True)
    assert cfg.hydra.mode in (None, RunMode.RUN)
    assert cfg.hydra.sweep.dir == "multirun/default"


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("override", ["solver.not_a_key=1", "method.not_a_key=1",
                                      "dataset.not_a_key=1", "problem.not_a_key=1",
                                      "scenario.not_a_key=1", "not_a_key=1"])
def test_unknown_key_fails_at_composition(override):
    with pytest.raises(ConfigCompositionException, match="not_a_key"):
        compose_cfg([override])


@pytest.mark.parametrize("override", ["setups=abc", "iterations=1.5", "problem.K=ten",
                                      "problem.T=2.5", "dataset.grid=1.5", "per_size=maybe",
                                      "solver.lr=fast", "team_sizes=[2,x]"])
def test_wrong_type_fails_at_composition(override):
    with pytest.raises(ConfigCompositionException):
        compose_cfg([override])


@pytest.mark.parametrize("group", ["method", "dataset", "scenario", "experiment"])
def test_unknown_group_option_names_the_option(group):
    with pytest.raises(MissingConfigException) as info:
        compose_cfg([f"{group}=nope"])
    text = str(info.value)
    assert f"{group}/nope" in text
    if group == "method":
        for m in METHODS:
            assert m in text  # Hydra lists the available options
