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
from .problem import PROBLEM, Problem
from .validation import check_instance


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
    """Score binary samples ``(S, M, T', N)`` taken along ``positions`` ``(S, M, T', 2)``.

    ``S``, ``M`` and ``N`` are the problem's; ``T' <= T`` (a partial mission scores its executed
    prefix). Numpy arrays are taken as tensors; ``samples`` must be boolean (round relaxed
    decisions first). Setups are scored in consecutive chunks of at most ``chunk_points``
    agent-steps (at least one setup each; every setup's score is its own), so memory stays
    bounded for any batch.
    """
    positions, samples = _plan_tensors(problem, positions, samples)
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


def _plan_tensors(problem: Problem, positions, samples) -> tuple[torch.Tensor, torch.Tensor]:
    """``positions`` and ``samples`` as tensors (numpy arrays converted onto the problem's
    device), ``samples`` checked to be bool ``(S, M, T', N)`` with ``1 <= T' <= T``."""
    check_instance(problem, Problem, name="problem", what=PROBLEM)
    out = []
    for name, value in (("positions", positions), ("samples", samples)):
        if not isinstance(value, torch.Tensor):
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise TypeError(f"{name} must be a tensor (or numpy array) of numbers, got "
                                f"{type(value).__name__} of dtype {arr.dtype}")
            value = torch.as_tensor(arr, device=problem.device)
        out.append(value)
    positions, samples = out
    if samples.dtype != torch.bool:
        raise TypeError(f"samples must be a bool tensor of 0/1 decisions; got "
                        f"{str(samples.dtype).removeprefix('torch.')} (round relaxed decisions "
                        "first, e.g. with a method's projection)")
    S, M, T, N = problem.n_setups, problem.max_agents, problem.T, problem.n_objectives
    shape = tuple(samples.shape)
    if len(shape) != 4 or (shape[0], shape[1], shape[3]) != (S, M, N) or not 1 <= shape[2] <= T:
        raise ValueError(f"samples must have shape ({S}, {M}, T', {N}) (setups, agents, time "
                         f"steps T' <= {T}, sensors), got {shape}")
    return positions, samples
