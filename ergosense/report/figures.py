"""Figures drawn from result files (``plan.npz``, ``moes.npz``, result tables), never from memory.

All functions build a ``matplotlib.figure.Figure`` (no pyplot state, safe in any backend) and save
it when given a path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..experiment.setups import SCENARIOS

SENSOR_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def save_figure(fig: Figure, path) -> Figure:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def plot_plan(plan: dict, element: int, *, ax=None, title: str | None = None):
    """Trajectories of one element on its scalarised map, sensing locations coloured by sensor.

    Args:
        plan: arrays of a ``plan.npz`` (see :mod:`ergosense.experiment.job`).
        element: index into the plan's elements (``element_setup``/``element_budget``).
    """
    fig = None
    if ax is None:
        fig = Figure(figsize=(4.2, 4.2))
        ax = fig.add_subplot()
    s = int(plan["element_setup"][element])
    maps = plan["maps"][s].astype(np.float64)
    maps = maps / maps.sum(axis=(-2, -1), keepdims=True)
    w = plan["combine_weights"][s]
    scalarised = np.tensordot(w, maps, axes=1)
    L1, L2 = plan["domain"]
    ax.imshow(scalarised.T, origin="lower", extent=(0, L1, 0, L2), cmap="Greys", alpha=0.8)
    pos = plan["positions"][element]
    samples = plan["samples"][element]
    agents = np.flatnonzero(plan["agent_mask"][s])
    names = [str(n) for n in plan["objective_names"]]
    for m in agents:
        ax.plot(pos[m, :, 0], pos[m, :, 1], color="0.3", lw=0.9)
        ax.plot(pos[m, 0, 0], pos[m, 0, 1], "k^", ms=5)
        for i in range(samples.shape[-1]):
            t = np.flatnonzero(samples[m, :, i])
            ax.scatter(pos[m, t, 0], pos[m, t, 1], s=14, color=SENSOR_COLOURS[i % 6],
                       label=names[i] if m == agents[0] else None, zorder=3, edgecolors="none")
    ax.set_xlim(0, L1)
    ax.set_ylim(0, L2)
    ax.set_aspect("equal")
    ax.set_title(title or f"setup {int(plan['setup_ids'][s])}, "
                 f"budget {plan['element_budget'][element]:.0%}", fontsize=9)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.7)
    return fig or ax.figure


def plot_plans(plans: dict[str, dict], budget: float, setup_index: int = 0, path=None):
    """One panel per labelled plan (e.g. single / homogeneous / heterogeneous) at one budget."""
    fig = Figure(figsize=(4.2 * len(plans), 4.4))
    for k, (label, plan) in enumerate(plans.items()):
        ax = fig.add_subplot(1, len(plans), k + 1)
        hits = np.flatnonzero((plan["element_setup"] == setup_index)
                              & np.isclose(plan["element_budget"], budget))
        if hits.size == 0:
            raise ValueError(f"plan {label!r} has no element for setup {setup_index} at {budget}")
        plot_plan(plan, int(hits[0]), ax=ax, title=f"{label} (budget {budget:.0%})")
    return save_figure(fig, path)


def _ordered(values, order) -> list:
    """``values`` in ``order`` first, then the rest sorted."""
    values = list(dict.fromkeys(values))
    return [v for v in order if v in values] + sorted(v for v in values if v not in order)


def plot_metric_vs_budget(df: pd.DataFrame, path=None):
    """Mean metric over objectives and setups against budget, per method: a grid of panels,
    scenarios as rows and datasets as columns (one legend for all)."""
    per_setup = df.groupby(["dataset", "scenario", "method", "budget", "setup"])["metric"].mean()
    mean = per_setup.groupby(["dataset", "scenario", "method", "budget"]).mean().reset_index()
    scenarios = _ordered(mean["scenario"], SCENARIOS)
    datasets = _ordered(mean["dataset"], ())
    methods = _ordered(df["method"], ())
    # ten colours, then the same colours dashed, dotted, ... (study factors give many lines)
    styles = {m: (f"C{k % 10}", ("-", "--", ":", "-.")[k // 10 % 4]) for k, m in enumerate(methods)}
    legend_inches = max(1.7, 0.065 * max(len(str(m)) for m in methods))
    fig = Figure(figsize=(3.8 * len(datasets) + legend_inches + 0.1, 2.9 * len(scenarios)))
    axes = fig.subplots(len(scenarios), len(datasets), squeeze=False, sharex=True)
    for r, scenario in enumerate(scenarios):
        for c, dataset in enumerate(datasets):
            ax = axes[r][c]
            sub = mean[(mean["dataset"] == dataset) & (mean["scenario"] == scenario)]
            for method, g in sub.groupby("method"):
                colour, line = styles[method]
                ax.plot(g["budget"] * 100, g["metric"], marker="o", ms=3, label=method,
                        color=colour, linestyle=line)
            ax.set_title(f"{scenario} / {dataset}", fontsize=9)
            ax.set_yscale("log")
            if r == len(scenarios) - 1:
                ax.set_xlabel("sensing budget (%)")
            if c == 0:
                ax.set_ylabel("mean ergodic metric")
    handles = [Line2D([], [], color=styles[m][0], linestyle=styles[m][1], marker="o", ms=3,
                      label=m) for m in methods]
    fig.legend(handles=handles, loc="center right", fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, 1 - legend_inches / fig.get_figwidth(), 1))
    return save_figure(fig, path)


def plot_pareto(moes: dict, setup_index: int = 0, names=None, path=None):
    """Objective pairs of the MO-ES candidates, Pareto front highlighted, TOPSIS choice marked."""
    costs = moes["costs"][setup_index]
    front = moes["pareto"][setup_index]
    chosen = int(moes["chosen_index"][setup_index])
    N = costs.shape[1]
    names = names or [f"objective {i + 1}" for i in range(N)]
    pairs = [(a, b) for a in range(N) for b in range(a + 1, N)]
    fig = Figure(figsize=(3.4 * len(pairs), 3.2))
    for k, (a, b) in enumerate(pairs):
        ax = fig.add_subplot(1, len(pairs), k + 1)
        ax.scatter(costs[~front, a], costs[~front, b], s=14, color="0.7", label="dominated")
        ax.scatter(costs[front, a], costs[front, b], s=18, color="tab:blue", label="Pareto set")
        ax.scatter(costs[chosen, a], costs[chosen, b], s=90, marker="*", color="tab:red",
                   label="TOPSIS choice", zorder=3)
        ax.set_xlabel(f"Phi, {names[a]}")
        ax.set_ylabel(f"Phi, {names[b]}")
    fig.axes[0].legend(fontsize=7)
    w = moes["chosen"][setup_index]
    fig.suptitle(f"MO-ES candidates, setup {setup_index}: w* = "
                 + ", ".join(f"{x:.2f}" for x in w), fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
