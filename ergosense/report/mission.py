"""Figures of one closed-loop mission, drawn from its ``plan.npz`` (SPEC 10): the belief, the
trajectory so far and the samples, round by round, and the same mission as an animated GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure

from .figures import SENSOR_COLOURS, save_figure


def _element(plan: dict, element: int):
    """``(setup index, real agents' positions (M, T, 2), their samples (M, T, N) as bool,
    round bounds, objective names, domain lengths)`` of ``element`` in a closed-loop plan."""
    s = int(plan["element_setup"][element])
    agents = plan["agent_mask"][s].astype(bool)
    return (s, plan["positions"][element][agents],
            plan["samples"][element][agents].astype(bool),
            [int(b) for b in plan["round_bounds"]], [str(n) for n in plan["objective_names"]],
            tuple(float(v) for v in plan["domain"]))


def _panel(ax, background, extent, positions, samples, i, upto, title):
    ax.imshow(background.T, origin="lower", extent=extent, cmap="viridis")
    for m in range(positions.shape[0]):
        ax.plot(positions[m, :upto, 0], positions[m, :upto, 1], color="white", lw=0.8)
        t = np.flatnonzero(samples[m, :upto, i])
        ax.scatter(positions[m, t, 0], positions[m, t, 1], s=9,
                   color=SENSOR_COLOURS[i % len(SENSOR_COLOURS)], edgecolors="black",
                   linewidths=0.3, zorder=3)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=7)


def plot_mission_rounds(plan: dict, element: int = 0, path=None):
    """Rows: the true maps, then the belief after each round; columns: the objectives. Each
    panel shows the trajectory executed so far and that sensor's samples."""
    s, pos, smp, bounds, names, (L1, L2) = _element(plan, element)
    extent = (0, L1, 0, L2)
    N, R = len(names), len(bounds) - 1
    fig = Figure(figsize=(2.4 * N, 2.3 * (R + 1)))
    axes = fig.subplots(R + 1, N, squeeze=False)
    for i in range(N):
        _panel(axes[0][i], plan["maps"][s, i], extent, pos, smp, i, pos.shape[1],
               f"true {names[i]}: whole mission")
        for r in range(R):
            end = bounds[r + 1]
            belief = plan["belief_mean"][r, element, i]
            rmse = float(np.sqrt(((belief - plan["maps"][s, i]) ** 2).mean())
                         / plan["prior_maps"][s, i].max())
            _panel(axes[r + 1][i], belief, extent, pos, smp, i, end,
                   f"belief after round {r + 1} (t < {end}), rmse {rmse:.3f}")
    fig.suptitle(f"closed-loop mission, setup {int(plan['setup_ids'][s])}, budget "
                 f"{float(plan['element_budget'][element]):.0%}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def animate_mission(plan: dict, element: int = 0, path=None, *, step: int = 2, fps: int = 8):
    """The mission step by step: per objective the belief of the current round, the
    trajectory so far and that sensor's samples; written as a GIF to ``path``."""
    s, pos, smp, bounds, names, (L1, L2) = _element(plan, element)
    N, T = len(names), pos.shape[1]
    fig = Figure(figsize=(2.6 * N, 2.8))
    axes = fig.subplots(1, N, squeeze=False)[0]
    frames = list(range(1, T + 1, step)) + ([T] if (T - 1) % step else [])

    def draw(t):
        r = max(0, int(np.searchsorted(bounds, t, side="right")) - 2)  # the round planning now
        for i, ax in enumerate(axes):
            ax.clear()
            background = plan["prior_maps"][s, i] if r == 0 else plan["belief_mean"][r - 1,
                                                                                      element, i]
            _panel(ax, background, (0, L1, 0, L2), pos, smp, i, t,
                   f"{names[i]}, t = {t - 1}, round {r + 1}")
        return []

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        anim.save(str(path), writer=PillowWriter(fps=fps))
    return anim
