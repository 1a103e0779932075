"""The combined map ``xi'``: MO-ES Pareto weights and TOPSIS selection (SPEC 6).

MO-ES (paper Sec. II-A): for every candidate weight vector ``w`` on the simplex, a plain ergodic
trajectory is optimised on the scalarised map ``sum_i w_i xi_i`` (a team's trajectory for a team
setup); its objective vector is ``(Phi(c(1), xi_i))_i``. The non-dominated candidates form the
Pareto set, and TOPSIS (equal criteria weights by default, all criteria costs) picks ``w*``.
Every setup x candidate pair is one element of a batch through the engine — no Python loop over
weights (one batch per team size, to avoid padding) — and each pair starts from its setup's own
initial controls.

Strategies (:class:`CombineSettings`, the config group ``combine``): ``topsis`` (default),
``equal`` (``w = 1/N``), or ``given`` (fixed weights).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..core.metric import ergodic_metric
from ..core.optimise import optimise_plain
from ..core.problem import Problem
from ..core.solver import SolverSettings
from ..core.validation import check_choice
from .pareto import dirichlet_weights, simplex_lattice
from .topsis import select_weights

STRATEGIES = ("topsis", "equal", "given")
CANDIDATES = ("lattice", "dirichlet")


@dataclass(frozen=True)
class CombineSettings:
    """How the combined map ``xi'`` is chosen (module docstring); the config group ``combine``.

    Attributes:
        strategy: ``topsis`` (MO-ES + TOPSIS), ``equal`` or ``given``.
        candidates: MO-ES candidate weights: a simplex ``lattice`` or a seeded ``dirichlet``
            sample.
        step: lattice spacing.
        count: Dirichlet sample size.
        weights: ``(N,)`` the weights of strategy ``given``.
        criteria_weights: ``(N,)`` TOPSIS criteria weights (``None``: equal).
    """

    strategy: str = "topsis"
    candidates: str = "lattice"
    step: float = 0.25
    count: int = 15
    weights: Any = None
    criteria_weights: Any = None

    def __post_init__(self):
        check_choice(self.strategy, STRATEGIES, name="combine strategy")
        check_choice(self.candidates, CANDIDATES, name="combine candidates")


def candidate_weights(n_objectives: int, *, kind: str = "lattice", step: float = 0.25,
                      count: int = 15, seed: int = 0) -> np.ndarray:
    """Candidate weights ``(P, N)``: a simplex ``lattice`` of spacing ``step`` or a seeded
    ``dirichlet`` sample of ``count`` rows; both include the vertices."""
    if kind == "lattice":
        return simplex_lattice(n_objectives, step)
    if kind == "dirichlet":
        return dirichlet_weights(n_objectives, count, seed)
    raise ValueError(f"unknown combine candidates {kind!r}; expected one of {list(CANDIDATES)}")


@dataclass
class Combination:
    """MO-ES result per setup.

    Attributes:
        chosen: ``(S, N)`` the selected weights ``w*``.
        candidates: ``(P, N)`` candidate weights.
        costs: ``(S, P, N)`` objective vector of each candidate's trajectory.
        pareto: ``(S, P)`` bool, candidate on the Pareto front.
        closeness: ``(S, P)`` TOPSIS closeness (NaN off the front).
        chosen_index: ``(S,)`` index into ``candidates``.
    """

    chosen: np.ndarray
    candidates: np.ndarray
    costs: np.ndarray
    pareto: np.ndarray
    closeness: np.ndarray
    chosen_index: np.ndarray


def objective_vectors(problem: Problem, positions: torch.Tensor) -> np.ndarray:
    """``Phi(c(1), xi_i)`` for every objective, float64 ``(S, N)``; positions ``(S, M, T, 2)``."""
    x = positions.detach().to(torch.float64)
    w = problem.agent_mask.to(torch.float64)[:, :, None, None].expand(-1, -1, x.shape[2], 1)
    c = problem.basis.trajectory_coefficients(x, w)[:, 0]  # (S, K, K), SPEC 2
    Lambda = problem.basis.metric_weights(dtype=torch.float64, device=x.device)
    return ergodic_metric(c.unsqueeze(1), problem.xi.to(torch.float64), Lambda).cpu().numpy()


def mo_es(problem: Problem, candidates: np.ndarray, settings: SolverSettings, *,
          criteria_weights=None, callbacks=()) -> Combination:
    """Batched MO-ES + TOPSIS over every setup of ``problem`` (module docstring)."""
    cand = np.asarray(candidates, dtype=np.float64)
    S, N = problem.n_setups, problem.n_objectives
    if cand.ndim != 2 or cand.shape[1] != N:
        raise ValueError(f"candidates must have shape (P, {N}), got {cand.shape}")
    P = cand.shape[0]
    expanded = problem.select(np.repeat(np.arange(S), P)).with_combined(np.tile(cand, (S, 1)))
    positions = optimise_plain(expanded, settings, callbacks=callbacks).positions
    costs = objective_vectors(expanded, positions).reshape(S, P, N)
    sel = select_weights(cand, costs, criteria_weights=criteria_weights)
    return Combination(
        chosen=sel["chosen"], candidates=cand, costs=costs, pareto=sel["pareto"],
        closeness=sel["closeness"], chosen_index=sel["chosen_index"],
    )


def combine(problem: Problem, settings: CombineSettings | str = "topsis", *,
            solver: SolverSettings | None = None, seed: int | None = None,
            callbacks=()) -> tuple[Problem, Combination | None]:
    """Return ``problem`` with its combined map set by ``settings``, and the MO-ES record.

    Args:
        settings: :class:`CombineSettings` (or a strategy name with default settings).
        solver: the solver settings of MO-ES's trajectories (default :class:`SolverSettings`).
        seed: seed of a Dirichlet candidate sample (default ``solver.seed``).
    """
    settings = CombineSettings(strategy=settings) if isinstance(settings, str) else settings
    N = problem.n_objectives
    if settings.strategy == "equal":
        return problem.with_combined(np.full(N, 1.0 / N)), None
    if settings.strategy == "given":
        if settings.weights is None:
            raise ValueError("combine strategy 'given' needs weights")
        return problem.with_combined(settings.weights), None
    solver = solver or SolverSettings()
    cand = candidate_weights(N, kind=settings.candidates, step=settings.step,
                             count=settings.count, seed=solver.seed if seed is None else seed)
    result = mo_es(problem, cand, solver, criteria_weights=settings.criteria_weights,
                   callbacks=callbacks)
    return problem.with_combined(result.chosen), result
