"""Shared preamble of the report scripts: the design's names and the per-setup means.

Not part of the package; imported by the scripts in this folder when they are run as
``python experiments/<name>.py`` (the script's folder is then on ``sys.path``).
"""

from __future__ import annotations

import pandas as pd

#: The paper's scenarios and datasets (SPEC 8), in report order.
SCENARIOS = ("single", "homogeneous", "heterogeneous")
DATASETS = ("synthetic", "terrain")
#: The paper's two baselines, and the two geometric ones a reviewer asks for.
BASELINES = ("uniform", "heuristic")
EXTRA_BASELINES = ("lawnmower", "random")
#: The paper's MO-SS-E: joint optimisation, projection by lambda value.
PAPER_MOSSE = "mosse_free"
#: What identifies one setup's result in a collected table (before any study factor).
SETUP_KEY = ("dataset", "scenario", "method", "budget", "setup")


def setup_means(df: pd.DataFrame, *factors: str, columns=("metric",)) -> pd.DataFrame:
    """Mean over objectives of ``columns`` per setup result (:data:`SETUP_KEY`, then
    ``factors``)."""
    return df.groupby([*SETUP_KEY, *factors], as_index=False)[list(columns)].mean()


def compose(overrides) -> dict:
    """The resolved job config of the packaged Hydra app for ``overrides`` (a list of
    ``key=value`` strings), as a dict: what ``ergosense <overrides>`` would run."""
    from pathlib import Path

    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    import ergosense.conf
    from ergosense.experiment import schema

    schema.register()
    conf = str(Path(ergosense.conf.__file__).resolve().parent)
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        return OmegaConf.to_container(hydra_compose("config", overrides=list(overrides)),
                                      resolve=True)
