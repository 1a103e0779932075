"""Settings of a closed-loop mission (SPEC 10); the config group ``closed_loop``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.validation import (
    check_bool,
    check_choice,
    check_interval,
    check_non_negative,
    check_positive,
    check_positive_int,
)

PLANNING_MAPS = ("mean", "ucb", "explore")
BELIEFS = ("exact", "reduced_rank")
RESIDUALS = ("log", "additive")
NOISE_WEIGHTS = ("prior", "observation")
CONTROLS = ("replan_prior", "oracle")
TREND_SELECTIONS = ("always", "evidence")
FIT_SCORES = ("evidence", "loo")


@dataclass(frozen=True)
class MissionSettings:
    """How a mission measures, learns and replans.

    Attributes:
        enabled: run the mission loop (``False``: the plain offline experiment).
        rounds: ``R``, the horizon is cut into ``R`` rounds of ``T / R`` steps; ``R = 1`` is the
            offline plan on the prior (plus the belief it would end with).
        noise: measurement noise std per sensor, relative to each map's scale (the prior map's
            maximum); one value applies to every sensor.
        length_scale: the GP kernel's length scale, in domain units.
        kernel_sd: the GP prior std of the map's deviation from the prior, relative to the scale.
        map: the planning map of a round: the belief's ``mean`` (map), ``ucb`` = mean + ``kappa``
            sd, or ``explore``: the mean mixed with the posterior variance, weight
            ``explore_weight`` in round 0 falling to 0 by the last round
            (:mod:`ergosense.mission.belief`).
        kappa: the ``ucb`` weight; explore_weight: the ``explore`` mixture's first weight.
        controls: control missions run beside the closed loop on the same elements and round-0
            plan: ``replan_prior`` (R rounds planned on the belief held at what it is before
            any sample: re-optimisation without learning, its round 0 the closed loop's) and
            ``oracle`` (R rounds planned on the true maps, and its round 0 executed whole: the
            offline plan on the truth). The offline plan on the prior map itself (round 0
            executed whole) is always reported with ``R > 1``. The belief before any sample is
            the prior map unless the trend's prior mean flattens it (``trend_mean``, the
            default; :attr:`prior_differs`): the closed loop's round 0 and ``replan_prior``
            then plan on that flattened map, the offline plan on the prior map as given.
        prior_samples: seeded sample sites per (setup, sensor) measured before the mission
            (prior knowledge; not counted in the budget).
        replan_iterations: Adam steps of every round after the first (``None``: ``iterations``);
            later rounds start from the previous round's plan.
        belief: ``exact`` GP regression (float64) or the ``reduced_rank`` GP in the cosine basis.
        n_basis, margin: the reduced-rank GP's basis size per axis and domain margin.
        floor: planning maps are clipped below at ``floor`` times their maximum (positive mass),
            in ``(0, 1)``.
        noise_floor: the belief assumes at least this relative noise std (numerical safety).
        fit: choose ``length_scale`` and ``kernel_sd`` every round, per (element, sensor), by
            maximising the evidence (log marginal likelihood) over the grids
            ``fit_length_scales`` x ``fit_kernel_sds`` (exact belief only).
        fit_score: what the fit maximises: ``evidence`` (the log marginal likelihood) or
            ``loo`` (the leave-one-out log predictive density of the samples, Rasmussen &
            Williams eq. 5.10-5.12: each sample predicted from the others), each plus the
            hyperprior.
        fit_length_scales, fit_kernel_sds: the candidate grids of the fit;
            fit_noise_factors: the noise std candidates, multiples of ``noise``.
        hyperprior_sd: std (log units) of the log-normal prior on each hyperparameter, centred
            at ``length_scale``, ``kernel_sd`` and ``noise`` (0: maximum evidence alone).
        fit_max_points: the evidence of the fit is that of at most this many observations per
            element, spread evenly over the mission (the posterior uses all).
        fit_pool: one hyperparameter set per sensor for the whole batch (the evidence summed
            over the elements) instead of one per (element, sensor).
        keep_incumbent: a later round keeps, per element, the rest of the previous round's plan
            when it scores better than the new plan on the round's planning maps (whole-mission
            mean ergodic metric; replanning then costs nothing by the planner's measure).
        residual: the prior's error the GP models: ``log`` (a smooth factor: a GP on
            ``log((y + c) / (prior + c))``, ``c = log_offset`` times the scale) or ``additive``
            (a GP on ``y - prior``).
        noise_weight: where the ``log`` residual's delta-method noise std ``s_n S / t`` takes
            its ``t``: ``prior`` (default), the prior's value at the site plus ``c``, or
            ``observation``, the clipped observation plus ``c``. A weight computed from the
            noisy observation is correlated with its noise (a sample that reads low is
            trusted less than one that reads high), which biases the belief up wherever the
            noise is comparable with ``c``; the prior's value is independent of the noise
            (README, "Closed loop").
        trend: the residual also holds a linear trend in the prior, ``w(x) (alpha + delta
            h(x))`` (``h`` the centred log prior and ``w = prior / (prior + c)``; for
            ``additive`` ``h = prior / scale``, ``w = 1``), its coefficients Gaussian with sds
            ``trend_sd`` (offset, slope deviation) and marginalised (exact belief only;
            :mod:`ergosense.mission.belief`): a global bias or an over- or under-confident
            prior is learnt from a few samples anywhere.
        trend_mean: the prior means of the trend's coefficients (offset, slope deviation);
            ``(0, 0)``: the prior is unbiased and as confident as the truth. A slope deviation
            below 0 expects the prior to over-state the truth's contrast, as any prior that is
            the truth plus an independent error does (regression dilution: the truth's slope on
            such a prior is ``Var[truth] / Var[prior] < 1``). The default ``(0, -0.6)`` with
            ``trend_sd = (0.5, 0.3)`` puts the slope ``1 + delta`` at 0.4 +- 0.3 before any
            sample (README, "Closed loop": chosen by measurement; an exact prior then starts
            flattened and its samples restore it).
        trend_select: ``always`` (default): the trend is in every pair's model; ``evidence``:
            the fit chooses per (element, sensor) and round whether it is.
        trend_shared: ``rho`` in [0, 1), the share of the trend coefficients' prior variance
            common to an element's sensors (coefficients ``beta_0 + e_i``, ``beta_0 ~ N(0, rho
            b)`` shared, ``e_i ~ N(0, (1 - rho) b)`` each sensor's own, ``b = trend_sd^2``):
            one robot's maps learn the prior's over-confidence together; 0: independent pairs.
    """

    enabled: bool = False
    rounds: int = 1
    noise: tuple = field(default=(0.05,), metadata={"config": "number or list"})
    length_scale: float = 0.1
    kernel_sd: float = 0.5
    map: str = "mean"
    kappa: float = 1.0
    prior_samples: int = 0
    replan_iterations: int | None = None
    belief: str = "exact"
    n_basis: int = 24
    margin: float = 0.3
    floor: float = 1e-3
    noise_floor: float = 1e-3
    fit: bool = True
    fit_score: str = "evidence"
    fit_length_scales: tuple = (0.03, 0.05, 0.08, 0.13, 0.2)
    fit_kernel_sds: tuple = (0.125, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0)
    fit_noise_factors: tuple = (1.0, 2.0, 4.0)
    hyperprior_sd: float = 1.0
    fit_pool: bool = False
    fit_max_points: int = 64
    residual: str = "log"
    noise_weight: str = "prior"
    log_offset: float = 0.05
    explore_weight: float = 0.5
    controls: tuple = ()
    keep_incumbent: bool = True
    trend: bool = True
    trend_sd: tuple = (0.5, 0.3)
    trend_mean: tuple = (0.0, -0.6)
    trend_shared: float = 0.9
    trend_select: str = "always"

    def __post_init__(self):
        for name in ("enabled", "fit", "fit_pool", "keep_incumbent", "trend"):
            check_bool(getattr(self, name), name=f"closed_loop.{name}")
        check_positive_int(self.rounds, name="closed_loop.rounds")
        if isinstance(self.noise, str | bytes):
            raise TypeError(f"closed_loop.noise must be a number >= 0 or one per sensor, got "
                            f"{self.noise!r}")
        noise = (self.noise,) if np.ndim(self.noise) == 0 else tuple(self.noise)
        if not noise:
            raise ValueError("closed_loop.noise is empty; expected one value or one per sensor")
        for v in noise:
            check_non_negative(v, name="closed_loop.noise")
        object.__setattr__(self, "noise", noise)
        check_positive(self.length_scale, name="closed_loop.length_scale")
        check_positive(self.kernel_sd, name="closed_loop.kernel_sd")
        check_choice(self.map, PLANNING_MAPS, name="closed_loop.map")
        check_non_negative(self.kappa, name="closed_loop.kappa")
        check_positive_int(self.prior_samples, name="closed_loop.prior_samples", minimum=0)
        if self.replan_iterations is not None:
            check_positive_int(self.replan_iterations, name="closed_loop.replan_iterations",
                               minimum=0)
        check_choice(self.belief, BELIEFS, name="closed_loop.belief")
        check_positive_int(self.n_basis, name="closed_loop.n_basis")
        check_non_negative(self.margin, name="closed_loop.margin")
        # a floor of 1 or more clips every planning map to a constant
        check_interval(self.floor, name="closed_loop.floor", low=0.0, high=1.0, closed="neither")
        check_positive(self.noise_floor, name="closed_loop.noise_floor")
        check_positive_int(self.fit_max_points, name="closed_loop.fit_max_points")
        check_choice(self.fit_score, FIT_SCORES, name="closed_loop.fit_score")
        check_choice(self.residual, RESIDUALS, name="closed_loop.residual")
        check_choice(self.noise_weight, NOISE_WEIGHTS, name="closed_loop.noise_weight")
        check_positive(self.log_offset, name="closed_loop.log_offset")
        check_non_negative(self.hyperprior_sd, name="closed_loop.hyperprior_sd")
        if not 0 <= self.explore_weight <= 1:
            raise ValueError(f"closed_loop.explore_weight must be in [0, 1], got "
                             f"{self.explore_weight!r}")
        trend_sd = tuple(self.trend_sd)
        if len(trend_sd) != 2:
            raise ValueError(f"closed_loop.trend_sd must be two values (offset, slope), got "
                             f"{self.trend_sd!r}")
        for v in trend_sd:
            check_positive(v, name="closed_loop.trend_sd")
        object.__setattr__(self, "trend_sd", trend_sd)
        trend_mean = tuple(float(v) for v in self.trend_mean)
        if len(trend_mean) != 2 or not all(map(math.isfinite, trend_mean)):
            raise ValueError(f"closed_loop.trend_mean must be two finite values (offset, slope "
                             f"deviation), got {self.trend_mean!r}")
        object.__setattr__(self, "trend_mean", trend_mean)
        check_choice(self.trend_select, TREND_SELECTIONS, name="closed_loop.trend_select")
        if not 0 <= self.trend_shared < 1:
            raise ValueError(f"closed_loop.trend_shared must be in [0, 1), got "
                             f"{self.trend_shared!r}")
        controls = (self.controls,) if isinstance(self.controls, str) else tuple(self.controls)
        for c in controls:
            check_choice(c, CONTROLS, name="closed_loop.controls")
        object.__setattr__(self, "controls", controls)
        for name in ("fit_length_scales", "fit_kernel_sds", "fit_noise_factors"):
            values = tuple(getattr(self, name))
            if not values:
                raise ValueError(f"closed_loop.{name} is empty; expected candidate values")
            for v in values:
                check_positive(v, name=f"closed_loop.{name}")
            object.__setattr__(self, name, values)

    @property
    def prior_differs(self) -> bool:
        """Whether the belief before any sample differs from the prior map: the (exact)
        belief's trend has a non-zero prior mean (``trend_mean``)."""
        return bool(self.trend and self.belief == "exact" and any(self.trend_mean))

    def noise_of(self, n_sensors: int) -> tuple[float, ...]:
        """The relative noise std of each of ``n_sensors`` sensors."""
        if len(self.noise) == 1:
            return self.noise * n_sensors
        if len(self.noise) != n_sensors:
            raise ValueError(f"closed_loop.noise has {len(self.noise)} values; expected 1 or "
                             f"{n_sensors} (one per sensor)")
        return self.noise

    def boundaries(self, T: int) -> list[int]:
        """Round boundaries ``t_0 = 0 < t_1 < ... < t_R = T`` (``t_r = round(r T / R)``)."""
        if self.rounds > T - 1:
            raise ValueError(f"closed_loop.rounds={self.rounds} needs T >= {self.rounds + 1}, "
                             f"got T={T}")
        return [round(r * T / self.rounds) for r in range(self.rounds + 1)]
