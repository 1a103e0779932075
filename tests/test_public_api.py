"""The public API: the subpackages are importable by name, ``__all__`` resolves."""

from __future__ import annotations

import importlib
import types

import ergosense


def test_import_ergosense_combine_gives_the_package():
    import ergosense.combine as combine_package

    assert isinstance(combine_package, types.ModuleType)
    assert combine_package is importlib.import_module("ergosense.combine")
    assert ergosense.combine is combine_package
    assert callable(combine_package.combine) and callable(combine_package.mo_es)


def test_all_names_resolve_and_include_the_mission_and_belief():
    names = ergosense.__all__
    assert len(names) == len(set(names))
    missing = [n for n in names if not hasattr(ergosense, n)]
    assert not missing, missing
    assert {"run_mission", "MissionSettings", "Mission", "MapBelief", "mission", "belief"} <= set(
        names)
    assert isinstance(ergosense.mission, types.ModuleType)
    assert isinstance(ergosense.belief, types.ModuleType)
    assert ergosense.run_mission is ergosense.mission.run_mission
