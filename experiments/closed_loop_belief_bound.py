"""How close to the truth could any Gaussian-process belief get from a sweep's mission samples?

An oracle bound for the belief target of the closed loop (final belief RMSE <= 0.6 x the prior's
at 50 % budget): per mission element (setup x budget) and sensor, the executed sample sites of the
closed loop (``plan.npz`` of each job of a ``experiment=closed_loop`` sweep folder), the true map's
values there (plus seeded measurement noise of ``--noise`` x the prior map's maximum, default
none: an optimistic bound), and three residual models a GP belief could use, each with its length
scale and noise ratio chosen AGAINST THE TRUTH (which no belief can do):

- ``samples``: a GP on the values alone (constant mean: the samples' mean);
- ``scaled prior``: a GP on ``y - (a + b prior(x))``, ``a, b`` least squares on the samples;
- ``log ratio``: a GP on ``log(y + c) - (a + b log(prior(x) + c))``, ``c = 0.05 x`` the prior
  map's maximum (the belief's default log offset), mapped back by ``exp(.) - c``;

squared-exponential kernels of length scale ``LENGTH_SCALES`` (fractions of the domain side),
noise-to-signal ratios ``NOISE_RATIOS``; the posterior mean on the map grid. Reported per
(dataset, scenario, prior noise, method): the group's mean RMSE over its elements and sensors
divided by the prior's mean RMSE (the target's own ratio), for the sweep's final belief and each
model at its oracle choice, and ``best``: the best of the three per element and sensor.

    python experiments/closed_loop_belief_bound.py multirun/closed_loop_prior_shift
        [--budget 0.5] [--noise 0.05] [--only dataset=terrain] [--out table.md]
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ergosense.core.basis import Domain
from ergosense.experiment.io import read_npz
from ergosense.mission.measurement import map_values

LENGTH_SCALES = (0.02, 0.04, 0.06, 0.08, 0.12, 0.16, 0.24, 0.32)
NOISE_RATIOS = (1e-4, 1e-3, 1e-2, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0)
LOG_OFFSET = 0.05
MODELS = ("samples", "scaled prior", "log ratio")


def rmse(estimate: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(((estimate - truth) ** 2).mean()))


def oracle_gp(xs, r, grid, mean_grid, truth, back=lambda z: z) -> float:
    """The smallest grid RMSE against ``truth`` ``(G,)`` of the GP posterior mean
    ``back(mean_grid + k(grid, xs) (K + nr I)^-1 r)`` over the length scales and noise ratios;
    ``xs`` ``(n, 2)`` sample sites, ``r`` ``(n,)`` residuals, ``grid`` ``(G, 2)``."""
    d_ss = ((xs[:, None] - xs[None]) ** 2).sum(-1)
    d_gs = ((grid[:, None] - xs[None]) ** 2).sum(-1)
    best = np.inf
    for length in LENGTH_SCALES:
        k_ss, k_gs = np.exp(-d_ss / (2 * length ** 2)), np.exp(-d_gs / (2 * length ** 2))
        for ratio in NOISE_RATIOS:
            alpha = np.linalg.solve(k_ss + ratio * np.eye(len(xs)), r)
            best = min(best, rmse(back(mean_grid + k_gs @ alpha), truth))
    return best


def element_bounds(xs, y, prior_at, prior, truth, grid) -> dict:
    """The three models' oracle RMSEs for one map: samples ``y`` at ``xs``, the prior's values
    there ``prior_at``, the prior and the truth on the grid ``(G,)``."""
    ones = np.ones_like(y)
    a = np.linalg.lstsq(np.stack([ones, prior_at], 1), y, rcond=None)[0]
    c = LOG_OFFSET * prior.max()
    ly, lp = np.log(np.maximum(y + c, 0.5 * c)), np.log(prior_at + c)
    b = np.linalg.lstsq(np.stack([ones, lp], 1), ly, rcond=None)[0]
    return {
        "samples": oracle_gp(xs, y - y.mean(), grid, np.full_like(truth, y.mean()), truth),
        "scaled prior": oracle_gp(xs, y - a[0] - a[1] * prior_at, grid, a[0] + a[1] * prior,
                                  truth),
        "log ratio": oracle_gp(xs, ly - b[0] - b[1] * lp, grid,
                               b[0] + b[1] * np.log(prior + c), truth,
                               back=lambda z: np.exp(z) - c),
    }


def job_rows(folder: Path, budget: float, noise: float, rng) -> list[dict]:
    """One row per (element at ``budget``, sensor with at least 3 samples) of one job."""
    a = read_npz(Path(folder) / "plan.npz")
    cfg = json.loads((Path(folder) / "job.json").read_text())["config"]
    truth_maps, prior_maps, lengths = a["maps"], a["prior_maps"], tuple(a["domain"])
    x1, x2 = Domain(*lengths).cell_centres(truth_maps.shape[-2:])
    grid = np.stack(np.meshgrid(x1, x2, indexing="ij"), -1).reshape(-1, 2)
    rows = []
    for e in np.flatnonzero(np.isclose(a["element_budget"], budget)):
        s = a["element_setup"][e]
        for i in range(truth_maps.shape[1]):
            xs = a["positions"][e][a["samples"][e][..., i]]
            if len(xs) < 3:
                continue
            sites = torch.as_tensor(xs, dtype=torch.float32)[None]
            y, prior_at = (map_values(torch.as_tensor(m[s, i])[None], sites, lengths)[0]
                           .numpy().astype(np.float64) for m in (truth_maps, prior_maps))
            truth = truth_maps[s, i].reshape(-1).astype(np.float64)
            prior = prior_maps[s, i].reshape(-1).astype(np.float64)
            if noise:
                y = y + noise * prior.max() * rng.standard_normal(len(y))
            bounds = element_bounds(xs.astype(np.float64), y, prior_at, prior, truth, grid)
            belief = a["belief_mean"][-1, e, i].reshape(-1).astype(np.float64)
            rows.append({"dataset": cfg["dataset"]["name"], "scenario": cfg["scenario"]["name"],
                         "prior noise": cfg["prior"]["noise"], "method": cfg["method"]["name"],
                         "samples_per_map": len(xs), "prior": rmse(prior, truth),
                         "belief": rmse(belief, truth),
                         **bounds, "best": min(bounds.values())})
    return rows


def bound_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (dataset, scenario, prior noise, method): each estimate's mean RMSE / the prior's mean
    RMSE."""
    g = rows.groupby(["dataset", "scenario", "prior noise", "method"])
    means = g[["prior", "belief", *MODELS, "best"]].mean()
    out = means[["belief", *MODELS, "best"]].div(means["prior"], axis=0)
    out.insert(0, "samples per map (median)", g["samples_per_map"].median())
    return out


