"""Closed-loop missions: measure, update the belief, replan the rest (receding horizon, SPEC 10).

The horizon ``t = 0 .. T-1`` is cut into ``R`` rounds at ``t_r = round(r T / R)``. Round ``r``:

1. plans the remaining steps ``t_r .. T-1`` and the remaining samples ``n - used`` with the
   chosen method on the belief's planning maps, from the agents' current states, warm-started
   from the previous round's plan (its parameters and logits from ``t_r`` on). The coverage
   terms cover the whole mission: the executed part ``t < t_r`` enters every statistic as fixed
   sums (:class:`~ergosense.core.problem.PastStatistics`), ``c = (R + R_past) / (W + W_past)``,
   so the mission, not the round, is optimised;
2. executes its steps ``t_r .. t_{r+1} - 1`` (positions and the samples planned there; at least
   as many samples as keep the rest feasible, ``n_rem - capacity(t_{r+1} .. T-1)``, topped up
   from the plan's best remaining relaxed decisions, else its earliest free slots);
3. measures (:mod:`.measurement`) and updates the belief (:mod:`.belief`).

The last round's plan covers exactly its own steps, so the mission takes exactly
``n = round(b M T)`` samples; rounds are disjoint in time, so one sensor per agent and time and
the sensor masks hold across rounds. Everything is batched: all elements (setups x budgets, any
team sizes) go through every round together, and the belief update is one batched regression.
``R = 1`` is the offline plan on the prior.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from ..core.basis import pooled_outer_sum
from ..core.evaluate import evaluate
from ..core.problem import PastStatistics, Problem
from ..core.solver import SolverSettings
from ..core.validation import (
    check_choice,
    check_instance,
    check_integer,
    check_maps,
    check_seeds,
)
from ..methods import Plan, solve
from ..sampling.projection import project_one, project_one_shared
from .belief import MapBelief, relative_rmse
from .measurement import Observations, concat, measure, noise_field, prior_observations
from .settings import MissionSettings


@dataclass
class RoundRecord:
    """What one round did, per element: metrics after it, ``(E, N)`` or ``(E,)`` arrays."""

    round: int
    start: int
    end: int
    metric: np.ndarray          # (E, N) each sensor's executed samples vs its TRUE map
    n_samples: np.ndarray       # (E, N) executed samples per sensor so far
    combined: np.ndarray        # (E,) executed trajectory vs the true combined map
    max_excursion: np.ndarray   # (E,)
    belief_rmse: np.ndarray     # (E, N) relative to the scale
    posterior_sd: np.ndarray    # (E, N) relative to the scale
    wall_s: float               # the whole round: plan, execute, measure, belief, evaluate
    plan_s: float               # of it, obtaining the round's plan
    hyperparameters: dict = field(default_factory=dict)  # (E, N) each, after the round's fit


@dataclass
class Mission:
    """A whole mission per element.

    Attributes:
        positions: ``(E, M, T, 2)`` executed positions; samples: ``(E, M, T, N)`` executed.
        rounds: one :class:`RoundRecord` per round.
        boundaries: ``t_0 .. t_R``.
        belief_mean, belief_sd: ``(R, E, N, G1, G2)`` float32, the belief after each round.
        plan: the last round's :class:`~ergosense.methods.Plan` (its record).
        first_plan: round 0's plan (over the whole horizon: the offline plan of the same
            planning maps, see :func:`run_mission`'s ``first_round``).
        prior_rmse: ``(E, N)`` the prior map's RMSE against the truth, relative to the scale.
        initial_belief: ``(mean, sd)``, each ``(E, N, G1, G2)`` float64, the belief before the
            mission's samples (what :func:`run_mission`'s ``initial_belief`` takes).
    """

    positions: torch.Tensor
    samples: torch.Tensor
    rounds: list[RoundRecord]
    boundaries: list[int]
    belief_mean: np.ndarray
    belief_sd: np.ndarray
    plan: Plan
    first_plan: Plan | None = None
    prior_rmse: np.ndarray | None = None
    initial_belief: tuple[torch.Tensor, torch.Tensor] | None = None


PLAN_ON = ("belief", "prior", "prior_map", "truth")


def past_statistics(problem: Problem, positions: torch.Tensor,
                    samples: torch.Tensor) -> PastStatistics:
    """Executed sums over ``positions`` ``(E, M, t, 2)`` and binary ``samples`` ``(E, M, t, N)``
    (channels: the N sensors, then the plain trajectory on real agents)."""
    E, M, t, N = samples.shape
    real = problem.agent_mask.to(problem.dtype)[:, :, None, None].expand(E, M, t, 1)
    w = torch.cat([samples.to(problem.dtype) * real, real], dim=-1)  # (E, M, t, N + 1)
    w = w.permute(0, 3, 1, 2).reshape(E, N + 1, M * t)
    x = positions.to(problem.dtype).reshape(E, M * t, 2)
    with torch.no_grad():
        raw = pooled_outer_sum(x[..., 0], x[..., 1], w, problem.basis.K, problem.domain.lengths)
    return PastStatistics(raw, w.sum(-1))


def _tail(plan: Plan | None, shift: int):
    """A warm start from ``plan``'s parameters and logits from step ``shift`` on."""
    if plan is None or plan.parameters is None:
        return None
    out = {"parameters": plan.parameters[:, :, shift:]}
    if plan.logits is not None:
        out["logits"] = plan.logits[:, :, shift:]
    return out


