"""The ``ergosense`` command: a Hydra app over the packaged configs (``ergosense/conf``).

``ergosense --help`` describes the groups, presets and examples. A bad value on the command
line prints one line, ``ergosense: error: ...``, and exits with status 2 (:mod:`.errors`);
``HYDRA_FULL_ERROR=1`` gives the full traceback instead. ``ergosense warmup [overrides]``
builds the compiled packages of that run beforehand (:mod:`.warmup`).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ..core.validation import check_positive_int
from ..experiment.job import run_job
from ..experiment.schema import register
from .errors import describe
from .plugins import load_plugins
from .progress import TqdmProgress
from .warmup import warmup_argv

try:
    load_plugins()
    _PLUGIN_ERROR = None
except ImportError as err:  # reported as the one error line by main()
    _PLUGIN_ERROR = err
register()


@hydra.main(version_base="1.3", config_path="pkg://ergosense.conf", config_name="config")
def app(cfg: DictConfig) -> str:
    """Run one job (one cell) of the composed config."""
    # the plugins again, in the process that runs the job: a parallel launcher's worker (joblib
    # locally, submitit on SLURM) runs this function without importing this module's top level,
    # so a plugin's methods, samplers and dynamics would be unknown there (imports are cached:
    # in the launching process this costs nothing)
    load_plugins()
    # process-wide settings belong to the app, not the library: one intra-op thread per job
    # (parallelism comes from the batch and from parallel jobs) and flush-denormal (softmax tails
    # otherwise slow every step several-fold)
    torch.set_num_threads(check_positive_int(cfg.threads, name="threads"))
    torch.set_flush_denormal(True)
    hc = HydraConfig.get()
    output_dir = Path(hc.runtime.output_dir)
    cache = cfg.cache_dir if cfg.cache_dir is not None else output_dir.parent / "cache"
    plain = OmegaConf.to_container(cfg, resolve=True)
    callbacks = [TqdmProgress()] if cfg.progress else []
    return run_job(plain, output_dir, cache_dir=Path(cache), callbacks=callbacks,
                   overrides=list(hc.overrides.task))


class _JobErrorLine:
    """stderr, minus Hydra's "Error executing job with overrides: [...]" line (kept in
    ``job``, so the one error line can name the failing job of a sweep)."""

    PREFIX = "Error executing job with overrides: "

    def __init__(self, stream):
        self.stream, self.job = stream, None

    def write(self, text):
        if text.startswith(self.PREFIX):
            self.job = text[len(self.PREFIX):].strip()
            return len(text)
        return self.stream.write(text)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def main() -> None:
    """Console entry point: :func:`app` with one-line errors (module docstring);
    ``ergosense warmup [overrides]`` builds the run's compiled packages (:mod:`.warmup`)."""
    if sys.argv[1:2] == ["warmup"]:
        with tempfile.TemporaryDirectory(prefix="ergosense-warmup-") as folder:
            sys.argv = [sys.argv[0], *warmup_argv(sys.argv[2:], Path(folder))]
            _main()
        return
    _main()


def _main() -> None:
    full = os.environ.get("HYDRA_FULL_ERROR") == "1"
    os.environ["HYDRA_FULL_ERROR"] = "1"  # let Hydra raise, so the error reaches us here
    stderr = sys.stderr
    sys.stderr = filtered = stderr if full else _JobErrorLine(stderr)
    try:
        if _PLUGIN_ERROR is not None:
            raise _PLUGIN_ERROR
        app()
    except (SystemExit, KeyboardInterrupt):
        raise
    except Exception as err:  # noqa: BLE001 - every error becomes one line
        if full:
            raise
        job = f" (job overrides: {filtered.job})" if filtered.job else ""
        print(f"ergosense: error: {describe(err, sys.argv[1:])}{job}", file=stderr)
        sys.exit(2)
    finally:
        sys.stderr = stderr
        if not full:
            os.environ.pop("HYDRA_FULL_ERROR", None)


if __name__ == "__main__":
    main()
