"""One source of settings: the config schema is the library's defaults; the job hash covers
every key but a short neutral list; sweep folder names; one-line command-line errors."""

from __future__ import annotations

import copy
import dataclasses
import inspect
import json
import os
import subprocess
import sys

import pytest
from _config import resolved

import ergosense as es
from ergosense.combine import CombineSettings
from ergosense.experiment import config as cfgmod
from ergosense.experiment.naming import job_dir_name
from ergosense.maps import synthetic_maps, terrain_maps


def _defaults(cls):
    out = {}
    for f in dataclasses.fields(cls):
        value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def test_solver_objective_combine_groups_are_the_library_dataclasses():
    cfg = resolved()
    solver = _defaults(es.SolverSettings)
    for key in ("iterations", "seed"):
        assert cfg[key] == solver.pop(key)
    solver.pop("objective")
    assert cfg["solver"] == solver
    assert cfg["objective"] == _defaults(es.ObjectiveSettings)
    assert cfg["combine"] == _defaults(CombineSettings)
    # and back: the job config builds the library settings with no key renamed
    settings = cfgmod.solver_settings(cfg)
    assert settings == es.SolverSettings()


def test_problem_group_is_make_problem_defaults():
    params = inspect.signature(es.make_problem).parameters
    for key, value in resolved()["problem"].items():
        default = params[key].default
        assert value == (list(default) if isinstance(default, tuple) else default), key


def test_dataset_defaults_are_the_map_builders_defaults():
    data = resolved()["dataset"]
    syn, ter = (inspect.signature(f).parameters for f in (synthetic_maps, terrain_maps))
    for key in ("grid", "n_maps", "n_peaks", "width", "margin"):
        default = syn[key].default
        assert data[key] == (list(default) if isinstance(default, tuple) else default), key
    for key in ("window", "sun_azimuth", "sun_elevation", "n_entropy_samples"):
        default = ter[key].default
        assert data[key] == (list(default) if isinstance(default, tuple) else default), key


