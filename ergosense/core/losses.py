"""The solver's objectives as functions of the parameters: plain ergodic, MO-SS-E, polish.

An :class:`Objective` is what :func:`~ergosense.core.step.step` minimises:
``objective(params, iteration) -> (loss (S,), terms)``. It holds a static :class:`LossSpec`
(the kind, the weights, the horizon: what a compiled graph bakes in), the dynamics model and an
:class:`~ergosense.core.objective.ObjectiveData` of tensors (what a compiled graph takes as
inputs). The eager solver calls it as it is; the compiled driver rebuilds it inside the graph
around the graph's inputs (:meth:`Objective.with_data`), so both run the same formulas.

Parameters: ``v`` ``(S, M, T-1, C)`` the free control parameters (every kind) and ``z``
``(S, N + 1, M, T)`` the channels-first sensing logits (MO-SS-E).

- ``plain``: ``Phi(c(1), xi') + boundary + control`` (:func:`~ergosense.core.objective.
  plain_terms`);
- ``mosse``: J (SPEC 5; :func:`~ergosense.core.objective.mosse_terms`), its decision-entropy
  weight ramped from 0 to ``binarise`` over the iterations;
- ``polish``: ``sum_i Phi(c(samples_i), xi_i) + Phi(c(1), xi') + boundary_weight * boundary``,
  the binary samples fixed (``data.samples``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from .boundary import boundary_penalty
from .objective import (
    ObjectiveData,
    ObjectiveSettings,
    coverage,
    mosse_terms,
    objective_data,
    plain_terms,
)
from .problem import Problem
from .sensing import decisions

KINDS = ("plain", "mosse", "polish")


@dataclass(frozen=True)
class LossSpec:
    """What an objective bakes in (hashable: the compiled graph's key, with the shapes).

    Attributes:
        kind: one of :data:`KINDS`.
        settings: the objective's weights.
        dt: the step length; temperature: of the relaxed decisions.
        exclusive: one sensor at a time; all_open: every sensing option of every agent open.
        ramp_steps: iterations over which the decision-entropy weight ramps up (the default
            of :attr:`Objective.ramp_steps`; a compiled graph takes it as an input instead, so
            one graph serves every iteration count: :attr:`graph_key`).
    """

    kind: str
    settings: ObjectiveSettings
    dt: float
    temperature: float = 1.0
    exclusive: bool = True
    all_open: bool = False
    ramp_steps: int = 1

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def graph_key(self) -> LossSpec:
        """What a compiled graph of this objective bakes in: the spec less ``ramp_steps``, and
        for the trajectory and polish objectives, which take no relaxed decisions, less the
        decisions' ``temperature``, ``exclusive`` and ``all_open`` (one graph, and one
        package, for every scenario)."""
        if self.kind == "mosse":
            return dataclasses.replace(self, ramp_steps=1)
        return dataclasses.replace(self, ramp_steps=1, temperature=1.0, exclusive=True,
                                   all_open=False)


class Objective:
    """``objective(params, iteration) -> (loss (S,), terms)`` (module docstring).

    Args:
        spec: the :class:`LossSpec`.
        dynamics: the agents' dynamics model (its ``rollout`` and ``controls``).
        data: the problem's tensors.
        ramp_steps: the entropy ramp's length, an ``int`` or a 0-d integer tensor (a compiled
            graph's input); default ``spec.ramp_steps``.
    """

    def __init__(self, spec: LossSpec, dynamics, data: ObjectiveData, ramp_steps=None):
        self.spec, self.dynamics, self.data = spec, dynamics, data
        self.ramp_steps = spec.ramp_steps if ramp_steps is None else ramp_steps

    def with_data(self, data: ObjectiveData, ramp_steps=None) -> Objective:
        """The same objective on other tensors of the same shapes, and optionally another ramp
        length (the compiled graph's inputs)."""
        return Objective(self.spec, self.dynamics, data,
                         self.ramp_steps if ramp_steps is None else ramp_steps)

    def laid_out(self, params: dict) -> dict:
        """``params`` with the control parameters ``v`` ``(S, M, T-1, C)`` stored time-innermost
        (the strides of a contiguous ``(S, M, C, T-1)``): the same shapes and values, in the
        memory layout whose loops (the rollout's prefix sums, the boundary, the metric) run
        along time rather than along the length-``C`` control axis (``benchmarks/README.md``).
        Both drivers start from it."""
        v = params.get("v")
        if v is None or v.dim() != 4:
            return params
        return {**params, "v": v.transpose(2, 3).contiguous().transpose(2, 3)}

    def positions(self, v: torch.Tensor) -> torch.Tensor:
        """Positions ``(S, M, T, 2)`` of parameters ``v`` from the start states."""
        return self.dynamics.rollout(self.data.start_states, v, self.spec.dt)[..., :2]

    def decisions(self, z: torch.Tensor) -> torch.Tensor:
        """Relaxed decisions ``(S, M, T, N)`` (a view of channels-first memory) of ``z``."""
        sp = self.spec
        return decisions(z, self.data.opts, self.data.onboard, sp.temperature, sp.exclusive,
                         sp.all_open)

    def __call__(self, params: dict, iteration) -> tuple[torch.Tensor, dict]:
        sp, d = self.spec, self.data
        v = params["v"]
        x = self.positions(v)
        w = sp.settings
        controls = self.dynamics.controls(v) if w.control_weight else None
        if sp.kind == "plain":
            return plain_terms(d, w, self.dynamics, x, controls)
        if sp.kind == "mosse":
            return mosse_terms(d, w, self.dynamics, x, controls, self.decisions(params["z"]),
                               ramp(w.binarise, iteration, self.ramp_steps),
                               exclusive=sp.exclusive)
        lam = d.samples
        per_sensor, combined = coverage(d, x, lam)
        boundary = boundary_penalty(x, d.upper, d.agent_mask)
        loss = per_sensor.sum(-1) + combined + w.boundary_weight * boundary
        return loss, {"coverage": per_sensor.sum(-1), "combined": combined,
                      "boundary": boundary}


def ramp(weight: float, iteration, steps):
    """``weight * min(1, iteration / steps)``: a float for ``int`` arguments, a 0-d tensor
    where either is a tensor (the compiled step's)."""
    if isinstance(iteration, torch.Tensor) or isinstance(steps, torch.Tensor):
        iteration = torch.as_tensor(iteration)
        return weight * torch.clamp(iteration.to(torch.float64) / steps, max=1.0)
    return weight * min(1.0, iteration / steps)


def make_objective(problem: Problem, settings, kind: str, *, targets=None,
                   samples=None) -> Objective:
    """The ``kind`` objective of ``problem`` under solver ``settings`` (a
    :class:`~ergosense.core.solver.SolverSettings`: its ``objective``, ``temperature`` and
    ``iterations``).

    Args:
        targets: ``(S, N)`` per-sensor sample counts of the budget term (``mosse``), or ``None``
            (the team total).
        samples: ``(S, M, T, N)`` the fixed binary samples (``polish``).
    """
    if kind == "polish" and samples is None:
        raise ValueError("the polish objective needs the samples (S, M, T, N)")
    data = objective_data(problem, settings.objective.normalisation,
                          targets=targets if kind == "mosse" else None,
                          samples=None if samples is None else samples.to(problem.dtype))
    spec = LossSpec(kind=kind, settings=settings.objective, dt=float(problem.dt),
                    temperature=float(settings.temperature),
                    exclusive=problem.one_sensor_at_a_time, all_open=bool(data.opts.all()),
                    ramp_steps=max(1, settings.iterations - 1))
    return Objective(spec, problem.dynamics, data)
