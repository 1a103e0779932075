"""Evaluation of a plan: per-objective metrics, sample counts, excursion (SPEC 2, 3, 7).

For every setup and objective ``i``: ``Phi(c(lambda_i), xi_i)`` of sensor ``i``'s binary samples
against its own map, pooled over the team; a sensor with no samples has ``c = 0`` and metric
``sum_k Lambda_k xi_{i,k}^2`` (its ``n_samples`` column says 0). Also the combined-map metric of the
whole trajectory, ``Phi(c(1), xi')``, and the largest distance outside the domain. Always computed
in float64, whatever dtype the plan was optimised in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .batching import by_setup_chunks
from .boundary import excursion
from .objective import coverage_terms
from .problem import Problem


@dataclass
class Evaluation:
    """Arrays over setups: ``metric``/``n_samples`` ``(S, N)``; the rest ``(S,)``."""

    metric: np.ndarray
    n_samples: np.ndarray
    combined: np.ndarray
    max_excursion: np.ndarray
    total_samples: np.ndarray


def evaluate(problem: Problem, positions: torch.Tensor, samples: torch.Tensor, *,
             chunk_points: int = 50000) -> Evaluation:
    """Score binary samples ``(S, M, T, N)`` taken along ``positions`` ``(S, M, T, 2)``.

    Setups are scored in consecutive chunks of at most ``chunk_points`` agent-steps (at least
    one setup each; every setup's score is its own), so memory stays bounded for any batch.
    """
    S, M, T, N = samples.shape
    if positions.shape != (S, M, T, 2):
        raise ValueError(f"positions must have shape {(S, M, T, 2)}, got {tuple(positions.shape)}")
    parts = by_setup_chunks(problem, chunk_points,
                            lambda sub, x, s: evaluate(sub, x, s, chunk_points=chunk_points),
                            positions, samples)
    if parts is not None:
        return Evaluation(*(np.concatenate([getattr(e, f) for e in parts])
                            for f in ("metric", "n_samples", "combined", "max_excursion",
                                      "total_samples")))
    x = positions.detach().to(torch.float64)
    agents = problem.agent_mask.to(torch.float64)[:, :, None, None]
    # the objective's own coverage terms, in float64, with padded agents' samples zeroed
    metric, combined = coverage_terms(problem, x, samples.to(torch.float64) * agents)
    out = excursion(x, problem.domain.lengths) * problem.agent_mask.unsqueeze(-1)
    counts = (samples & problem.agent_mask[:, :, None, None]).sum(dim=(1, 2))
    return Evaluation(
        metric=metric.cpu().numpy(),
        n_samples=counts.cpu().numpy().astype(np.int64),
        combined=combined.cpu().numpy(),
        max_excursion=out.amax(dim=(1, 2)).cpu().numpy(),
        total_samples=counts.sum(-1).cpu().numpy().astype(np.int64),
    )