def _capacity(problem: Problem, steps: int) -> torch.Tensor:
    """How many samples ``steps`` time steps can hold, ``(E,)``."""
    if problem.one_sensor_at_a_time:
        return problem.team_sizes * steps
    onboard = problem.onboard
    return onboard.sum(dim=(1, 2)) * steps


def _top_up(samples: torch.Tensor, need: torch.Tensor, scores, problem: Problem):
    """Add ``need[e]`` samples to ``samples`` ``(E, M, t, N)`` at free onboard slots, highest
    ``scores`` first (earliest slots where no scores, and among equal scores), by the sample
    projection's own slot rule (:func:`~ergosense.sampling.projection.project_one`, or
    ``project_one_shared`` without one sensor at a time) on the free slots."""
    E, M, t, N = samples.shape
    onboard = problem.onboard[:, :, None, :]
    free = onboard.expand(E, M, t, N) & ~samples
    if problem.one_sensor_at_a_time:
        free = free & ~samples.any(-1, keepdim=True)
    order = (torch.zeros(E, M, t, N, dtype=torch.float64) if scores is None
             else scores.detach().to(torch.float64).cpu())
    # earliest first among equal scores: a tiny time penalty
    order = order - 1e-9 * torch.arange(t, dtype=torch.float64)[None, None, :, None]
    project = project_one if problem.one_sensor_at_a_time else project_one_shared
    out = samples.clone()
    for e in torch.nonzero(need > 0).flatten().tolist():
        slots = free[e].any(-1) if problem.one_sensor_at_a_time else free[e]
        n = min(int(need[e]), int(slots.sum()))
        if n == 0:
            continue
        score = torch.where(free[e], order[e], -torch.inf).numpy()
        out[e] |= torch.from_numpy(project(score, n, None)).to(out.device)
    return out


def _shifted(plan: Plan, steps: int) -> Plan:
    """``plan`` from its step ``steps`` on (what is left of it after a round)."""
    def cut(t):
        return None if t is None else t[:, :, steps:]
    return replace(plan, positions=cut(plan.positions), samples=cut(plan.samples),
                   relaxed=cut(plan.relaxed), parameters=cut(plan.parameters),
                   logits=cut(plan.logits))


