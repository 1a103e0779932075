"""Can a smooth warp of the prior, fitted to a few samples, register a shifted prior?

Under ``prior.model=shift`` the prior is the truth with its features displaced by a smooth warp
(``ergosense.maps.perturb``: Gaussian-smoothed fields of ``prior.length`` cells, scaled to at
most ``prior.shift`` cells). A belief that models this error would estimate an inverse warp
``e(x)`` with ``truth(x) ~ prior(x + e(x))``. This script measures how well such a registration
can do at best on the ``prior_shift`` study's setups (12 setups, ``prior.shift=4``), before any
engine change: per setup, ``--samples`` sites drawn uniformly over the grid (the same sites for
the setup's maps, which share one warp), the true maps read there with 5 % noise (of each map's
maximum), and ``e`` in a cosine basis of ``--modes`` x ``--modes`` terms per component fitted by
least squares (Adam, 300 steps, 6 starts: zero and five random constant shifts; a small ridge),
the prior read by bilinear interpolation. Reported: the warped prior's RMSE over the grid
against the truth, divided by the prior's own RMSE (the belief target of the closed loop asks
for <= 0.6 at 50 % budget; a mission's 50 % budget gives 17-92 samples per map).

    python experiments/prior_shift_registration.py --dataset terrain --samples 50 --modes 4
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _config import resolved  # noqa: E402

from ergosense.experiment.setups import make_setups, planning_prior  # noqa: E402


def read(maps: torch.Tensor, ij: torch.Tensor) -> torch.Tensor:
    """Bilinear values ``(N, P)`` of ``maps`` ``(N, G1, G2)`` at ``ij`` ``(P, 2)`` (cell
    coordinates along axes 0 and 1; border cells extended)."""
    G1, G2 = maps.shape[-2:]
    grid = torch.stack([ij[:, 1] / (G2 - 1) * 2 - 1, ij[:, 0] / (G1 - 1) * 2 - 1], -1)
    out = torch.nn.functional.grid_sample(maps[None], grid[None, None], mode="bilinear",
                                          padding_mode="border", align_corners=True)
    return out[0, :, 0]


def cosines(ij: torch.Tensor, modes: int, grid) -> torch.Tensor:
    """``(P, modes^2)``: ``cos(a pi i / (G1 - 1)) cos(b pi j / (G2 - 1))``, ``a, b < modes``."""
    a = torch.arange(modes, dtype=torch.float64)
    ci = torch.cos(np.pi * a[None] * ij[:, :1] / (grid[0] - 1))
    cj = torch.cos(np.pi * a[None] * ij[:, 1:] / (grid[1] - 1))
    return (ci[:, :, None] * cj[:, None, :]).reshape(len(ij), -1)


def register(prior, truth, samples: int, modes: int, seed: int) -> float:
    """The warped prior's RMSE / the prior's, one setup (maps ``(N, G1, G2)``, float64)."""
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    N, G1, G2 = truth.shape
    scale = prior.amax(dim=(1, 2), keepdim=True)
    truth, prior = truth / scale, prior / scale
    ij = torch.tensor(rng.uniform(0, [G1 - 1, G2 - 1], size=(samples, 2)))
    y = read(truth, ij) + 0.05 * torch.randn(N, samples, dtype=torch.float64, generator=gen)
    basis = cosines(ij, modes, (G1, G2))
    best = None
    for start in range(6):
        c = torch.zeros(2, modes * modes, dtype=torch.float64)
        if start:
            c[:, 0] = torch.tensor(rng.uniform(-4, 4, 2))
        c.requires_grad_()
        opt = torch.optim.Adam([c], lr=0.2)
        for _ in range(300):
            opt.zero_grad()
            loss = ((read(prior, ij + basis @ c.T) - y) ** 2).sum() + 0.01 * (c ** 2).sum()
            loss.backward()
            opt.step()
        if best is None or loss.item() < best[0]:
            best = (loss.item(), c.detach().clone())
    ii, jj = torch.meshgrid(torch.arange(G1, dtype=torch.float64),
                            torch.arange(G2, dtype=torch.float64), indexing="ij")
    cells = torch.stack([ii.reshape(-1), jj.reshape(-1)], -1)
    warped = read(prior, cells + cosines(cells, modes, (G1, G2)) @ best[1].T).reshape(N, G1, G2)
    return float(((warped - truth) ** 2).mean().sqrt() / ((prior - truth) ** 2).mean().sqrt())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="terrain", choices=["synthetic", "terrain"])
    parser.add_argument("--samples", type=int, default=50, help="sites per setup")
    parser.add_argument("--modes", type=int, default=4, help="cosine terms per axis")
    parser.add_argument("--setups", type=int, default=12)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = resolved([f"dataset={args.dataset}", "prior.model=shift", "prior.shift=4.0",
                    f"setups={args.setups}"])
    s = make_setups(cfg["dataset"], cfg["scenario"], setups=args.setups, seed=cfg["seed"],
                    domain=cfg["problem"]["domain"])
    prior = planning_prior(s, cfg["prior"], cfg["seed"])
    ratios = [register(torch.tensor(prior[k]), torch.tensor(s.maps[k]), args.samples,
                       args.modes, seed=k) for k in range(args.setups)]
    print(f"{args.dataset}, {args.samples} samples per map, {args.modes} x {args.modes} modes: "
          f"warped / prior RMSE per setup {np.round(ratios, 2).tolist()}; mean "
          f"{np.mean(ratios):.3f}")


if __name__ == "__main__":
    main()
