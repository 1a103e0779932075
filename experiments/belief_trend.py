"""Why the belief holds a trend in the prior, measured (README, "The trend").

Under a prior ``phi exp(a z)`` (``prior.model=multiplicative``) on 8 single-agent setups of the
closed-loop configuration (``experiment=closed_loop``):

1. the slope of the true log map regressed on the log prior over the grid (``log(m + c)``,
   ``c`` 5 % of the prior's maximum), median over setups and maps;
2. the offline plan of ``mosse_systematic_polish`` on the prior flattened by that slope, against
   the plan on the prior itself and on the truth (mean metric against the truth);
3. the final belief RMSE / prior RMSE of the log-ratio GP without and with the trend and of the
   additive GP with it, given 6 / 15 / 40 / 120 noisy samples per map drawn where the prior
   puts mass (6 setups; the same samples for every model).

    python experiments/belief_trend.py [--setups 8]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from _common import compose

from ergosense.core.evaluate import evaluate
from ergosense.experiment.config import budgets_of, solver_settings
from ergosense.experiment.runner import build_problem, combination
from ergosense.experiment.setups import make_setups, planning_prior
from ergosense.methods import solve
from ergosense.mission import MapBelief, MissionSettings
from ergosense.mission.measurement import Observations, map_values

METHOD = "mosse_systematic_polish"


def cell(dataset: str, noise: float, setups: int):
    cfg = compose(["experiment=closed_loop", f"dataset={dataset}", "scenario=single",
                   f"prior.noise={noise}", f"setups={setups}", f"method={METHOD}",
                   "budget=[0.25,0.5]"])
    s = make_setups(cfg["dataset"], cfg["scenario"], setups=setups, seed=cfg["seed"],
                    domain=cfg["problem"]["domain"])
    return cfg, s, planning_prior(s, cfg["prior"], cfg["seed"])


def slopes(truth: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """``(S, N)`` least-squares slope of ``log(truth + c)`` on ``log(prior + c)`` per map."""
    c = 0.05 * prior.max(axis=(-2, -1), keepdims=True)
    lt, lp = np.log(truth + c), np.log(prior + c)
    dt = lt - lt.mean(axis=(-2, -1), keepdims=True)
    dp = lp - lp.mean(axis=(-2, -1), keepdims=True)
    return (dt * dp).sum(axis=(-2, -1)) / (dp * dp).sum(axis=(-2, -1))


def offline_plans(cfg, s, prior, slope) -> dict:
    """Mean metric per budget of the offline plan on the prior, the flattened prior, the truth."""
    settings = solver_settings(cfg)
    base = build_problem(s, cfg, prior)
    weights, _ = combination(base, cfg, settings, None, ())
    base = base.with_combined(weights)
    budgets = budgets_of(cfg)
    S = len(s.ids)
    es_, eb = np.repeat(np.arange(S), len(budgets)), np.tile(budgets, S)
    problem = base.select(es_).with_budget(eb)
    scored = problem.with_maps(s.maps[es_])
    c = 0.05 * prior.max(axis=(-2, -1), keepdims=True)
    lp = np.log(prior + c)
    flat = np.exp(lp.mean(axis=(-2, -1), keepdims=True)
                  + slope[..., None, None] * (lp - lp.mean(axis=(-2, -1), keepdims=True))) - c
    flat = np.maximum(flat, 1e-3 * flat.max(axis=(-2, -1), keepdims=True))
    out = {}
    for name, maps in (("prior", prior), ("flattened prior", flat), ("truth", s.maps)):
        plan = solve(problem.with_maps(maps[es_]), METHOD, settings)
        metric = np.asarray(evaluate(scored, plan.positions, plan.samples).metric).mean(-1)
        out[name] = metric.reshape(S, len(budgets)).mean(0)
    return out


def belief_ratios(truth: np.ndarray, prior: np.ndarray, count: int, seed: int = 0) -> list:
    """Final RMSE / prior RMSE of (log, no trend), (log, trend), (additive, trend)."""
    E, N, G, _ = truth.shape
    g = np.random.default_rng(seed)
    pf = prior.reshape(E * N, -1)
    idx = np.stack([g.choice(G * G, count, p=row / row.sum()) for row in pf])
    x = torch.as_tensor(np.stack([idx // G + g.uniform(size=idx.shape),
                                  idx % G + g.uniform(size=idx.shape)], -1) / G)
    t = torch.as_tensor(truth, dtype=torch.float64)
    flat_t = t.reshape(E * N, G, G)
    y = map_values(flat_t, x, (1.0, 1.0)) + 0.05 * flat_t.amax(dim=(-2, -1))[:, None] * \
        torch.as_tensor(g.standard_normal((E * N, count)))
    obs = Observations(x, y, torch.ones(E * N, count, dtype=torch.bool))
    p = torch.as_tensor(prior, dtype=torch.float64)
    scale = p.amax(dim=(-2, -1))
    prior_rmse = float(((p - t).square().mean(dim=(-2, -1)).sqrt() / scale).mean())
    out = []
    for residual, trend in (("log", False), ("log", True), ("additive", True)):
        b = MapBelief(p, scale, [0.05], MissionSettings(
            enabled=True, residual=residual, trend=trend, trend_select="evidence",
            trend_shared=0.0), (1.0, 1.0))  # per map, as the README's table
        mean, sd = b.posterior(obs)
        out.append(float(b.errors(mean, sd, t)[0].mean()) / prior_rmse)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--setups", type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    print("| maps, a | slope (median) | plan on the prior | on the flattened prior | "
          "on the truth |  (budgets 25 / 50 %)")
    print("|---|---|---|---|---|")
    for dataset in ("synthetic", "terrain"):
        for noise in (0.5, 1.0):
            cfg, s, prior = cell(dataset, noise, args.setups)
            slope = slopes(s.maps, prior)
            plans = offline_plans(cfg, s, prior, slope)
            print(f"| {dataset}, {noise} | {np.median(slope):.2f} | " + " | ".join(
                " / ".join(f"{v:.4f}" for v in plans[k]) for k in plans) + " |", flush=True)
    print("\n| maps, a | 6 samples per map | 15 | 40 | 120 |  (log / log + trend / additive + "
          "trend)")
    print("|---|---|---|---|---|")
    for dataset in ("synthetic", "terrain"):
        for noise in (0.5, 1.0):
            _, s, prior = cell(dataset, noise, 6)
            cols = [" / ".join(f"{v:.2f}" for v in belief_ratios(s.maps, prior, n))
                    for n in (6, 15, 40, 120)]
            print(f"| {dataset}, {noise} | " + " | ".join(cols) + " |", flush=True)


if __name__ == "__main__":
    main()
