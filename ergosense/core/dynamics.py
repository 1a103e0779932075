"""Agent dynamics: a small protocol, a registry, and the built-in models (SPEC 3).

A dynamics model maps free control *parameters* ``v`` (what the optimiser updates) to bounded
*controls* ``u`` and rolls them out from each agent's start state:

    u_t = controls(v_t),                     |u_t| within the model's bounds for every v,
    q_{t+1} = q_t + f(q_t, u_t) dt,          t = 0 .. T-2,

with ``q_0`` the agent's start state. The ergodic statistics see the positions, the first two
state components. Shapes (batch-major): start states ``(S, M, D)``, parameters and controls
``(S, M, T-1, C)``, states ``(S, M, T, D)``, positions ``(S, M, T, 2)``.
The single integrator's states are stored time-innermost (the strides of a contiguous ``(S, M,
D, T)``, :func:`_prepend`; the other built-ins join such positions with their other state
components along the last axis, a batch-major copy); only the memory order differs, never the
shapes or values.

To add a robot, subclass :class:`Dynamics` (``state_dim``, ``control_dim``, ``controls``,
``rollout``, optionally ``initial_states``, ``effort`` and the polish pass's scales
``polish_lr_scale`` and ``polish_boundary_scale``) and :func:`register_dynamics` it; a problem
built with ``make_problem(..., dynamics="<name>")`` then uses it everywhere. Its
constructor receives the limits it names among :data:`LIMITS` (``u_max``, ``omega_max``).

Built in:

- ``single_integrator``: ``f = u``, ``u = u_max v / sqrt(1 + |v|^2)`` (``|u| < u_max``).
- ``double_integrator``: state ``(x, xdot)``, ``f = (xdot, u)`` with the same bounded
  acceleration, starting at rest (semi-implicit Euler).
- ``unicycle`` (differential drive): state ``(x1, x2, theta)``, controls ``(s, omega)`` with
  ``s = u_max tanh(v_1)`` and ``omega = omega_max tanh(v_2)`` (``|s| <= u_max``, ``|omega| <=
  omega_max`` exactly), ``x1 += s cos(theta) dt``, ``x2 += s sin(theta) dt``, ``theta += omega
  dt``; the start heading is drawn per setup and agent from the setup's seed. Its polish pass
  takes smaller steps and a stronger boundary penalty (:class:`Unicycle`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence

import numpy as np
import torch

from .validation import check_positive

LIMITS = ("u_max", "omega_max")


def bounded_controls(v: torch.Tensor, u_max: float, dim: int = -1) -> torch.Tensor:
    """``u = u_max v / sqrt(1 + |v|^2)``, the norm over the control axis ``dim``; ``v`` and
    ``u`` of shape ``(S, M, T-1, C)`` (or with the control axis elsewhere, ``dim``)."""
    # |v|^2 as a sum of per-component squares: a reduction over the length-2 control axis is
    # slow (benchmarks/README.md)
    sq = v.select(dim, 0) * v.select(dim, 0)
    for d in range(1, v.shape[dim]):
        sq = torch.addcmul(sq, v.select(dim, d), v.select(dim, d))
    return v * (u_max * torch.rsqrt(1.0 + sq)).unsqueeze(dim)


def _prepend(start: torch.Tensor, steps: torch.Tensor) -> torch.Tensor:
    """``[q_0, q_0 + cumsum(steps)]`` along time: start ``(S, M, D)``, steps ``(S, M, D, T-1)``
    (time last).

    The result ``(S, M, T, D)`` is stored time-innermost (the strides of a contiguous ``(S, M,
    D, T)``), like the solver's control parameters (``Objective.laid_out``): what reads the
    positions then runs along time (``benchmarks/README.md``). Steps computed in the time-last
    shape are stored time-innermost too, so the prefix sum runs along contiguous memory (the
    compiler lays out a computed tensor by its shape, whatever view of it is summed)."""
    q0 = start.unsqueeze(-1)  # (S, M, D, 1)
    return torch.cat([q0, q0 + steps.cumsum(-1)], dim=-1).transpose(2, 3)


class Dynamics:
    """The protocol every dynamics model follows (subclass it; see the module docstring).

    Attributes:
        state_dim: ``D``, the length of a state; positions are ``state[..., :2]``.
        control_dim: ``C``, the length of a control (and of its free parameter).
        u_max: the speed (or acceleration) bound the model enforces.
        polish_boundary_scale: the polish pass's boundary weight as a multiple of
            ``objective.boundary_weight`` (:func:`ergosense.core.optimise.polish`;
            ``ObjectiveSettings.polish_boundary_scale`` overrides it). 1 for the integrators.
    """

    state_dim: int = 2
    control_dim: int = 2
    polish_boundary_scale: float = 1.0

    def __init__(self, u_max: float = 0.5):
        self.u_max = check_positive(u_max, name="u_max")

    def initial_states(self, starts: torch.Tensor, seeds: Sequence[int]) -> torch.Tensor:
        """Start states ``(S, M, D)`` from start positions ``(S, M, 2)`` and per-setup seeds.

        Default: the position followed by zeros (at rest).
        """
        S, M, _ = starts.shape
        rest = starts.new_zeros(S, M, self.state_dim - 2)
        return torch.cat([starts, rest], dim=-1)

    def controls(self, v: torch.Tensor) -> torch.Tensor:
        """Bounded controls ``(S, M, T-1, C)`` of free parameters ``v`` ``(S, M, T-1, C)``."""
        raise NotImplementedError

    def rollout(self, start: torch.Tensor, v: torch.Tensor, dt: float) -> torch.Tensor:
        """States ``(S, M, T, D)`` from start states ``(S, M, D)`` and parameters ``v``."""
        raise NotImplementedError

    def effort(self, u: torch.Tensor) -> torch.Tensor:
        """Normalised control effort per step ``(S, M, T-1)``: ``|u|^2 / u_max^2``."""
        return (u * u).sum(-1) / self.u_max**2

    def polish_lr_scale(self, T: int, dt: float) -> float:
        """The polish pass's learning rate as a multiple of the solver's ``lr`` on a horizon of
        ``T`` steps of length ``dt`` (:func:`ergosense.core.optimise.polish`;
        ``SolverSettings.polish_lr_scale`` overrides it). 1 for the integrators."""
        return 1.0

    def __repr__(self) -> str:
        limits = ", ".join(f"{k}={getattr(self, k)}" for k in LIMITS if hasattr(self, k))
        return f"{type(self).__name__}({limits})"


class SingleIntegrator(Dynamics):
    """``f(q, u) = u``: positions are the running sum of bounded velocities."""

    def controls(self, v):
        return bounded_controls(v, self.u_max)

    def rollout(self, start, v, dt):
        # the controls of the time-last view of v (the same numbers as controls(v)): computed
        # time-innermost, so are the steps and their prefix sum
        return _prepend(start, bounded_controls(v.transpose(2, 3), self.u_max, dim=2) * dt)


class DoubleIntegrator(Dynamics):
    """``q = (x, xdot)``, ``f(q, u) = (xdot, u)``: bounded accelerations, starting at rest.

    Semi-implicit Euler: ``xdot_{t+1} = xdot_t + u_t dt``, ``x_{t+1} = x_t + xdot_{t+1} dt``.
    """

    state_dim = 4

    def controls(self, v):
        return bounded_controls(v, self.u_max)

    def rollout(self, start, v, dt):
        vel = (self.controls(v) * dt).cumsum(2)
        vel = vel + start[..., 2:].unsqueeze(2)  # + 0 exactly when starting at rest
        pos = _prepend(start[..., :2], (vel * dt).transpose(2, 3))
        velocities = torch.cat([start[..., 2:].unsqueeze(2), vel], dim=2)
        return torch.cat([pos, velocities], dim=-1)


class Unicycle(Dynamics):
    """Differential drive: state ``(x1, x2, theta)``, controls ``(s, omega)`` (module docstring).

    ``theta_t = theta_0 + sum_{tau < t} omega_tau dt``, ``x_{t+1} = x_t + s_t (cos theta_t,
    sin theta_t) dt``, so every step has length ``|s_t| dt <= u_max dt`` and turns by at most
    ``omega_max dt``. Start headings: uniform in ``[-pi, pi)`` from
    ``numpy.random.default_rng([*seed, 4])``, one per agent in order (padding a team does not
    change its agents' headings).

    The polish pass (:func:`ergosense.core.optimise.polish`) starts from a converged plan with
    fresh Adam moments, and Adam's first steps move every parameter by about the learning rate
    whatever its gradient. Through the heading, the running sum of the turn rates, a change
    ``delta`` of every turn parameter turns the heading at step ``t`` by up to ``delta omega_max
    dt t`` and moves the position there by up to about ``u_max omega_max delta dt^2 t^2 / 2``,
    against an integrator's ``u_max delta dt t``: at the solver's ``lr`` the polish steps throw
    the plan around and out of the domain. So the polish pass of a unicycle

    - steps at ``lr * min(1, polish_turn / (omega_max dt (T - 1)))`` (:meth:`polish_lr_scale`):
      ``omega_max dt (T - 1)`` is the largest heading change over the horizon per unit change
      of every turn parameter, so a polish step then turns the last heading by at most
      ``polish_turn lr`` (``2 pi lr``, 0.31 rad at ``lr = 0.05``; the scale is 0.21 at the
      defaults ``T = 100``, ``dt = 0.1``, ``omega_max = 3``, and 0.36 at ``T = 60``);
    - weights the boundary penalty ``polish_boundary_scale = 3`` times ``boundary_weight``: the
      polish is short and starts from the joint solve's plan, whose excursion it has to pull in
      with those smaller steps.

    Both measured on the default problem (README, controls and dynamics).
    """

    state_dim = 3
    polish_turn: float = 2 * math.pi
    polish_boundary_scale: float = 3.0

    def __init__(self, u_max: float = 0.5, omega_max: float = 3.0):
        super().__init__(u_max)
        self.omega_max = check_positive(omega_max, name="omega_max")

    def initial_states(self, starts, seeds):
        S, M, _ = starts.shape
        heading = np.stack([
            np.random.default_rng([*np.atleast_1d(s).astype(int).tolist(), 4]).uniform(
                -math.pi, math.pi, size=M)
            for s in seeds
        ]) if S else np.zeros((0, M))
        theta = torch.as_tensor(heading, dtype=starts.dtype, device=starts.device)
        return torch.cat([starts, theta.unsqueeze(-1)], dim=-1)

    def controls(self, v):
        limits = torch.tensor([self.u_max, self.omega_max], dtype=v.dtype, device=v.device)
        return torch.tanh(v) * limits

    def rollout(self, start, v, dt):
        u = self.controls(v)
        speed, turn = u[..., 0], u[..., 1]
        theta = torch.cat([start[..., 2:3], start[..., 2:3] + (turn * dt).cumsum(2)], dim=2)
        heading = theta[..., :-1]  # the heading each step starts with
        steps = torch.stack([speed * torch.cos(heading), speed * torch.sin(heading)], -1) * dt
        return torch.cat([_prepend(start[..., :2], steps.transpose(2, 3)), theta.unsqueeze(-1)],
                         dim=-1)

    def effort(self, u):
        return (u[..., 0] / self.u_max) ** 2 + (u[..., 1] / self.omega_max) ** 2

    def polish_lr_scale(self, T, dt):
        """``min(1, polish_turn / (omega_max dt (T - 1)))`` (class docstring)."""
        return min(1.0, self.polish_turn / (self.omega_max * dt * (T - 1)))


_REGISTRY: dict[str, Callable[..., Dynamics]] = {}


def register_dynamics(name: str, factory: Callable[..., Dynamics] | None = None):
    """Register a dynamics class (or factory) under ``name``; usable as a decorator.

    ``factory(**limits)`` receives the keywords of :data:`LIMITS` that its signature names.
    Registering a name twice replaces the first entry.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"dynamics name must be a non-empty string, got {name!r}")

    def add(f):
        if not callable(f):
            raise TypeError(f"dynamics {name!r}: expected a class or factory, got {f!r}")
        _REGISTRY[name] = f
        return f

    return add if factory is None else add(factory)


