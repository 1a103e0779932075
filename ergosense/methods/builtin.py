"""The built-in sample choosers and methods (SPEC 7).

Methods:

- ``uniform`` / ``heuristic`` / ``greedy``: the plain ergodic trajectory on ``xi'`` with evenly
  spaced, map-proportional random, or greedy samples (:mod:`ergosense.sampling`).
- ``mosse_free``: MO-SS-E joint optimisation (SPEC 5; the paper's method), top-``lambda``
  projection with the samples split by ``lambda`` value (the paper's single team budget).
- ``mosse_equal`` / ``mosse_weights``: per-sensor targets ``n / N`` or by ``w*`` in the joint
  problem, top-``lambda`` projection with the same quotas.
- ``mosse_systematic``: per-sensor targets ``n / N``, systematic rounding.
- ``mosse_greedy``: per-sensor targets ``n / N``, greedy selection along the joint trajectory.
- ``mosse_<projection>_polish``: as ``mosse_<projection>``, then the controls re-optimised with
  the chosen samples fixed.
- ``lawnmower``: a boustrophedon sweep at the speed bound, the team splitting the domain into
  strips (:func:`ergosense.paths.lawnmower_paths`), with ``uniform``'s evenly spaced samples and
  sensors in turn.
- ``random``: a seeded random-waypoint path at the speed bound
  (:func:`ergosense.paths.random_waypoint_paths`) with ``n`` samples drawn uniformly over the
  (agent, time) slots, a random onboard sensor each (:func:`ergosense.sampling.random.
  random_samples`).

The two geometric baselines are paths at the speed bound, ``|x_{t+1} - x_t| <= u_max dt``, built
without the problem's dynamics model: for the integrators they are feasible; for a unicycle
their corners ignore the turn-rate bound (they are reference coverage patterns, not plans the
rover could drive).

Every variant except ``mosse_free`` uses per-sensor targets: each sensor's coverage term is blind
to the scale of its own ``lambda_i``, so with only a team total the relaxed optimum can give one
sensor almost all the mass (:func:`ergosense.core.objective.mosse_objective`).
"""

from __future__ import annotations

from ..core.seeding import setup_seed
from ..paths import lawnmower_paths, random_waypoint_paths
from ..sampling.baselines import heuristic_samples, uniform_samples
from ..sampling.greedy import greedy_samples
from ..sampling.projection import project
from ..sampling.random import random_samples
from ..sampling.systematic import systematic
from .registry import MethodSpec, register_method, register_path, register_sampler


def _seeds(problem, settings_seed: int, stream: str) -> list[int]:
    return [setup_seed(settings_seed, int(s), stream) for s in problem.seeds.tolist()]


def _uniform(problem, positions, *, relaxed, allocation, seed):
    return uniform_samples(problem, positions)


def _heuristic(problem, positions, *, relaxed, allocation, seed):
    return heuristic_samples(problem, positions, seed)


def _greedy(problem, positions, *, relaxed, allocation, seed):
    return greedy_samples(problem, positions, allocation)


def _top_lambda(problem, positions, *, relaxed, allocation, seed):
    return project(relaxed, problem.sensor_mask, problem.agent_mask, problem.n_samples,
                   allocation, problem.combine_weights, exclusive=problem.one_sensor_at_a_time)


def _systematic(problem, positions, *, relaxed, allocation, seed):
    return systematic(relaxed, problem.sensor_mask, problem.agent_mask, problem.n_samples,
                      exclusive=problem.one_sensor_at_a_time)


def _random(problem, positions, *, relaxed, allocation, seed):
    return random_samples(problem.sensor_mask, problem.agent_mask, problem.n_samples,
                          _seeds(problem, seed, "random_samples"), T=problem.T,
                          exclusive=problem.one_sensor_at_a_time).to(positions.device)


def _lawnmower(problem, settings):
    return lawnmower_paths(problem.starts, problem.agent_mask, T=problem.T, dt=problem.dt,
                           u_max=problem.u_max, lengths=problem.domain.lengths)


def _random_waypoints(problem, settings):
    return random_waypoint_paths(problem.starts, problem.agent_mask,
                                 _seeds(problem, settings.seed, "waypoints"), T=problem.T,
                                 dt=problem.dt, u_max=problem.u_max,
                                 lengths=problem.domain.lengths)


register_sampler("uniform", _uniform)
register_sampler("heuristic", _heuristic)
register_sampler("greedy", _greedy)
register_sampler("top_lambda", _top_lambda, needs_relaxed=True)
register_sampler("systematic", _systematic, needs_relaxed=True)
register_sampler("random", _random)
register_path("lawnmower", _lawnmower)
register_path("random_waypoint", _random_waypoints)

BUILTIN = {
    "uniform": MethodSpec("plain", "uniform", description="plain ergodic, evenly spaced"),
    "heuristic": MethodSpec("plain", "heuristic", description="plain ergodic, phi-proportional"),
    "greedy": MethodSpec("plain", "greedy", description="plain ergodic, greedy samples"),
}
# MO-SS-E: (samples, allocation, targets) per projection name
_MOSSE = {
    "free": ("top_lambda", "free", None),
    "equal": ("top_lambda", "equal", "equal"),
    "weights": ("top_lambda", "weights", "weights"),
    "systematic": ("systematic", "free", "equal"),
    "greedy": ("greedy", "free", "equal"),
}
for _proj, (_samples, _alloc, _targets) in _MOSSE.items():
    for _polish in (False, True):
        BUILTIN[f"mosse_{_proj}" + ("_polish" if _polish else "")] = MethodSpec(
            "mosse", _samples, _alloc, _targets, _polish,
            description=f"MO-SS-E, {_proj} projection" + (", polished" if _polish else ""))

BUILTIN["lawnmower"] = MethodSpec("lawnmower", "uniform",
                                  description="boustrophedon sweep, evenly spaced samples")
BUILTIN["random"] = MethodSpec("random_waypoint", "random",
                               description="random waypoints, uniformly random samples")

for _name, _spec in BUILTIN.items():
    register_method(_name, _spec)
