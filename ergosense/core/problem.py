"""The batched planning problem: setups x agents (padded, masked) x time (SPEC 1-4)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from .basis import Domain, FourierBasis, to_density, warn_aliasing
from .dynamics import Dynamics, make_dynamics
from .sensing import onboard_mask
from .validation import (
    check_budget,
    check_device,
    check_dtype,
    check_in_domain,
    check_maps,
    check_positive,
    check_positive_int,
    check_seeds,
    check_sensor_suite,
)


@dataclass
class PastStatistics:
    """What a mission executed before a problem's first time step (receding horizon, SPEC 10).

    The statistics of the problem's coverage terms are over the whole mission: with ``R`` and
    ``W`` the sums over the planned part, ``c_k = (R_k + raw_k) / (W + totals)`` (SPEC 2).

    Attributes:
        raw: ``(S, N + 1, K, K)`` executed ``sum_{m,t} w[m,t] F_k(x[m,t])`` per channel: the N
            sensors' samples, then the plain trajectory (``w = 1`` on real agents).
        totals: ``(S, N + 1)`` executed ``sum_{m,t} w[m,t]`` per channel (samples taken, agent-
            steps executed).
    """

    raw: torch.Tensor
    totals: torch.Tensor

    def select(self, idx: torch.Tensor) -> PastStatistics:
        return PastStatistics(self.raw.index_select(0, idx), self.totals.index_select(0, idx))


PROBLEM = "an ergosense Problem (from make_problem)"  # what a type check names


@dataclass
class Problem:
    """Everything the engine needs to plan a batch of setups (build one with :func:`make_problem`).

    A batch element ("setup") may also be one setup at one budget, or one setup with one
    candidate weight vector; every element is planned independently of the others. Teams are
    padded to the largest team in the batch, ``M``; padded agents contribute nothing.

    Attributes:
        basis: the ``K x K`` cosine basis on the domain (SPEC 1).
        xi: ``(S, N, K, K)`` coefficients of the N objective maps (SPEC 1).
        xi_combined: ``(S, K, K)`` coefficients of the combined map ``xi'`` (SPEC 6).
        densities: ``(S, N, G1, G2)`` the density-normalised maps (for map look-ups).
        start_states: ``(S, M, D)`` start states of the agents (``D = dynamics.state_dim``; the
            first two components are the start positions; padded agents: anywhere in the domain).
        sensor_mask: ``(S, M, N)`` bool, agent ``m`` carries sensor ``i``.
        agent_mask: ``(S, M)`` bool, agent ``m`` is real.
        budget: ``(S,)`` sensing budget fraction ``b`` in ``(0, 1]``.
        n_samples: ``(S,)`` ``n = round(b * M_real * T)`` measurements for the team (SPEC 4;
            Python's round-half-to-even, at least 1).
        seeds: ``(S,)`` the per-setup seed every random draw of that element uses, so an
            element's result does not depend on what else is in its batch.
        combine_weights: ``(S, N)`` the weights ``w`` of ``xi' = sum_i w_i xi_i``.
        T, dt: time steps per agent and step length.
        u_max: the speed bound (also held by ``dynamics``).
        dynamics: the agents' :class:`~ergosense.core.dynamics.Dynamics` (SPEC 3).
        objective_names: ``N`` names.
        one_sensor_at_a_time: at most one measurement per agent and time (default, paper Sec.
            III); ``False`` lets several onboard sensors measure at once (``n`` then counts
            sensor samples).
        past: what a mission already executed (:class:`PastStatistics`), or ``None``: the
            coverage terms then cover the whole mission (receding horizon).
    """

    basis: FourierBasis
    xi: torch.Tensor
    xi_combined: torch.Tensor
    densities: torch.Tensor
    start_states: torch.Tensor
    sensor_mask: torch.Tensor
    agent_mask: torch.Tensor
    budget: torch.Tensor
    n_samples: torch.Tensor
    seeds: torch.Tensor
    combine_weights: torch.Tensor
    T: int
    dt: float
    u_max: float
    dynamics: Dynamics
    objective_names: tuple[str, ...] = field(default=())
    one_sensor_at_a_time: bool = True
    past: PastStatistics | None = None

    @property
    def starts(self) -> torch.Tensor:
        """``(S, M, 2)`` start positions (the first two start-state components)."""
        return self.start_states[..., :2]

    @property
    def domain(self) -> Domain:
        return self.basis.domain

    @property
    def n_setups(self) -> int:
        return int(self.xi.shape[0])

    @property
    def n_objectives(self) -> int:
        return int(self.xi.shape[1])

    @property
    def max_agents(self) -> int:
        return int(self.agent_mask.shape[1])

    @property
    def team_sizes(self) -> torch.Tensor:
        return self.agent_mask.sum(-1)

    @property
    def onboard(self) -> torch.Tensor:
        """``(S, M, N)`` bool: agent ``m`` is real and carries sensor ``i``."""
        return onboard_mask(self.sensor_mask, self.agent_mask)

    @property
    def dtype(self) -> torch.dtype:
        return self.starts.dtype

    @property
    def device(self) -> torch.device:
        return self.starts.device

    def select(self, index) -> Problem:
        """The sub-batch of elements ``index`` (a slice, list or tensor of setup indices)."""
        idx = torch.as_tensor(np.arange(self.n_setups)[index], device=self.device)
        per_setup = {
            name: getattr(self, name).index_select(0, idx)
            for name in (
                "xi", "xi_combined", "densities", "start_states", "sensor_mask", "agent_mask",
                "budget", "n_samples", "seeds", "combine_weights",
            )
        }
        sub = replace(self, **per_setup,
                      past=None if self.past is None else self.past.select(idx))
        # drop agent columns no element of the sub-batch uses
        m = int(sub.agent_mask.sum(-1).max())
        return replace(
            sub,
            start_states=sub.start_states[:, :m],
            sensor_mask=sub.sensor_mask[:, :m],
            agent_mask=sub.agent_mask[:, :m],
        )

    def with_budget(self, budget) -> Problem:
        """The same problem at budget(s) ``budget`` (scalar or ``(S,)``), ``n`` recomputed."""
        b = budget_array(budget, self.n_setups)
        n = [sample_count(x, int(m), self.T) for x, m in zip(b, self.team_sizes.tolist(),
                                                            strict=True)]
        return replace(
            self,
            budget=torch.as_tensor(b, dtype=self.dtype, device=self.device),
            n_samples=torch.as_tensor(n, dtype=torch.long, device=self.device),
        )

    def with_counts(self, n) -> Problem:
        """The same problem with sample counts ``n`` ``(S,)`` set directly (``n >= 0``; e.g. a
        mission's remaining samples), budgets unchanged."""
        counts = torch.as_tensor(np.asarray(n, dtype=np.int64).reshape(-1), device=self.device)
        if counts.shape != (self.n_setups,) or bool((counts < 0).any()):
            raise ValueError(f"sample counts must be {self.n_setups} integers >= 0, got "
                             f"{counts.tolist()}")
        return replace(self, n_samples=counts)

    def with_maps(self, maps) -> Problem:
        """The same problem scored against other maps ``(S, N, G1, G2)`` (e.g. the true maps of an
        inaccurate prior): ``xi``, densities and ``xi' = sum_i w_i xi_i`` recomputed."""
        arr = check_maps(maps, name="maps", ndim=4)
        if arr.shape[:2] != (self.n_setups, self.n_objectives):
            raise ValueError(
                f"maps must have shape ({self.n_setups}, {self.n_objectives}, G1, G2), "
                f"got {arr.shape}"
            )
        xi = torch.as_tensor(self.basis.map_coefficients(arr), dtype=self.dtype,
                             device=self.device)
        area = self.domain.cell_area(arr.shape[-2:])
        density = to_density(arr, area)
        return replace(
            self, xi=xi,
            densities=torch.as_tensor(density, dtype=self.dtype, device=self.device),
            xi_combined=torch.einsum("sn,snkl->skl", self.combine_weights, xi),
        )

    def with_combined(self, weights) -> Problem:
        """The same problem with ``xi' = sum_i w_i xi_i``; ``weights`` ``(S, N)`` or ``(N,)``."""
        w = torch.as_tensor(np.array(weights, dtype=np.float64), dtype=self.dtype)
        w = _check_weights(w.to(self.device), self.n_setups, self.n_objectives)
        return replace(
            self,
            combine_weights=w,
            xi_combined=torch.einsum("sn,snkl->skl", w, self.xi),
        )


def _check_weights(w: torch.Tensor, S: int, N: int) -> torch.Tensor:
    if w.ndim == 1:
        if w.shape[0] != N:
            raise ValueError(
                f"combine weights must have shape ({S}, {N}) or ({N},), got {tuple(w.shape)}"
            )
        w = w.expand(S, N)
    if tuple(w.shape) != (S, N):
        raise ValueError(
            f"combine weights must have shape ({S}, {N}) or ({N},), got {tuple(w.shape)}"
        )
    bad = ~torch.isfinite(w).all(-1) | (w < 0).any(-1)
    if bool(bad.any()):
        rows = torch.nonzero(bad).flatten().tolist()
        shown = ", ".join(f"{v:g}" for v in w[rows[0]].tolist())
        where = "" if len(rows) == S else f" (setup {rows[0]}, of {len(rows)} such setups)"
        raise ValueError(f"combine weights must be finite and non-negative, got [{shown}]{where}")
    sums = w.sum(-1, keepdim=True)
    if torch.any(sums <= 0):
        raise ValueError("combine weights must have a positive sum for every setup")
    return w / sums


def budget_array(budget, S: int) -> np.ndarray:
    """Budgets ``(S,)`` from a scalar or ``S`` values, each checked to lie in ``(0, 1]``."""
    raw = [budget] if np.ndim(budget) == 0 else list(np.asarray(budget, dtype=object).ravel())
    values = np.array([check_budget(b) for b in raw])
    if values.shape[0] not in (1, S):
        raise ValueError(f"budget must be a scalar or have {S} entries, got {values.shape[0]}")
    return np.broadcast_to(values, (S,)).copy()


def sample_count(budget: float, team_size: int, T: int) -> int:
    """``n = round(b * M * T)`` (SPEC 4), at least one measurement."""
    return max(1, int(round(budget * team_size * T)))


def random_starts(team_sizes: Sequence[int], seeds: Sequence[int], domain: Domain,
                  margin: float = 0.1) -> list[np.ndarray]:
    """Seeded start positions, uniform in the domain shrunk by ``margin`` (fraction per side).

    Setup ``s`` draws from ``numpy.random.default_rng([*seed_s, 1])`` only (``seed_s`` an int or
    a tuple of ints).
    Returns a list of ``(M_s, 2)`` arrays.
    """
    lo = np.array(domain.lengths) * margin
    hi = np.array(domain.lengths) * (1 - margin)
    return [
        np.random.default_rng([*np.atleast_1d(seed).astype(int).tolist(), 1]).uniform(
            lo, hi, size=(int(m), 2)
        )
        for m, seed in zip(team_sizes, seeds, strict=True)
    ]


def make_problem(
    maps,
    teams,
    budget,
    *,
    starts=None,
    combine_weights=None,
    seeds=None,
    state_seeds=None,
    K: int = 10,
    T: int = 100,
    dt: float = 0.1,
    u_max: float = 0.5,
    omega_max: float = 3.0,
    dynamics: str | Dynamics = "single_integrator",
    domain: Domain | tuple[float, float] = (1.0, 1.0),
    objective_names: Sequence[str] | None = None,
    one_sensor_at_a_time: bool = True,
    dtype: torch.dtype = torch.float32,
    device: str | torch.device = "cpu",
) -> Problem:
    """Build a padded batch of setups.

    Args:
        maps: ``(S, N, G1, G2)`` objective maps per setup, or ``(N, G1, G2)`` shared by all.
        teams: sensor suites, one per setup: a list of ``S`` bool arrays ``(M_s, N)`` (team sizes
            may differ), a ``(S, M, N)`` array, or one ``(M, N)`` array shared by all setups.
        budget: fraction in ``(0, 1]``, scalar or ``(S,)``.
        starts: list of ``(M_s, 2)`` arrays or ``(S, M, 2)``; default seeded random starts.
        combine_weights: ``(S, N)`` or ``(N,)`` weights of the combined map; default equal.
        seeds: ``(S,)`` per-setup seeds; default ``0 .. S-1``.
        state_seeds: per setup an int or a tuple of ints seeding the dynamics' initial states
            (e.g. a unicycle's start heading); default ``seeds``.
        K, T, dt, u_max: basis size, time steps, step length, speed (control) bound.
        omega_max: turn-rate bound of dynamics that turn (``unicycle``), rad per unit time.
        dynamics: a registered dynamics name (:func:`ergosense.core.dynamics.dynamics_names`)
            or a :class:`~ergosense.core.dynamics.Dynamics` instance (which then carries its
            own limits).
        domain: a :class:`Domain` or ``(L1, L2)``.
        one_sensor_at_a_time: at most one measurement per agent and time (paper); ``False``
            lets an agent measure with several onboard sensors at once.
        dtype, device: of every tensor (``float32`` on the CPU by default; nothing needs a GPU):
            ``torch.float32`` / ``torch.float64`` (or ``"float32"`` / ``"float64"``) and a
            device this machine has (checked before any tensor is made).
    """
    dtype = check_dtype(dtype)
    device = check_device(device)
    if not isinstance(domain, Domain):
        domain = Domain(*domain)
    # K = 1: only the constant basis function, which every plan matches (a metric of 0)
    K = check_positive_int(K, name="K (wave numbers per axis)", minimum=2)
    T = check_positive_int(T, name="T (time steps)", minimum=2)
    dt = check_positive(dt, name="dt")
    u_max = check_positive(u_max, name="u_max")
    dyn = make_dynamics(dynamics, u_max=u_max, omega_max=omega_max)

    arr = check_maps(maps, name="maps")
    if arr.ndim == 3:
        arr = arr[None]
    if arr.ndim != 4:
        raise ValueError(f"maps must have shape (S, N, G1, G2) or (N, G1, G2), got {arr.shape}")
    warn_aliasing(K, arr.shape[-2:])
    team_list = _as_team_list(teams, arr.shape[1])
    S = max(arr.shape[0], len(team_list))
    if arr.shape[0] not in (1, S) or len(team_list) not in (1, S):
        raise ValueError(
            f"maps give {arr.shape[0]} setups but teams give {len(team_list)}; expected equal "
            "counts (or one shared)"
        )
    arr = np.broadcast_to(arr, (S, *arr.shape[1:]))
    if len(team_list) == 1:
        team_list = team_list * S
    N = arr.shape[1]
    sizes = [t.shape[0] for t in team_list]
    M = max(sizes)

    seeds_arr = np.arange(S) if seeds is None else np.asarray(seeds).reshape(-1)
    if seeds_arr.shape != (S,):
        raise ValueError(f"seeds must have shape ({S},), got {seeds_arr.shape}")
    seeds_arr = np.asarray(check_seeds(seeds_arr, S), dtype=np.int64)

    budgets = budget_array(budget, S)

    if starts is None:
        start_list = random_starts(sizes, seeds_arr, domain)
    elif isinstance(starts, np.ndarray | torch.Tensor) and np.asarray(starts).ndim == 3:
        st = np.asarray(starts, dtype=np.float64)
        if st.shape[0] != S or st.shape[2] != 2:
            raise ValueError(f"starts must have shape ({S}, M, 2), got {st.shape}")
        start_list = [st[s, : sizes[s]] for s in range(S)]
    else:
        start_list = [np.asarray(x, dtype=np.float64) for x in starts]
    if len(start_list) != S:
        raise ValueError(f"starts must give {S} setups, got {len(start_list)}")
    lengths = np.array(domain.lengths)
    for s, (st, m) in enumerate(zip(start_list, sizes, strict=True)):
        if st.shape != (m, 2):
            raise ValueError(f"starts[{s}] must have shape ({m}, 2), got {st.shape}")
        check_in_domain(st, lengths, name=f"starts[{s}]", what="agent")

    sensor_mask = np.zeros((S, M, N), dtype=bool)
    agent_mask = np.zeros((S, M), dtype=bool)
    start_pad = np.tile(lengths / 2, (S, M, 1))
    for s, (team, st) in enumerate(zip(team_list, start_list, strict=True)):
        sensor_mask[s, : team.shape[0]] = team
        agent_mask[s, : team.shape[0]] = True
        start_pad[s, : team.shape[0]] = st

    basis = FourierBasis(K, domain)
    xi = basis.map_coefficients(arr)
    density = to_density(arr, domain.cell_area(arr.shape[-2:]))
    names = tuple(objective_names) if objective_names is not None else tuple(
        f"objective_{i + 1}" for i in range(N)
    )
    if len(names) != N:
        raise ValueError(f"objective_names must have {N} entries, got {len(names)}")

    def tensor(x, dt_=dtype):
        return torch.as_tensor(np.ascontiguousarray(x), dtype=dt_, device=device)

    n = np.array([sample_count(b, m, T) for b, m in zip(budgets, sizes, strict=True)])
    problem = Problem(
        basis=basis,
        xi=tensor(xi),
        xi_combined=tensor(xi.mean(axis=1)),
        densities=tensor(density),
        start_states=dyn.initial_states(
            tensor(start_pad), seeds_arr.tolist() if state_seeds is None else list(state_seeds)),
        sensor_mask=tensor(sensor_mask, torch.bool),
        agent_mask=tensor(agent_mask, torch.bool),
        budget=tensor(budgets),
        n_samples=tensor(n, torch.long),
        seeds=tensor(seeds_arr, torch.long),
        combine_weights=tensor(np.full((S, N), 1.0 / N)),
        T=T,
        dt=dt,
        u_max=float(getattr(dyn, "u_max", u_max)),
        dynamics=dyn,
        objective_names=names,
        one_sensor_at_a_time=bool(one_sensor_at_a_time),
    )
    if combine_weights is not None:
        problem = problem.with_combined(combine_weights)
    return problem


def _as_team_list(teams, N: int) -> list[np.ndarray]:
    if isinstance(teams, np.ndarray | torch.Tensor):
        arr = np.asarray(teams)
        if arr.ndim == 2:
            team_list = [arr]
        elif arr.ndim == 3:
            team_list = list(arr)
        else:
            raise ValueError(
                f"teams must be (M, N), (S, M, N) or a list of (M_s, N) arrays, got {arr.shape}"
            )
    else:
        team_list = [np.asarray(t) for t in teams]
    if not team_list:
        raise ValueError("teams is empty; expected at least one setup's team")
    out = []
    for s, team in enumerate(team_list):
        if team.ndim != 2 or team.shape[1] != N:
            raise ValueError(
                f"team {s} must have shape (M, {N}) (agents x sensors), got {team.shape}"
            )
        if team.shape[0] < 1:
            raise ValueError(f"team {s} is empty; expected at least one agent")
        team = check_sensor_suite(team, name=f"team {s}")
        no_sensor = np.flatnonzero(~team.any(axis=1))
        if no_sensor.size:
            raise ValueError(
                f"team {s}: agent(s) {no_sensor.tolist()} carry no sensor; every agent needs one"
            )
        uncarried = np.flatnonzero(~team.any(axis=0))
        if uncarried.size:
            raise ValueError(
                f"team {s}: sensor(s) {uncarried.tolist()} are carried by no agent; every "
                "objective needs a sensor on some agent"
            )
        out.append(team)
    return out