def markdown(table: pd.DataFrame) -> str:
    head = [*table.index.names, *table.columns]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for key, row in table.iterrows():
        values = [f"{row.iloc[0]:.0f}", *(f"{v:.3f}" for v in row.iloc[1:])]
        lines.append("| " + " | ".join([*map(str, key), *values]) + " |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", help="an experiment=closed_loop sweep folder")
    parser.add_argument("--budget", type=float, default=0.5)
    parser.add_argument("--noise", type=float, default=0.0,
                        help="measurement noise, a fraction of the prior map's maximum")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", default="",
                        help="the job folders whose name holds this (e.g. dataset=terrain)")
    parser.add_argument("--out")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = [r for plan in sorted(glob.glob(f"{args.sweep}/*/plan.npz"))
            if args.only in Path(plan).parent.name
            for r in job_rows(Path(plan).parent, args.budget, args.noise, rng)]
    if not rows:
        raise SystemExit(f"no job folder with a plan.npz under {args.sweep!r}")
    table = markdown(bound_table(pd.DataFrame(rows)))
    text = (f"Mean RMSE / the prior's mean RMSE at budget {args.budget}, measurement noise "
            f"{args.noise} (oracle hyperparameters; the target is <= 0.6)\n\n{table}\n")
    if args.out:
        Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
