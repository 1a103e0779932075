"""The solver's seeded initial parameters and the channels-first layout of the logits."""

from __future__ import annotations

import torch

from .problem import Problem
from .seeding import setup_seed
from .sensing import initial_logits


def initial_controls(problem: Problem, settings) -> torch.Tensor:
    """Seeded control parameters ``v ~ N(0, init_scale^2)`` ``(S, M, T-1, C)``, one draw per
    agent from each setup's seed (``settings``: a
    :class:`~ergosense.core.solver.SolverSettings`)."""
    M, T, C = problem.max_agents, problem.T, problem.dynamics.control_dim
    rows = []
    for s in problem.seeds.tolist():
        g = torch.Generator().manual_seed(setup_seed(settings.seed, int(s), "controls"))
        # one draw per agent: torch's sampler fills a tensor in blocks, so drawing (M, ...) at
        # once would make agent m's controls depend on the padded team size M
        rows.append(torch.stack([torch.randn(T - 1, C, dtype=torch.float64, generator=g)
                                 for _ in range(M)]))
    v = (torch.stack(rows) if rows else torch.zeros(0, M, T - 1, C, dtype=torch.float64))
    return (v * settings.init_scale).to(dtype=problem.dtype, device=problem.device)


def seeded_logits(problem: Problem, settings) -> torch.Tensor:
    """The seeded initial sensing logits ``(S, M, T, N + 1)`` of every setup."""
    return initial_logits(
        problem.budget, problem.sensor_mask, problem.T,
        [setup_seed(settings.seed, int(s), "logits") for s in problem.seeds.tolist()],
        settings.logit_noise, dtype=problem.dtype, device=problem.device,
        exclusive=problem.one_sensor_at_a_time,
    )


def channels_first_parameter(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A leaf parameter stored channels-first and the view the objective reads.

    ``t`` ``(S, A, B, D)`` (logits ``(S, M, T, N + 1)``) becomes a contiguous leaf
    ``(S, D, A, B)`` (``z`` ``(S, N + 1, M, T)``, what Adam updates) plus its ``(S, A, B, D)``
    view. Used for the sensing logits: the softmax over the ``N + 1`` options and the
    coefficient contraction then run along the long contiguous time axis instead of the short
    last axis (see ``benchmarks/README.md``). Adam is element-wise, so the layout changes no
    value.
    """
    leaf = t.detach().permute(0, 3, 1, 2).contiguous().requires_grad_()
    return leaf, logits_view(leaf)


def logits_view(z: torch.Tensor) -> torch.Tensor:
    """The logits ``(S, M, T, N + 1)`` view of channels-first ``z`` ``(S, N + 1, M, T)``
    (:func:`channels_first_parameter`)."""
    return z.permute(0, 2, 3, 1)


def initial_parameters(problem: Problem, settings) -> dict:
    """The engine's seeded initial parameters: ``{"v": (S, M, T-1, C), "z": (S, N + 1, M, T)}``
    (the logits channels-first, as ``optimise_mosse`` stores them)."""
    return {"v": initial_controls(problem, settings),
            "z": seeded_logits(problem, settings).permute(0, 3, 1, 2).contiguous()}
