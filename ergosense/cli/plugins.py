"""Plugins: modules that register methods, samplers, paths or dynamics before the app composes.

Named in the ``ERGOSENSE_PLUGINS`` environment variable (comma-separated module names, e.g.
``ERGOSENSE_PLUGINS=my_lab.methods``) or declared by an installed package in the
``ergosense.plugins`` entry-point group (``[project.entry-points."ergosense.plugins"]``).
"""

from __future__ import annotations

import importlib
import os
from importlib.metadata import entry_points

ENV = "ERGOSENSE_PLUGINS"
GROUP = "ergosense.plugins"


def load_plugins() -> list[str]:
    """Import every plugin module; returns their names. An unimportable one raises
    ``ImportError`` naming it."""
    loaded = []
    for name in [m.strip() for m in os.environ.get(ENV, "").split(",") if m.strip()]:
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise ImportError(f"plugin module {name!r} (from {ENV}) could not be imported: "
                              f"{err}") from err
        loaded.append(name)
    for ep in entry_points(group=GROUP):
        ep.load()
        loaded.append(ep.value)
    return loaded
