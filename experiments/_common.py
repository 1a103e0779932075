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