def dynamics_names() -> list[str]:
    """The registered dynamics names, sorted."""
    return sorted(_REGISTRY)


def make_dynamics(dynamics: str | Dynamics = "single_integrator", **limits) -> Dynamics:
    """A dynamics instance: ``dynamics`` itself if it is one, else the registered ``name``
    built with the limits its constructor names (``u_max``, ``omega_max``)."""
    if not isinstance(dynamics, str):
        missing = [a for a in ("controls", "rollout", "initial_states") if not hasattr(dynamics, a)]
        if missing:
            raise TypeError(f"dynamics {dynamics!r} lacks {missing}; expected a Dynamics")
        return dynamics
    if not isinstance(dynamics, str) or dynamics not in _REGISTRY:
        raise ValueError(f"unknown dynamics {dynamics!r}; expected one of {dynamics_names()}")
    factory = _REGISTRY[dynamics]
    try:
        params = list(inspect.signature(factory).parameters.values())
    except (TypeError, ValueError):  # no introspectable signature: pass every limit
        params = None
    if params is None or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        kwargs = limits
    else:
        kwargs = {k: v for k, v in limits.items() if k in {p.name for p in params}}
    return factory(**kwargs)


register_dynamics("single_integrator", SingleIntegrator)
register_dynamics("double_integrator", DoubleIntegrator)
register_dynamics("unicycle", Unicycle)