def _keep_better(full: Problem, past_positions, past_samples, new: Plan, incumbent: Plan
                 ) -> Plan:
    """Per element, the better of the round's new plan and the rest of the previous round's
    (the incumbent), by the whole mission's mean per-sensor ergodic metric on the round's
    planning maps (``full``: the whole horizon on those maps; the executed part
    ``past_positions`` ``(E, M, t, 2)`` / ``past_samples`` ``(E, M, t, N)`` is common to both).
    Replanning then never makes the mission worse by the planner's own measure: on maps that
    did not change it keeps a plan unless the new one is better."""
    def score(plan):
        x = torch.cat([past_positions, plan.positions.to(past_positions.dtype)], dim=2)
        z = torch.cat([past_samples, plan.samples], dim=2)
        return torch.as_tensor(evaluate(full, x, z).metric.mean(-1))

    keep = score(incumbent) < score(new)  # (E,)
    if not bool(keep.any()):
        return new

    def pick(a, b):
        if a is None or b is None or a.shape != b.shape:
            return a
        k = keep.to(a.device).reshape(-1, *([1] * (a.ndim - 1)))
        return torch.where(k, b, a)

    return replace(new, positions=pick(new.positions, incumbent.positions),
                   samples=pick(new.samples, incumbent.samples),
                   relaxed=pick(new.relaxed, incumbent.relaxed),
                   parameters=pick(new.parameters, incumbent.parameters),
                   logits=pick(new.logits, incumbent.logits))


def _states_at(plan: Plan, sub: Problem, step: int) -> torch.Tensor:
    """The agents' states ``(E, M, D)`` at sub-problem step ``step`` of ``plan``."""
    if plan.parameters is not None:
        with torch.no_grad():
            return sub.dynamics.rollout(sub.start_states, plan.parameters.to(sub.dtype),
                                        sub.dt)[:, :, step]
    states = sub.start_states.clone()  # a geometric path: positions, other components kept
    states[..., :2] = plan.positions[:, :, step]
    return states


