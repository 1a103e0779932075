"""Objectives minimised by the solver: plain ergodic and MO-SS-E (SPEC 5, paper eq. 7).

For one setup with objective coefficients ``xi_1 .. xi_N``, combined coefficients ``xi'``, positions
``x`` ``(M, T, 2)`` and relaxed decisions ``lambda`` ``(M, T, N)``:

    J = sum_i Phi(c(lambda_i), xi_i)                  each sensor's samples cover its own map
      + beta * sum_{m,i,t} lambda[m,i,t] / (M T)      L1 sparsity (paper's |lambda|, over time)
      + Phi(c(1), xi')                                whole trajectory covers the combined map
      + rho * (sum lambda / n - 1)^2                  the sensing budget (see below)
      + boundary_weight * boundary(x) + control_weight * mean |u|^2
      + binarise(it) * mean decision entropy           (optional, ramped; see below)

``c(w)`` is the team-pooled statistic of SPEC 2. The L1 term is scaled by ``1 / (M T)`` so that
``beta`` means the same for every team size and horizon.

The budget term: each ``c(lambda_i)`` is normalised by ``sum lambda_i``, so the coverage terms do
not see the scale of ``lambda``; with the L1 term alone every ``lambda`` shrinks together instead of
becoming sparse, and the number of measurements is undetermined. ergosense therefore adds a
quadratic penalty that pulls the relaxed sample count ``sum lambda`` towards the budget's
``n = round(b M T)``; the projection then keeps exactly ``n``. The plain objective is
``Phi(c(1), xi') + boundary + control``.

The L1 term: for ``lambda >= 0``, ``sum |lambda| = sum lambda``, and the budget term pins that sum
to ``n``; so ``beta * sum lambda / (M T)`` is nearly the constant ``beta b`` and promotes no
sparsity. It only moves the budget term's optimum to ``sum lambda / n - 1 = -beta b / (2 rho)``
(``-2.5e-5`` at the defaults and ``b = 0.5``). It is kept as the paper writes it.

Normalisation (``ObjectiveSettings.normalisation``): ``per_sensor`` divides sensor ``i``'s sums
by ``sum lambda_i`` (eq. 7); ``pooled`` divides by the total over all sensors (eq. 8), which makes
each term see its sensor's share of the samples (:func:`coverage_terms`).

Integrality: the coverage terms of fractional ``lambda`` can match a map with weights no binary
choice has, so the relaxed optimum can round badly (most visibly on near-uniform, mutually
similar maps). The optional entropy term, ramped linearly from 0 at the start to ``binarise`` at
the last iteration, drives every decision towards 0 or 1 while the trajectory adapts.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .boundary import boundary_penalty
from .metric import pooled_ergodic_metric
from .problem import PastStatistics, Problem
from .validation import check_choice, check_non_negative

NORMALISATIONS = ("per_sensor", "pooled")


@dataclass(frozen=True)
class ObjectiveSettings:
    """The terms' weights of J (module docstring); the config group ``objective``.

    Attributes:
        beta: L1 sparsity weight, per agent-step.
        budget_weight: ``rho``, pulls the relaxed sample count(s) to the budget.
        boundary_weight: weight of the boundary penalty.
        control_weight: weight of the mean normalised control effort.
        binarise: final weight of the decision-entropy term (ramped from 0; 0 = off).
        normalisation: how each sensor's statistic is normalised (:func:`coverage_terms`):
            ``per_sensor`` (eq. 7's ``c(gamma, lambda_i)``, the default) or ``pooled`` (eq. 8).
    """

    beta: float = 1e-3
    budget_weight: float = 10.0
    boundary_weight: float = 1e3
    control_weight: float = 0.0
    binarise: float = 0.0
    normalisation: str = "per_sensor"

    def __post_init__(self):
        for name in ("beta", "budget_weight", "boundary_weight", "control_weight", "binarise"):
            check_non_negative(getattr(self, name), name=f"objective.{name}")
        check_choice(self.normalisation, NORMALISATIONS, name="objective.normalisation")


def coverage_terms(problem: Problem, positions: torch.Tensor, lam: torch.Tensor | None,
                   normalisation: str = "per_sensor"):
    """Metrics of the sensors' samples and of the whole trajectory, in one contraction.

    ``per_sensor`` (SPEC 2, 5; the metric every result reports): sensor ``i``'s statistic is
    ``c_k(lambda_i) = sum_{m,t} lambda_i F_k / sum_{m,t} lambda_i``. ``pooled`` (paper eq. 8):
    ``c_k = sum_{m,t} lambda_i F_k / sum_{j,m,t} lambda_j`` — every sensor divided by the
    decisions of all sensors, so ``c_0`` of sensor ``i`` is its share of the samples (times
    ``F_0``) and a sensor's term sees the scale of its own ``lambda_i``. The plain trajectory's
    statistic is always normalised by itself.

    Args:
        positions: ``(S, M, T, 2)``.
        lam: ``(S, M, T, N)`` decisions, or ``None`` for the plain trajectory only.
        normalisation: ``per_sensor`` or ``pooled``.
    Returns:
        ``(per_sensor (S, N) or None, combined (S,))``.
    """
    S, M, T, _ = positions.shape
    # channels-first weights (S, C, M, T): the sensors' decisions, then the plain trajectory
    ones = problem.agent_mask.to(positions.dtype)[:, None, :, None].expand(S, 1, M, T)
    combined_xi = problem.xi_combined[:, None]
    if lam is None:
        past = problem.past
        if past is not None:  # the plain trajectory's channel only
            past = PastStatistics(past.raw[:, -1:], past.totals[:, -1:])
        return None, pooled_ergodic_metric(problem.basis, positions, ones, combined_xi,
                                           past=past)[:, 0]
    w = torch.cat([lam.permute(0, 3, 1, 2), ones], dim=1)
    N = lam.shape[-1]
    groups = None if normalisation == "per_sensor" else [0] * N + [1]
    phi = pooled_ergodic_metric(problem.basis, positions, w,
                                torch.cat([problem.xi, combined_xi], dim=1),
                                groups=groups, past=problem.past)  # (S, N + 1)
    return phi[:, :-1], phi[:, -1]


def plain_objective(problem, positions, controls, settings: ObjectiveSettings):
    """Plain ergodic objective per setup; returns ``(loss (S,), terms dict of (S,))``."""
    _, combined = coverage_terms(problem, positions, None)
    boundary = boundary_penalty(positions, problem.domain.lengths, problem.agent_mask)
    control = _control_effort(controls, problem, settings.control_weight)
    loss = combined + settings.boundary_weight * boundary + settings.control_weight * control
    return loss, {"combined": combined, "boundary": boundary, "control": control}


def decision_entropy(lam: torch.Tensor, problem: Problem) -> torch.Tensor:
    """Mean entropy of the relaxed decisions per real agent-step, ``(S,)``.

    One sensor at a time: the categorical entropy over {sensors, none},
    ``-sum_i lambda_i log lambda_i - (1 - sum_i lambda_i) log(1 - sum_i lambda_i)``; otherwise the
    sum of the sensors' binary entropies. Zero exactly when every decision is 0 or 1.
    """
    eps = 1e-12
    if problem.one_sensor_at_a_time:
        none = (1 - lam.sum(-1)).clamp_min(0)
        h = -(lam * torch.log(lam + eps)).sum(-1) - none * torch.log(none + eps)
    else:
        h = -(lam * torch.log(lam + eps) + (1 - lam) * torch.log(1 - lam + eps)).sum(-1)
    h = h * problem.agent_mask.unsqueeze(-1)
    return h.sum(dim=(1, 2)) / (problem.team_sizes.clamp_min(1) * lam.shape[2])


def mosse_objective(problem, positions, controls, lam, settings: ObjectiveSettings,
                    binarise: float = 0.0, targets: torch.Tensor | None = None):
    """MO-SS-E objective J per setup (module docstring); returns ``(loss (S,), terms)``.

    ``binarise`` weights :func:`decision_entropy`, a term the solver ramps up over the iterations
    so that the relaxed decisions end (nearly) binary and the projection loses little.
    ``targets`` ``(S, N)``: per-sensor sample counts (the quotas of an ``equal``/``weights``
    allocation); then the budget term is ``mean_i ((sum lambda_i - q_i) / q_i)^2`` over the
    sensors with ``q_i > 0``, which also stops a sensor from keeping perfect relaxed coverage with
    a vanishing ``lambda_i`` (each coverage term is blind to the scale of its ``lambda_i``).
    """
    per_sensor, combined = coverage_terms(problem, positions, lam, settings.normalisation)
    coverage = per_sensor.sum(-1)
    steps = problem.team_sizes.to(lam.dtype) * problem.T
    total = lam.sum(dim=(1, 2, 3))
    sparsity = total / steps
    if targets is None:
        n = problem.n_samples.to(lam.dtype)
        # n = 0 happens only for a mission's last rounds: then the penalty is the count itself
        budget = torch.where(n > 0, (total / n.clamp_min(1) - 1.0) ** 2, total * total)
    else:
        q = targets.to(lam.dtype)
        used = q > 0
        rel = (lam.sum(dim=(1, 2)) - q) / q.clamp_min(1)
        budget = (rel * rel * used).sum(-1) / used.sum(-1).clamp_min(1)
    boundary = boundary_penalty(positions, problem.domain.lengths, problem.agent_mask)
    control = _control_effort(controls, problem, settings.control_weight)
    loss = (
        coverage + settings.beta * sparsity + combined + settings.budget_weight * budget
        + settings.boundary_weight * boundary + settings.control_weight * control
    )
    # the entropy is only needed in the loss when it is weighted, and for the record (no grad)
    entropy = (decision_entropy(lam, problem) if binarise or not torch.is_grad_enabled()
               else torch.zeros_like(loss))
    if binarise:
        loss = loss + binarise * entropy
    terms = {
        "coverage": coverage, "sparsity": sparsity, "combined": combined, "budget": budget,
        "boundary": boundary, "control": control, "relaxed_samples": total,
        "decision_entropy": entropy,
    }
    return loss, terms


def _control_effort(controls: torch.Tensor | None, problem: Problem,
                    weight: float) -> torch.Tensor:
    """Mean normalised effort (``|u|^2 / u_max^2`` for the integrators; ``Dynamics.effort``) over
    real agents and steps, ``(S,)`` (zeros if ``weight == 0``).

    ``controls`` ``(S, M, T-1, 2)``, or ``None`` when the term is unweighted (the solver then
    skips computing them).
    """
    if weight == 0:
        return problem.starts.new_zeros(problem.n_setups)
    if controls is None:
        raise ValueError(f"the control term has weight {weight}; pass the controls (S, M, T-1, 2)")
    u2 = problem.dynamics.effort(controls) * problem.agent_mask.unsqueeze(-1)
    return u2.sum(dim=(1, 2)) / (problem.team_sizes.clamp_min(1) * controls.shape[2])
