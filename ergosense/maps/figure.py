"""Figure of one setup's objective maps side by side (paper Fig. 4 style).

Uses ``matplotlib.figure.Figure`` directly (no pyplot, no backend switch), so it is safe in
headless runs and does not change the user's backend. matplotlib is imported on the first
figure (~0.5 s of every process start otherwise: ``ergosense.maps``, which the app imports,
imports this module).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ergosense.core.validation import check_maps

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_maps"]


def plot_maps(
    maps,
    names=None,
    domain=(1.0, 1.0),
    path=None,
    title: str | None = None,
    *,
    cmap: str = "viridis",
    dpi: int = 120,
) -> Figure:
    """Plot ``N`` maps side by side, each with its colorbar.

    Each map is drawn as ``imshow(map.T, origin="lower", extent=(0, L1, 0, L2))``, so ``x1`` runs
    to the right (east) and ``x2`` up (north), matching the ij grid convention (SPEC 1).

    Args:
        maps: ``(N, G1, G2)`` (or one ``(G1, G2)`` map).
        names: ``N`` panel titles (default ``map 0 .. map N-1``).
        domain: ``(L1, L2)``.
        path: if given, the figure is saved there (parent folders are created).
        title: figure title.
        cmap: colormap name.
        dpi: resolution of the saved file.

    Returns:
        The ``matplotlib.figure.Figure``.
    """
    arr = np.asarray(maps, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    arr = check_maps(arr, name="maps", ndim=3)
    N = arr.shape[0]
    names = [f"map {n}" for n in range(N)] if names is None else [str(n) for n in names]
    if len(names) != N:
        raise ValueError(f"names has {len(names)} entries for {N} maps")
    L1, L2 = (float(v) for v in domain)
    panel_w = 3.6 * min(max(L1 / L2, 0.5), 2.0)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(panel_w * N + 0.6, 3.4 + (0.3 if title else 0.0)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, N))
    for ax, m, name in zip(axes, arr, names, strict=True):
        im = ax.imshow(m.T, origin="lower", extent=(0, L1, 0, L2), cmap=cmap, aspect="equal")
        ax.set_title(name)
        ax.set_xlabel("$x_1$ (east)")
        ax.set_ylabel("$x_2$ (north)")
        fig.colorbar(im, ax=ax, shrink=0.85)
    if title:
        fig.suptitle(title)
    if path is not None:
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    return fig