def run_mission(problem: Problem, true_maps, prior_maps, method: str,
                settings: SolverSettings, mission: MissionSettings, *, seed: int,
                setup_ids, element_setup, polish_iterations=None, callbacks=(),
                first_round=None, plan_on: str = "belief", learn: bool = True,
                initial_belief=None) -> Mission:
    """Run a mission for every element of ``problem`` (module docstring).

    Args:
        problem: the elements (setups x budgets), its maps the PRIOR maps, budgets set.
        true_maps, prior_maps: ``(E, N, G1, G2)`` per element (the elements of one setup share
            them).
        method: a registered method; settings: its solver settings (first round).
        seed, setup_ids, element_setup: the config seed, the cell's setup ids ``(S,)`` and each
            element's setup index ``(E,)``, for the seeded measurement noise.
        first_round: ``(problem, settings) -> Plan``, round 0's plan in place of ``solve`` (e.g.
            from a cache: round 0 depends neither on ``R`` nor on the replanning settings, so
            missions that differ only in those share it); ``None``: solve it.
        plan_on: what every round plans on: ``belief`` (the closed loop: the belief's planning
            maps, :meth:`MapBelief.planning_maps`), ``prior`` (the belief held at what it is
            before the mission's samples: re-optimisation without learning, the
            ``replan_prior`` control; its round 0 is the closed loop's), ``prior_map`` (the
            prior map itself: with ``R = 1`` the offline plan on the prior) or ``truth`` (the
            true maps, the ``oracle`` control; with ``R = 1`` the offline plan on the truth).
            The belief before any sample is the prior map itself unless its trend has a
            non-zero prior mean (:attr:`MissionSettings.prior_differs`; ``closed_loop.trend_mean``,
            e.g. the default's flattened prior); round 0 of ``belief`` and ``prior`` then plans
            on it.
        learn: update the belief after every round (``False``: its rows are NaN; the controls
            do not need it).
        initial_belief: the belief before the mission's samples, ``(mean, sd)`` (another
            mission's :attr:`Mission.initial_belief` on the same elements, prior, noise and
            belief settings: the missions of one cell share it); ``None``: computed here.
    """
    check_choice(plan_on, PLAN_ON, name="plan_on")
    check_instance(problem, Problem, name="problem", what="an ergosense Problem (make_problem)")
    check_instance(mission, MissionSettings, name="mission",
                   what="a MissionSettings (ergosense.mission.MissionSettings(...))")
    seed = check_integer(seed, name="seed", minimum=0)
    E, M, T, N = problem.n_setups, problem.max_agents, problem.T, problem.n_objectives
    shapes = {}
    for name, maps in (("true_maps", true_maps), ("prior_maps", prior_maps)):
        shape = shapes[name] = check_maps(maps, name=name).shape
        if len(shape) != 4 or shape[:2] != (E, N):
            raise ValueError(f"{name} must have shape ({E}, {N}, G1, G2) (the problem's elements "
                             f"and sensors), got {shape}")
    if shapes["true_maps"] != shapes["prior_maps"]:
        raise ValueError(f"true_maps {shapes['true_maps']} and prior_maps {shapes['prior_maps']} "
                         "must have the same shape (the same grid, co-registered)")
    setup_ids = check_seeds(setup_ids, len(np.asarray(setup_ids).reshape(-1)), "setup_ids")
    element_setup = np.asarray(element_setup)
    if element_setup.shape != (E,) or not np.issubdtype(element_setup.dtype, np.integer):
        raise ValueError(f"element_setup must be {E} integers (one setup index per element), "
                         f"got shape {element_setup.shape} and dtype {element_setup.dtype}")
    if E and (element_setup.min() < 0 or element_setup.max() >= len(setup_ids)):
        raise ValueError(f"element_setup must index the {len(setup_ids)} setup_ids (0 to "
                         f"{len(setup_ids) - 1}), got values {element_setup.min()} to "
                         f"{element_setup.max()}")
    lengths = problem.domain.lengths
    bounds = mission.boundaries(T)
    true_t = torch.as_tensor(np.asarray(true_maps), dtype=torch.float64)
    prior_t = torch.as_tensor(np.asarray(prior_maps), dtype=torch.float64)
    scale = prior_t.amax(dim=(-2, -1))  # (E, N)
    noise = torch.as_tensor(mission.noise_of(N), dtype=torch.float64)
    eps_setup = noise_field(seed, setup_ids, M, T, N)  # (S, M, T, N)
    eps = torch.as_tensor(eps_setup[np.asarray(element_setup)])
    belief = MapBelief(prior_t, scale, noise, mission, lengths, rounds=mission.rounds)
    prior_rmse = relative_rmse(prior_t, true_t, scale).numpy()
    known = Observations(torch.zeros(E * N, 0, 2, dtype=torch.float64),
                         torch.zeros(E * N, 0, dtype=torch.float64),
                         torch.zeros(E * N, 0, dtype=torch.bool))
    if mission.prior_samples:
        known = prior_observations(seed, setup_ids, element_setup, mission.prior_samples,
                                   true_t, scale, noise, lengths)
    def informed() -> bool:  # whether the belief is no longer the prior map itself
        return bool(known.mask.any()) or mission.prior_differs

    if initial_belief is None:
        initial_belief = (belief.posterior(known) if informed()
                          else (prior_t.clone(), belief.prior_sd()))
    mean, sd = initial_belief
    held = (mean, sd, informed())  # the belief before the mission's samples (plan_on="prior")
    truth_problem = problem.with_maps(true_t.numpy())
    positions = problem.starts[:, :, None, :].expand(E, M, T, 2).clone()
    samples = torch.zeros(E, M, T, N, dtype=torch.bool, device=problem.device)
    states = problem.start_states
    total = problem.n_samples.clone()
    records, means, sds = [], [], []
    plan = incumbent = None
    for r in range(mission.rounds):
        t_start = time.perf_counter()
        t0, t1 = bounds[r], bounds[r + 1]
        used = samples[:, :, :t0].sum(dim=(1, 2, 3))
        if plan_on == "truth":
            planning = true_t.numpy()
        elif plan_on == "prior_map":
            planning = prior_t.numpy()
        else:
            m, s, known_more = (mean, sd, informed()) if plan_on == "belief" else held
            planning = (belief.planning_maps(m, s, r).numpy() if known_more or mission.map != "mean"
                        else prior_t.numpy())  # the belief is the prior map: plan on it as is
        sub = replace(problem.with_maps(planning), T=T - t0, start_states=states)
        if t0 > 0:
            sub = replace(sub, past=past_statistics(problem, positions[:, :, :t0],
                                                    samples[:, :, :t0]),
                          seeds=_round_seeds(problem.seeds, r))
        sub = sub.with_counts((total - used).cpu().numpy())
        rs = settings if r == 0 or mission.replan_iterations is None else replace(
            settings, iterations=mission.replan_iterations)
        init = _tail(plan, t0 - bounds[r - 1]) if r > 0 else None
        t_plan = time.perf_counter()
        plan = (first_round(sub, rs) if r == 0 and first_round is not None else
                solve(sub, method, rs, polish_iterations=polish_iterations, callbacks=callbacks,
                      init=init))
        if r > 0 and mission.keep_incumbent and incumbent is not None:
            plan = _keep_better(problem.with_maps(planning), positions[:, :, :t0],
                                samples[:, :, :t0], plan, incumbent)
        plan_s = time.perf_counter() - t_plan
        if r == 0:
            first_plan = plan
        steps = t1 - t0
        taken = plan.samples[:, :, :steps] & problem.agent_mask[:, :, None, None]
        need = (sub.n_samples - _capacity(sub, T - t1)) - taken.sum(dim=(1, 2, 3))
        incumbent = _shifted(plan, steps)
        if bool((need > 0).any()):
            scores = None if plan.relaxed is None else plan.relaxed[:, :, :steps]
            taken = _top_up(taken, need.clamp_min(0), scores, sub)
            incumbent = None  # its remaining samples no longer match the remaining budget
        last = T if r == mission.rounds - 1 else t1 + 1
        positions[:, :, t0:last] = plan.positions[:, :, :last - t0]
        samples[:, :, t0:t1] = taken
        if r < mission.rounds - 1:
            states = _states_at(plan, sub, steps)
        new = measure(positions[:, :, t0:t1], taken, true_t, scale, noise, eps[:, :, t0:t1],
                      lengths)
        known = concat(known, new)
        ev = evaluate(truth_problem, positions[:, :, :t1], samples[:, :, :t1])
        if learn:
            mean, sd = belief.posterior(known)
            rmse, mean_sd = belief.errors(mean, sd, true_t)
        else:
            rmse = mean_sd = torch.full((E, N), torch.nan, dtype=torch.float64)
        records.append(RoundRecord(
            round=r, start=t0, end=t1, metric=ev.metric, n_samples=ev.n_samples,
            combined=ev.combined, max_excursion=ev.max_excursion,
            belief_rmse=rmse.numpy(), posterior_sd=mean_sd.numpy(),
            wall_s=time.perf_counter() - t_start, plan_s=plan_s,
            hyperparameters=belief.hyperparameters() if learn else {}))
        means.append(mean.to(torch.float32).numpy())
        sds.append(sd.to(torch.float32).numpy())
    return Mission(positions, samples, records, bounds, np.stack(means), np.stack(sds), plan,
                   first_plan, prior_rmse, initial_belief)


def _round_seeds(seeds: torch.Tensor, r: int) -> torch.Tensor:
    """Per-element seeds of round ``r`` (round 0: the problem's own; the draws of later rounds,
    e.g. the heuristic's, differ from the first round's)."""
    mixed = [int(np.random.SeedSequence([int(s), r]).generate_state(1)[0] >> 1)
             for s in seeds.tolist()]
    return torch.as_tensor(mixed, dtype=seeds.dtype, device=seeds.device)
