"""The combined map ``xi'``: MO-ES Pareto weights and TOPSIS selection (SPEC 6).

MO-ES (paper Sec. II-A): for every candidate weight vector ``w`` on the simplex, a plain ergodic
trajectory is optimised on the scalarised map ``sum_i w_i xi_i`` (a team's trajectory for a team
setup); its objective vector is ``(Phi(c(1), xi_i))_i``. The non-dominated candidates form the
Pareto set, and TOPSIS (equal criteria weights by default, all criteria costs) picks ``w*``.
Every setup x candidate pair is one element of a batch through the engine — no Python loop over
weights (one batch per team size, to avoid padding) — and each pair starts from its setup's own
initial controls.

Candidates (``CombineSettings.candidates``): a simplex ``lattice`` (default, spacing ``step``), a
seeded ``dirichlet`` sample, or ``nsga2``: pymoo's NSGA-II searches the weights per setup
(:mod:`.nsga2`; population ``pop_size``, ``generations`` generations, every generation of every
setup one batched MO-ES evaluation), and every distinct weight it evaluated is a candidate.

Strategies (:class:`CombineSettings`, the config group ``combine``): ``topsis`` (default),
``equal`` (``w = 1/N``), or ``given`` (fixed weights).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..core.batching import by_setup_chunks
from ..core.metric import ergodic_metric
from ..core.optimise import optimise_plain
from ..core.problem import Problem
from ..core.seeding import setup_seed
from ..core.solver import SolverSettings
from ..core.validation import check_choice, check_positive_int
from .pareto import dirichlet_weights, simplex_lattice
from .topsis import select_weights

STRATEGIES = ("topsis", "equal", "given")
CANDIDATES = ("lattice", "dirichlet", "nsga2")


@dataclass(frozen=True)
class CombineSettings:
    """How the combined map ``xi'`` is chosen (module docstring); the config group ``combine``.

    Attributes:
        strategy: ``topsis`` (MO-ES + TOPSIS), ``equal`` or ``given``.
        candidates: MO-ES candidate weights: a simplex ``lattice``, a seeded ``dirichlet``
            sample, or an ``nsga2`` search.
        step: lattice spacing.
        count: Dirichlet sample size.
        pop_size, generations: NSGA-II's population and generation count (``nsga2``: at most
            ``pop_size * (generations + 1)`` trajectory optimisations per setup).
        weights: ``(N,)`` the weights of strategy ``given``.
        criteria_weights: ``(N,)`` TOPSIS criteria weights (``None``: equal).
    """

    strategy: str = "topsis"
    candidates: str = "lattice"
    step: float = 0.25
    count: int = 15
    pop_size: int = 12
    generations: int = 5
    weights: Any = None
    criteria_weights: Any = None

    def __post_init__(self):
        check_choice(self.strategy, STRATEGIES, name="combine strategy")
        check_choice(self.candidates, CANDIDATES, name="combine candidates")
        check_positive_int(self.pop_size, name="combine pop_size", minimum=2)
        check_positive_int(self.generations, name="combine generations", minimum=0)
        if self.candidates == "lattice":  # the spacing, checked now rather than at the search
            try:
                simplex_lattice(2, self.step)
            except ValueError as err:
                raise ValueError(f"combine {err}") from None
        if self.candidates == "dirichlet":
            check_positive_int(self.count, name="combine count")
        if self.strategy == "given" and self.weights is None:
            raise ValueError("combine strategy 'given' needs weights (combine.weights: one per "
                             "objective)")


def candidate_weights(n_objectives: int, *, kind: str = "lattice", step: float = 0.25,
                      count: int = 15, seed: int = 0) -> np.ndarray:
    """Fixed candidate weights ``(P, N)``: a simplex ``lattice`` of spacing ``step`` or a seeded
    ``dirichlet`` sample of ``count`` rows; both include the vertices (``nsga2`` searches
    instead, :func:`nsga2_search`)."""
    if kind == "lattice":
        return simplex_lattice(n_objectives, step)
    if kind == "dirichlet":
        return dirichlet_weights(n_objectives, count, seed)
    raise ValueError(f"unknown combine candidates {kind!r}; expected one of "
                     f"{[c for c in CANDIDATES if c != 'nsga2']}")


@dataclass
class Combination:
    """MO-ES result per setup.

    Attributes:
        chosen: ``(S, N)`` the selected weights ``w*``.
        candidates: ``(P, N)`` candidate weights shared by all setups, or ``(S, P, N)`` per
            setup (``nsga2``; NaN where ``valid`` is false).
        costs: ``(S, P, N)`` objective vector of each candidate's trajectory.
        pareto: ``(S, P)`` bool, candidate on the Pareto front.
        closeness: ``(S, P)`` TOPSIS closeness (NaN off the front).
        chosen_index: ``(S,)`` index into ``candidates``.
        valid: ``(S, P)`` bool, the candidate slot holds a candidate (padding of ``nsga2``).
    """

    chosen: np.ndarray
    candidates: np.ndarray
    costs: np.ndarray
    pareto: np.ndarray
    closeness: np.ndarray
    chosen_index: np.ndarray
    valid: np.ndarray


def objective_vectors(problem: Problem, positions: torch.Tensor,
                      chunk_points: int = 50000) -> np.ndarray:
    """``Phi(c(1), xi_i)`` for every objective, float64 ``(S, N)``; positions ``(S, M, T, 2)``
    (scored in chunks of at most ``chunk_points`` agent-steps: bounded memory)."""
    parts = by_setup_chunks(problem, chunk_points,
                            lambda sub, x: objective_vectors(sub, x, chunk_points), positions)
    if parts is not None:
        return np.concatenate(parts)
    x = positions.detach().to(torch.float64)
    w = problem.agent_mask.to(torch.float64)[:, :, None, None].expand(-1, -1, x.shape[2], 1)
    c = problem.basis.trajectory_coefficients(x, w)[:, 0]  # (S, K, K), SPEC 2
    Lambda = problem.basis.metric_weights(dtype=torch.float64, device=x.device)
    return ergodic_metric(c.unsqueeze(1), problem.xi.to(torch.float64), Lambda).cpu().numpy()


def candidate_costs(problem: Problem, weights: np.ndarray, settings: SolverSettings, *,
                    callbacks=()) -> np.ndarray:
    """MO-ES objective vectors ``(S, P, N)`` of candidate ``weights`` ``(S, P, N)``: every setup x
    candidate pair is one element of one batch, each starting from its setup's own initial
    controls."""
    S, P, N = weights.shape
    expanded = problem.select(np.repeat(np.arange(S), P)).with_combined(weights.reshape(S * P, N))
    positions = optimise_plain(expanded, settings, callbacks=callbacks).positions
    return objective_vectors(expanded, positions).reshape(S, P, N)


def _select(candidates, costs, valid, criteria_weights) -> Combination:
    sel = select_weights(candidates, costs, criteria_weights=criteria_weights, valid=valid)
    return Combination(chosen=sel["chosen"], candidates=candidates, costs=costs,
                       pareto=sel["pareto"], closeness=sel["closeness"],
                       chosen_index=sel["chosen_index"], valid=valid)


def mo_es(problem: Problem, candidates: np.ndarray, settings: SolverSettings, *,
          criteria_weights=None, callbacks=()) -> Combination:
    """Batched MO-ES + TOPSIS over every setup of ``problem`` for fixed candidates ``(P, N)``
    (module docstring)."""
    cand = np.asarray(candidates, dtype=np.float64)
    S, N = problem.n_setups, problem.n_objectives
    if cand.ndim != 2 or cand.shape[1] != N:
        raise ValueError(f"candidates must have shape (P, {N}), got {cand.shape}")
    P = cand.shape[0]
    costs = candidate_costs(problem, np.broadcast_to(cand, (S, P, N)), settings,
                            callbacks=callbacks)
    return _select(cand, costs, np.ones((S, P), dtype=bool), criteria_weights)


def nsga2_search(problem: Problem, settings: SolverSettings, *, pop_size: int = 12,
                 generations: int = 5, criteria_weights=None, callbacks=()) -> Combination:
    """MO-ES with NSGA-II candidates (:func:`ergosense.combine.nsga2.nsga2_candidates`): each
    setup's search is seeded by its own seed, every generation of every setup one batched
    evaluation; TOPSIS then chooses among every distinct weight evaluated. (pymoo is imported
    here, on first use, not with the package: it costs about a second of every process start.)"""
    from .nsga2 import nsga2_candidates

    seeds = [setup_seed(settings.seed, int(s), "nsga2") for s in problem.seeds.tolist()]
    result = nsga2_candidates(
        lambda w: candidate_costs(problem, w, settings, callbacks=callbacks),
        problem.n_setups, problem.n_objectives, pop_size=pop_size, generations=generations,
        setup_seeds=seeds)
    return _select(result.weights, result.costs, result.valid, criteria_weights)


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
    if settings.candidates == "nsga2":
        result = nsga2_search(problem, solver, pop_size=settings.pop_size,
                              generations=settings.generations,
                              criteria_weights=settings.criteria_weights, callbacks=callbacks)
    else:
        cand = candidate_weights(N, kind=settings.candidates, step=settings.step,
                                 count=settings.count, seed=solver.seed if seed is None else seed)
        result = mo_es(problem, cand, solver, criteria_weights=settings.criteria_weights,
                       callbacks=callbacks)
    return problem.with_combined(result.chosen), result
