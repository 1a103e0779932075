"""Composing the packaged Hydra configs in tests (``ergosense/conf`` plus the typed schema)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import ergosense.conf
from ergosense.experiment import schema

CONF = Path(ergosense.conf.__file__).resolve().parent
schema.register()


def compose_cfg(overrides=(), hydra_keys: bool = False):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra_keys)


def resolved(overrides=()) -> dict:
    return OmegaConf.to_container(compose_cfg(overrides), resolve=True)
