"""The ``ergosense`` command: a Hydra app over ``conf/`` (see the README for sweeps)."""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from .experiment.job import run_job
from .experiment.schema import register

register()
CONFIG_PATH = str(Path(__file__).resolve().parent.parent / "conf")


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig) -> str:
    # process-wide settings belong to the app, not the library: one intra-op thread per job
    # (parallelism comes from the batch and from parallel jobs) and flush-denormal (softmax tails
    # otherwise slow every step several-fold)
    torch.set_num_threads(int(cfg.threads))
    torch.set_flush_denormal(True)
    output_dir = Path(HydraConfig.get().runtime.output_dir)
    cache = cfg.cache_dir if cfg.cache_dir is not None else output_dir.parent / "cache"
    plain = OmegaConf.to_container(cfg, resolve=True)
    return run_job(plain, output_dir, cache_dir=Path(cache))


if __name__ == "__main__":
    main()