def _leaves(d, prefix=""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _leaves(v, key + ".")
        else:
            yield key, v


def _changed(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, int | float):
        return value + 1
    if isinstance(value, str):
        return value + "_x"
    if isinstance(value, list):
        return [*value, value[-1] if value else 1]
    return "something"  # None / Any


def _set(cfg, key, value):
    node = cfg
    *parents, leaf = key.split(".")
    for p in parents:
        node = node[p]
    node[leaf] = value


@pytest.mark.parametrize("preset", [None, "quick"])
def test_every_key_changes_the_job_hash_except_the_neutral_ones(preset):
    """A key nobody listed anywhere still changes the hash: the hash covers the whole config."""
    base = resolved([] if preset is None else [f"experiment={preset}"])
    digest = cfgmod.job_hash(base)
    keys = dict(_leaves(base))
    assert len(keys) > 50
    for key, value in keys.items():
        cfg = copy.deepcopy(base)  # the composed config, one key changed
        _set(cfg, key, _changed(value))
        if key in cfgmod.NEUTRAL_KEYS:
            assert cfgmod.job_hash(cfg) == digest, key
        else:
            assert cfgmod.job_hash(cfg) != digest, key
    # a key that does not exist yet is covered too
    cfg = resolved()
    cfg["solver"]["a_future_setting"] = 1
    assert cfgmod.job_hash(cfg) != cfgmod.job_hash(resolved())


def test_neutral_keys_are_few_and_exist():
    keys = dict(_leaves(resolved()))
    assert set(cfgmod.NEUTRAL_KEYS) <= set(keys)
    assert len(cfgmod.NEUTRAL_KEYS) <= 10


def test_cell_cache_key_ignores_method_and_budget_only():
    a = resolved(["method=uniform", "budget=[0.1]"])
    b = resolved(["method=heuristic", "budget=[0.5,0.6]"])
    assert cfgmod.config_hash(cfgmod.cell_key(a)) == cfgmod.config_hash(cfgmod.cell_key(b))
    c = resolved(["method=uniform", "problem.T=50"])
    assert cfgmod.config_hash(cfgmod.cell_key(a)) != cfgmod.config_hash(cfgmod.cell_key(c))


def test_job_dir_names_never_hold_a_path():
    name = job_dir_name(["dataset=files", "dataset.paths=[/data/a.npy,/data/b.npy]",
                         "method=uniform", "progress=false", "experiment=quick"])
    assert "/" not in name and "\\" not in name
    assert name.startswith("dataset.paths=#") and name.endswith(",dataset=files,method=uniform")
    assert name == job_dir_name(["method=uniform", "dataset.paths=[/data/a.npy,/data/b.npy]",
                                 "dataset=files"])  # deterministic, order-free
    other = job_dir_name(["dataset=files", "dataset.paths=[/data/c.npy]", "method=uniform"])
    assert other != name
    long = job_dir_name([f"k{i}=value_number_{i}" for i in range(30)])
    assert long.startswith("#") and len(long) < 20
    assert job_dir_name(["method=uniform", "scenario=single"]) == "method=uniform,scenario=single"
    assert job_dir_name(["name=x", "threads=2"]) == ""


def _cli(*args, env=None):
    env = {**{k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}, **(env or {})}
    return subprocess.run([sys.executable, "-m", "ergosense", *args], capture_output=True,
                          text=True, timeout=300, env=env)


BAD = [
    (["solver.dynamics=unicycle"], "solver.dynamics is now problem.dynamics"),
    (["solver.beta=0"], "solver.beta is now objective.beta"),
    (["solver.not_a_key=1"], "unknown config key 'solver.not_a_key'; expected one of"),
    (["solver.lr=fast"], "solver.lr: Value 'fast'"),
    (["method=mosse_nope"], "unknown method 'mosse_nope'; expected one of"),
    (["budget=1.5", "setups=1"], "budget must be a fraction in (0, 1], got 1.5"),
    (["problem.dynamics=car", "setups=1"], "unknown dynamics 'car'"),
    (["threads=0", "setups=1"], "threads must be an integer >= 1, got 0"),
    (["memory_limit_gb=-1", "setups=1"], "memory_limit_gb must be a positive number of GB"),
    (["method.polish_iterations=abc", "setups=1"],
     "method.polish_iterations (or null: iterations // 3) must be an integer >= 0, got 'abc'"),
    (["closed_loop.rounds=3", "setups=1"], "closed_loop.rounds=3 needs closed_loop.enabled=true"),
    (["closed_loop.enabled=true", "closed_loop.rounds=2", "closed_loop.noise=-0.1", "setups=1"],
     "closed_loop.noise must be a finite number >= 0, got -0.1"),
    (["dataset.paths=[a.npy]", "setups=1"],
     "dataset.paths ['a.npy'] is read by dataset 'files' only (add dataset=files)"),
    (["dataset.n_peaks=[2]", "setups=1"], "n_peaks must be a number or a range [lo, hi], got"),
    (["team_sizes=3"], "team_sizes: Invalid value assigned: int is not a ListConfig, list or "
                       "tuple; expected a list in brackets: team_sizes=[3]"),
]


# every BAD command line through the console entry point, one after another in one fresh
# process (a process per line would spend most of its time importing torch and Hydra)
BAD_CHILD = r"""
import io, json, os, sys
from hydra.core.global_hydra import GlobalHydra
from ergosense.cli.app import main
out = []
for args in json.loads(sys.argv[1]):
    os.environ.pop("HYDRA_FULL_ERROR", None)  # main() sets it for Hydra; a new command has none
    GlobalHydra.instance().clear()
    sys.argv, sys.stderr = ["ergosense", *args], io.StringIO()
    try:
        main()
        code = 0
    except SystemExit as e:
        code = e.code
    out.append({"code": code, "stderr": sys.stderr.getvalue()})
sys.stderr = sys.__stderr__
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def bad_command_lines(tmp_path_factory):
    runs = [[*args, "progress=false", f"hydra.run.dir={tmp_path_factory.mktemp('bad')}"]
            for args, _ in BAD]
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    proc = subprocess.run([sys.executable, "-c", BAD_CHILD, json.dumps(runs)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("case", range(len(BAD)), ids=[a[0] for a, _ in BAD])
def test_bad_command_line_prints_one_line(case, bad_command_lines):
    run, message = bad_command_lines[case], BAD[case][1]
    assert run["code"] == 2
    lines = [line for line in run["stderr"].splitlines() if line.strip()]
    assert len(lines) == 1, run["stderr"]
    assert lines[0].startswith("ergosense: error: ") and message in lines[0], lines[0]


def test_one_measurement_noise_for_every_sensor_is_a_number_on_the_command_line():
    cfg = resolved(["closed_loop.enabled=true", "closed_loop.noise=0.02"])
    assert es.MissionSettings(**cfg["closed_loop"]).noise == (0.02,)
    cfg = resolved(["closed_loop.enabled=true", "closed_loop.noise=[0.02,0.05,0.1]"])
    assert es.MissionSettings(**cfg["closed_loop"]).noise == (0.02, 0.05, 0.1)


@pytest.mark.slow
def test_a_plugin_that_cannot_be_imported_is_one_error_line(tmp_path):
    proc = _cli("progress=false", f"hydra.run.dir={tmp_path}",
                env={"ERGOSENSE_PLUGINS": "no_such_plugin_module"})
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ergosense: error: ")
    assert "plugin module 'no_such_plugin_module'" in lines[0]


@pytest.mark.slow
def test_full_error_keeps_the_traceback(tmp_path):
    proc = _cli("budget=1.5", "setups=1", "progress=false", f"hydra.run.dir={tmp_path}",
                env={"HYDRA_FULL_ERROR": "1"})
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr and "ValueError: budget must be a fraction" in proc.stderr


@pytest.mark.slow
def test_help_describes_the_app():
    proc = _cli("--help")
    assert proc.returncode == 0
    out = proc.stdout
    assert "One job is one cell" in out and "ergosense experiment=quick" in out
    for group in ("method:", "dataset:", "scenario:", "experiment:"):
        assert group in out
    assert "powered by Hydra" not in out
