"""A cell's closed-loop missions (SPEC 10): the mission of ``closed_loop`` and its controls,
sharing round 0 through the cache."""

from __future__ import annotations

from dataclasses import replace

import pandas as pd

from ..core.problem import Problem
from ..core.solver import SolverSettings
from ..methods import Plan, solve
from ..mission import MissionSettings, run_mission
from .cache import cached
from .config import NEUTRAL_KEYS, cache_key
from .outputs import Cell, mission_rows
from .serialise import plan_from_arrays, plan_to_arrays


class FirstRound:
    """A mission's round-0 plan through the cache (``first_round`` of
    :func:`ergosense.mission.run_mission`): keyed by the whole config but the keys round 0 does
    not depend on, so jobs that differ only in those plan it once. ``planning``: what round 0
    plans on: ``prior`` or ``truth`` (then no ``closed_loop`` key matters: a sweep's missions,
    whatever their rounds, belief or planning mode, and their offline plans share it) or
    ``belief`` (a planning map derived from the belief before any sample: ``ucb``, or the
    prior flattened by the trend's prior mean, ``closed_loop.trend_mean``; only
    ``closed_loop.rounds``, ``closed_loop.replan_iterations`` and ``closed_loop.controls`` do
    not matter).
    ``computed``: this job planned round 0 itself rather than read it."""

    def __init__(self, cfg: dict, method: str, polish_iterations, cache_dir, callbacks,
                 planning: str = "prior"):
        ignored = (("closed_loop",) if planning in ("prior", "truth") else
                   ("closed_loop.rounds", "closed_loop.replan_iterations",
                    "closed_loop.controls"))
        self.key = {**cache_key(cfg, (*NEUTRAL_KEYS, "save_plans", *ignored)),
                    "round0": planning}
        self.method, self.polish_iterations = method, polish_iterations
        self.cache_dir, self.callbacks = cache_dir, callbacks
        self.computed = False

    def __call__(self, problem: Problem, settings: SolverSettings) -> Plan:
        def compute():
            self.computed = True
            return plan_to_arrays(solve(problem, self.method, settings,
                                      polish_iterations=self.polish_iterations,
                                      callbacks=self.callbacks))

        return plan_from_arrays(cached(self.cache_dir, "round0", self.key, compute), self.method,
                          problem)


class _Fixed:
    """A ``first_round`` that returns a plan already made (the offline plans of a mission's
    round 0)."""

    def __init__(self, plan: Plan):
        self.plan = plan

    def __call__(self, problem, settings) -> Plan:
        return self.plan


def mission_cell(cell: Cell, mission: MissionSettings, settings: SolverSettings,
                 polish_iterations, prior_maps, cache_dir, callbacks):
    """A cell's missions and their rows (SPEC 10): the mission of ``closed_loop`` (``mode``
    ``closed_loop``, or ``offline`` with ``R = 1``); with ``R > 1`` also the offline plan on the
    prior (round 0 executed whole, ``offline``) and the controls of ``closed_loop.controls``:
    ``replan_prior`` (R rounds on the belief before any sample, sharing the closed loop's round
    0; the prior map itself unless ``closed_loop.trend_mean`` flattens it), ``oracle`` (R
    rounds on the true maps) and the
    latter's round 0 executed whole (``offline_truth``, the floor). All share the elements, the
    measurement noise and, where they plan on the same maps, round 0. Returns the rows and the
    closed-loop mission."""
    cfg, method = cell.cfg, cell.method
    truth, prior = cell.setups.maps[cell.element_setup], prior_maps[cell.element_setup]
    # round 0 of the closed loop plans on the prior map itself (and is the offline plan)
    on_prior = mission.map == "mean" and not mission.prior_samples and not mission.prior_differs

    initial = None  # the belief before any sample: the same for every mission of the cell

    def run(m, plan_on="belief", learn=True, first_round=None):
        return run_mission(cell.expanded, truth, prior, method, settings, m,
                           seed=int(cfg["seed"]), setup_ids=cell.setups.ids,
                           element_setup=cell.element_setup, polish_iterations=polish_iterations,
                           callbacks=callbacks, first_round=first_round, plan_on=plan_on,
                           learn=learn, initial_belief=initial)

    R = mission.rounds
    round0 = FirstRound(cfg, method, polish_iterations, cache_dir, callbacks,
                        "prior" if on_prior or R == 1 else "belief")
    result = run(mission, "belief" if R > 1 else "prior_map", first_round=round0)
    initial = result.initial_belief
    frames = [mission_rows(cell, result, "offline" if R == 1 else "closed_loop", mission)]
    if R > 1:
        one = replace(mission, rounds=1, map="mean")
        offline = run(one, "prior_map", first_round=_Fixed(result.first_plan) if on_prior
                      else FirstRound(cfg, method, polish_iterations, cache_dir, callbacks,
                                      "prior"))
        frames.append(mission_rows(cell, offline, "offline", one))
        if "replan_prior" in mission.controls:
            frames.append(mission_rows(cell, run(mission, "prior", False, _Fixed(
                result.first_plan)), "replan_prior", mission))
        if "oracle" in mission.controls:
            oracle = run(mission, "truth", False, FirstRound(
                cfg, method, polish_iterations, cache_dir, callbacks, "truth"))
            frames.append(mission_rows(cell, oracle, "oracle", mission))
            frames.append(mission_rows(cell, run(one, "truth", False, _Fixed(
                oracle.first_plan)), "offline_truth", one))
    rows = pd.concat(frames, ignore_index=True)
    rows["round0_cached"] = not round0.computed
    return rows, result
