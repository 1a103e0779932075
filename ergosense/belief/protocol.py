"""What the planner needs of a belief: a posterior over a batch of maps on a grid.

Both beliefs satisfy :class:`GridPosterior`: the reduced-rank GP
(:class:`~ergosense.belief.ReducedRankPosterior`) and the exact GP (:class:`ExactGridPosterior`,
from :func:`~ergosense.belief.exact_grid_posterior`), so code that plans on a belief's map and
its uncertainty does not depend on which regression made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch

__all__ = ["ExactGridPosterior", "GridPosterior"]


@runtime_checkable
class GridPosterior(Protocol):
    """A posterior over ``B`` maps on a ``(G1, G2)`` grid."""

    def predict_grid(self, *, sd: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(mean (B, G1, G2), sd (B, G1, G2) or None)`` at the cell centres."""
        ...


@dataclass(frozen=True)
class ExactGridPosterior:
    """The exact GP's posterior on the grid: ``mean`` and ``sd``, ``(B, G1, G2)`` each (the
    square root of :func:`~ergosense.belief.exact_grid_posterior`'s latent variance, or of a
    transformed belief's)."""

    mean: torch.Tensor
    sd: torch.Tensor

    def predict_grid(self, *, sd: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        return self.mean, (self.sd if sd else None)
