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
from typing import NamedTuple

import torch

from .basis import axis_tables, metric_weights_tensor
from .boundary import boundary_penalty
from .metric import group_pool, pooled_metric
from .problem import Problem
from .sensing import channels_first_options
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
        polish_boundary_scale: the polish pass's boundary weight as a multiple of
            ``boundary_weight`` (:func:`ergosense.core.optimise.polish`); ``None`` (default):
            the dynamics model's own (``Dynamics.polish_boundary_scale``: 1 for the
            integrators, 3 for the unicycle).
    """

    beta: float = 1e-3
    budget_weight: float = 10.0
    boundary_weight: float = 1e3
    control_weight: float = 0.0
    binarise: float = 0.0
    normalisation: str = "per_sensor"
    polish_boundary_scale: float | None = None

    def __post_init__(self):
        for name in ("beta", "budget_weight", "boundary_weight", "control_weight", "binarise"):
            check_non_negative(getattr(self, name), name=f"objective.{name}")
        if self.polish_boundary_scale is not None:
            check_non_negative(self.polish_boundary_scale, name="objective.polish_boundary_scale")
        check_choice(self.normalisation, NORMALISATIONS, name="objective.normalisation")


class ObjectiveData(NamedTuple):
    """The problem's tensors the objectives read (explicit inputs: a compiled step takes them
    as graph inputs, so one graph serves every problem of its shape).

    Per setup (first axis ``S``): ``start_states`` ``(S, M, D)``; ``agent_mask`` ``(S, M)``
    bool; ``team_sizes`` ``(S,)``; ``n_samples`` ``(S,)``; ``opts`` ``(S, N + 1, M, 1)`` open
    sensing options, channels-first; ``onboard`` ``(S, M, N)`` bool; ``xi`` ``(S, N, K, K)``;
    ``xi_combined`` ``(S, K, K)``; ``targets`` ``(S, N)`` per-sensor counts or ``None``;
    ``past_raw`` ``(S, N + 1, K, K)`` / ``past_totals`` ``(S, N + 1)`` executed sums or
    ``None``; ``samples`` ``(S, M, T, N)`` fixed binary samples (polish) or ``None``.
    Shared by every setup (:data:`SHARED`): ``metric_weights`` ``(K, K)`` metric weights, ``tables``
    the four ``(K,)`` axis tables, ``pool`` ``(N + 1, N + 1)`` shared normalisers (``pooled``)
    or ``None``, ``upper`` ``(2,)`` the domain's ``(L1, L2)``.
    """

    start_states: torch.Tensor
    agent_mask: torch.Tensor
    team_sizes: torch.Tensor
    n_samples: torch.Tensor
    opts: torch.Tensor
    onboard: torch.Tensor
    xi: torch.Tensor
    xi_combined: torch.Tensor
    targets: torch.Tensor | None
    past_raw: torch.Tensor | None
    past_totals: torch.Tensor | None
    samples: torch.Tensor | None
    metric_weights: torch.Tensor
    tables: tuple
    pool: torch.Tensor | None
    upper: torch.Tensor


SHARED = ("metric_weights", "tables", "pool", "upper")  # ObjectiveData fields without a setup axis
# the agent axis of each ObjectiveData field that has one (the layouts above)
AGENT_AXIS = {"start_states": 1, "agent_mask": 1, "opts": 2, "onboard": 1, "samples": 1}


def objective_data(problem: Problem, normalisation: str = "per_sensor", *, targets=None,
                   samples=None, dtype: torch.dtype | None = None) -> ObjectiveData:
    """The :class:`ObjectiveData` of ``problem`` (tables, weights and pool in ``dtype``,
    default the problem's)."""
    dtype = dtype or problem.dtype
    device = problem.device
    N = problem.n_objectives
    past = problem.past
    pool = group_pool([0] * N + [1], N + 1, dtype, device) if normalisation == "pooled" else None
    return ObjectiveData(
        start_states=problem.start_states, agent_mask=problem.agent_mask,
        team_sizes=problem.team_sizes, n_samples=problem.n_samples,
        opts=channels_first_options(problem.sensor_mask, problem.agent_mask),
        onboard=problem.onboard, xi=problem.xi, xi_combined=problem.xi_combined,
        targets=targets, past_raw=None if past is None else past.raw,
        past_totals=None if past is None else past.totals, samples=samples,
        metric_weights=metric_weights_tensor(problem.basis.K, dtype, device),
        tables=axis_tables(problem.basis.K, problem.domain.lengths, dtype, device), pool=pool,
        upper=torch.as_tensor(problem.domain.lengths, dtype=problem.dtype, device=device))


def coverage(d: ObjectiveData, positions: torch.Tensor, lam: torch.Tensor | None):
    """:func:`coverage_terms` on explicit data (``d.pool`` set: ``pooled`` normalisation)."""
    S, M, T, _ = positions.shape
    # channels-first weights (S, C, M, T): the sensors' decisions, then the plain trajectory
    ones = d.agent_mask.to(positions.dtype)[:, None, :, None].expand(S, 1, M, T)
    combined_xi = d.xi_combined[:, None]
    if lam is None:  # the plain trajectory's channel only (and its executed part)
        raw = None if d.past_raw is None else d.past_raw[:, -1:]
        totals = None if d.past_totals is None else d.past_totals[:, -1:]
        return None, pooled_metric(positions, ones, combined_xi, d.metric_weights, d.tables,
                                   None, raw, totals)[:, 0]
    w = torch.cat([lam.permute(0, 3, 1, 2), ones], dim=1)
    phi = pooled_metric(positions, w, torch.cat([d.xi, combined_xi], dim=1), d.metric_weights,
                        d.tables, d.pool, d.past_raw, d.past_totals)  # (S, N + 1)
    return phi[:, :-1], phi[:, -1]


def coverage_terms(problem: Problem, positions: torch.Tensor, lam: torch.Tensor | None,
                   normalisation: str = "per_sensor"):
    """Metrics of the sensors' samples and of the whole trajectory, in one contraction.

    ``per_sensor`` (SPEC 2, 5; the metric every result reports): sensor ``i``'s statistic is
    ``c_k(lambda_i) = sum_{m,t} lambda_i F_k / sum_{m,t} lambda_i``. ``pooled`` (paper eq. 8):
    ``c_k = sum_{m,t} lambda_i F_k / sum_{j,m,t} lambda_j`` — every sensor divided by the
    decisions of all sensors, so ``c_0`` of sensor ``i`` is its share of the samples (times
    ``F_0``) and a sensor's term sees the scale of its own ``lambda_i``. The plain trajectory's
    statistic is always normalised by itself. Computed in the promoted dtype of the inputs.

    Args:
        positions: ``(S, M, T, 2)``.
        lam: ``(S, M, T, N)`` decisions, or ``None`` for the plain trajectory only.
        normalisation: ``per_sensor`` or ``pooled``.
    Returns:
        ``(per_sensor (S, N) or None, combined (S,))``.
    """
    dtype = torch.promote_types(positions.dtype, problem.xi.dtype)
    if lam is not None:
        dtype = torch.promote_types(dtype, lam.dtype)
    return coverage(objective_data(problem, normalisation, dtype=dtype), positions, lam)


def plain_terms(d: ObjectiveData, settings: ObjectiveSettings, dynamics, positions, controls):
    """Plain ergodic objective per setup on explicit data: ``(loss (S,), terms of (S,))``."""
    _, combined = coverage(d, positions, None)
    boundary = boundary_penalty(positions, d.upper, d.agent_mask)
    control = control_effort(d, dynamics, controls, settings.control_weight)
    loss = combined + settings.boundary_weight * boundary
    if settings.control_weight:  # an unweighted term adds an exact zero: skipped
        loss = loss + settings.control_weight * control
    return loss, {"combined": combined, "boundary": boundary, "control": control}


def plain_objective(problem, positions, controls, settings: ObjectiveSettings):
    """Plain ergodic objective per setup; returns ``(loss (S,), terms dict of (S,))``."""
    return plain_terms(objective_data(problem), settings, problem.dynamics, positions, controls)


def entropy_term(d: ObjectiveData, lam: torch.Tensor, exclusive: bool) -> torch.Tensor:
    """:func:`decision_entropy` on explicit data, ``(S,)``."""
    eps = 1e-12
    if exclusive:
        none = (1 - lam.sum(-1)).clamp_min(0)
        h = -(lam * torch.log(lam + eps)).sum(-1) - none * torch.log(none + eps)
    else:
        h = -(lam * torch.log(lam + eps) + (1 - lam) * torch.log(1 - lam + eps)).sum(-1)
    h = h * d.agent_mask.unsqueeze(-1)
    return h.sum(dim=(1, 2)) / (d.team_sizes.clamp_min(1) * lam.shape[2])


def decision_entropy(lam: torch.Tensor, problem: Problem) -> torch.Tensor:
    """Mean entropy of the relaxed decisions per real agent-step, ``(S,)``.

    One sensor at a time: the categorical entropy over {sensors, none},
    ``-sum_i lambda_i log lambda_i - (1 - sum_i lambda_i) log(1 - sum_i lambda_i)``; otherwise the
    sum of the sensors' binary entropies. Zero exactly when every decision is 0 or 1.
    """
    return entropy_term(objective_data(problem), lam, problem.one_sensor_at_a_time)


def mosse_terms(d: ObjectiveData, settings: ObjectiveSettings, dynamics, positions, controls,
                lam, binarise=0.0, *, exclusive: bool = True):
    """MO-SS-E objective J per setup on explicit data (:func:`mosse_objective`): ``(loss (S,),
    terms)``. ``binarise`` is a float, or a 0-d tensor inside the compiled step (then the term
    is added whenever ``settings.binarise`` is non-zero; a zero ramp adds zero)."""
    per_sensor, combined = coverage(d, positions, lam)
    coverage_sum = per_sensor.sum(-1)
    T = lam.shape[2]
    steps = d.team_sizes.to(lam.dtype) * T
    total = lam.sum(dim=(1, 2, 3))
    sparsity = total / steps
    if d.targets is None:
        n = d.n_samples.to(lam.dtype)
        # n = 0 happens only for a mission's last rounds: then the penalty is the count itself
        budget = torch.where(n > 0, (total / n.clamp_min(1) - 1.0) ** 2, total * total)
    else:
        q = d.targets.to(lam.dtype)
        used = q > 0
        rel = (lam.sum(dim=(1, 2)) - q) / q.clamp_min(1)
        budget = (rel * rel * used).sum(-1) / used.sum(-1).clamp_min(1)
    boundary = boundary_penalty(positions, d.upper, d.agent_mask)
    control = control_effort(d, dynamics, controls, settings.control_weight)
    loss = (
        coverage_sum + settings.beta * sparsity + combined + settings.budget_weight * budget
        + settings.boundary_weight * boundary
    )
    if settings.control_weight:  # an unweighted term adds an exact zero: skipped
        loss = loss + settings.control_weight * control
    weighted = bool(settings.binarise) if isinstance(binarise, torch.Tensor) else bool(binarise)
    # the entropy is only needed in the loss when it is weighted, and for the record (no grad)
    entropy = (entropy_term(d, lam, exclusive) if weighted or not torch.is_grad_enabled()
               else torch.zeros_like(loss))
    if weighted:
        loss = loss + binarise * entropy
    terms = {
        "coverage": coverage_sum, "sparsity": sparsity, "combined": combined, "budget": budget,
        "boundary": boundary, "control": control, "relaxed_samples": total,
        "decision_entropy": entropy,
    }
    return loss, terms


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
    d = objective_data(problem, settings.normalisation, targets=targets)
    return mosse_terms(d, settings, problem.dynamics, positions, controls, lam, binarise,
                       exclusive=problem.one_sensor_at_a_time)


def control_effort(d: ObjectiveData, dynamics, controls: torch.Tensor | None,
                   weight: float) -> torch.Tensor:
    """Mean normalised effort (``|u|^2 / u_max^2`` for the integrators; ``Dynamics.effort``) over
    real agents and steps, ``(S,)`` (zeros if ``weight == 0``).

    ``controls`` ``(S, M, T-1, C)``, or ``None`` when the term is unweighted (the solver then
    skips computing them).
    """
    if weight == 0:
        return d.start_states.new_zeros(d.start_states.shape[0])
    if controls is None:
        raise ValueError(f"the control term has weight {weight}; pass the controls (S, M, T-1, C)")
    u2 = dynamics.effort(controls) * d.agent_mask.unsqueeze(-1)
    return u2.sum(dim=(1, 2)) / (d.team_sizes.clamp_min(1) * controls.shape[2])
