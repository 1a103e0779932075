"""Sensing decisions ``lambda[m, i, t]``: relaxation and projection (SPEC 4).

Relaxed decisions are a softmax, per agent and time, over the agent's onboard sensors plus a
"no measurement" option,

    lambda[s, m, t, :] = softmax(z[s, m, t, :] masked to onboard sensors + none)[:N],

so ``0 <= lambda <= 1`` and ``sum_i lambda[m, i, t] <= 1`` hold by construction, a sensor an agent
does not carry has ``lambda = 0`` exactly (its logit is ``-inf``), and a padded agent has only the
"none" option, hence ``lambda = 0`` everywhere.

Projection to binary decisions keeps exactly ``n`` ones per setup, at most one sensor per agent and
time, only onboard sensors. How the ``n`` samples split over sensors is the ``allocation``:

- ``free``: for each (agent, time) take its largest onboard ``lambda``; keep the ``n`` (agent,
  time) slots with the largest such values (ties to the lower index).
- ``equal``: quotas ``n / N_carried`` per sensor the team carries (largest-remainder rounding).
- ``weights``: quotas proportional to the combination weights ``w*`` (largest remainder).

With quotas, (agent, time, sensor) triples are accepted greedily in decreasing ``lambda`` while the
slot is free and the sensor's quota is open. If that misses a quota that some assignment meets
(checked by Hall's condition), the projection is solved exactly as an assignment of quota units to
slots maximising the total ``lambda`` (``scipy.optimize.linear_sum_assignment``); if no
assignment meets the quotas (a sensor's carriers have too few slots), the remaining samples go to
the best free slots regardless of sensor, so the total is always exactly ``n``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

ALLOCATIONS = ("free", "equal", "weights")


def option_mask(sensor_mask: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """``(S, M, N + 1)`` bool: onboard sensors of real agents, plus the always-open "none"."""
    none = torch.ones_like(sensor_mask[..., :1])
    return torch.cat([sensor_mask & agent_mask.unsqueeze(-1), none], dim=-1)


def relaxed_decisions(
    logits: torch.Tensor, sensor_mask: torch.Tensor, agent_mask: torch.Tensor,
    temperature: float = 1.0, exclusive: bool = True,
) -> torch.Tensor:
    """Relaxed ``lambda`` ``(S, M, T, N)`` from logits ``(S, M, T, N + 1)`` (module docstring).

    With ``exclusive=True`` the result is a view of channels-first memory ``(S, N, M, T)``
    (not contiguous; ``.contiguous()`` gives a standard-layout copy).

    ``exclusive=False`` relaxes the one-sensor-at-a-time constraint (an agent may measure with
    several sensors at once): ``lambda_i = sigmoid(z_i)`` independently per onboard sensor, exact 0
    for absent sensors and padded agents; the "none" logit is unused.
    """
    if not exclusive:
        onboard = (sensor_mask & agent_mask.unsqueeze(-1)).unsqueeze(2)
        return torch.sigmoid(logits[..., :-1] / temperature) * onboard
    # the softmax runs over dim 1 of the channels-first view (S, N + 1, M, T): torch's softmax
    # vectorises along the contiguous inner axis, which the size-(N + 1) option axis is too
    # short for (3-4x slower). Logits stored channels-first (a permuted view of a contiguous
    # (S, N + 1, M, T), as the solver keeps them) are used without a copy, and the decisions
    # come back as a view of channels-first memory.
    opts = option_mask(sensor_mask, agent_mask).transpose(1, 2).unsqueeze(-1)  # (S, N+1, M, 1)
    z = logits.permute(0, 3, 1, 2)
    if temperature != 1.0:
        z = z / temperature
    # masked softmax: closed options get exp(-inf) = 0 exactly; "none" is always open, so every
    # row has a finite maximum and the softmax is well defined (no mask needed if all are open)
    if not bool(opts.all()):
        z = torch.where(opts, z, -math.inf)
    lam = torch.softmax(z, dim=1)[:, :-1]
    return lam.permute(0, 2, 3, 1)


def initial_logits(
    budget: torch.Tensor, sensor_mask: torch.Tensor, T: int, generator_seeds, noise: float,
    dtype=torch.float32, device="cpu", exclusive: bool = True,
) -> torch.Tensor:
    """Logits whose decisions measure with probability ``b`` split equally over onboard sensors.

    ``z_none = log(1 - b)``, ``z_i = log(b / n_onboard) + noise * N(0, 1)``, the noise drawn
    from each setup's own seed (non-exclusive: ``z_i = logit(b / n_onboard) + noise``).
    Returns ``(S, M, T, N + 1)``.
    """
    S, M, N = sensor_mask.shape
    b = budget.double().clamp(1e-6, 1 - 1e-6).view(S, 1, 1, 1)
    count = sensor_mask.sum(-1).clamp_min(1).double().view(S, M, 1, 1).cpu()
    p = (b.cpu() / count).clamp(1e-6, 1 - 1e-6)
    base = (torch.log(p) if exclusive else torch.logit(p)).expand(S, M, T, N)
    none = torch.log(1 - b.cpu()).expand(S, M, T, 1)
    eps = []
    for seed in generator_seeds:
        g = torch.Generator().manual_seed(int(seed))
        # one draw per agent, so that padding a team does not change its draws
        eps.append(torch.stack([torch.randn(T, N, generator=g, dtype=torch.float64)
                                for _ in range(M)]))
    eps = torch.stack(eps)
    z = torch.cat([base + noise * eps, none], dim=-1)
    return z.to(dtype=dtype, device=device)


def quotas(n: np.ndarray, sensor_mask: np.ndarray, agent_mask: np.ndarray, allocation: str,
           weights: np.ndarray | None = None) -> np.ndarray | None:
    """Samples per sensor ``(S, N)`` for an allocation (``None`` for ``free``).

    Sensors the team does not carry get quota 0; the rest share ``n`` equally (``equal``) or in
    proportion to ``weights`` ``(S, N)`` (``weights``), by largest-remainder rounding (ties to the
    lower sensor index).
    """
    if allocation == "free":
        return None
    carried = (sensor_mask & agent_mask[..., None]).any(axis=1)  # (S, N)
    if allocation == "equal":
        share = carried.astype(np.float64)
    elif allocation == "weights":
        if weights is None:
            raise ValueError("allocation 'weights' needs the combination weights")
        share = np.asarray(weights, dtype=np.float64) * carried
        share = np.where(share.sum(-1, keepdims=True) > 0, share, carried.astype(np.float64))
    else:
        raise ValueError(f"unknown allocation {allocation!r}; expected one of {list(ALLOCATIONS)}")
    share = share / share.sum(-1, keepdims=True)
    exact = share * n[:, None]
    base = np.floor(exact).astype(np.int64)
    rest = n - base.sum(-1)
    frac = exact - base
    out = base.copy()
    for s in range(len(n)):
        order = np.argsort(-frac[s], kind="stable")
        out[s, order[: rest[s]]] += 1
    return out


def project(
    lam: torch.Tensor, sensor_mask: torch.Tensor, agent_mask: torch.Tensor, n: torch.Tensor,
    allocation: str = "free", weights: torch.Tensor | None = None, exclusive: bool = True,
) -> torch.Tensor:
    """Binary decisions ``(S, M, T, N)`` with exactly ``n[s]`` ones (module docstring).

    Args:
        lam: ``(S, M, T, N)`` relaxed decisions (any scores; larger is preferred).
        sensor_mask: ``(S, M, N)`` bool; agent_mask: ``(S, M)`` bool; n: ``(S,)`` counts.
        allocation: ``free``, ``equal`` or ``weights``; weights: ``(S, N)`` for ``weights``.
        exclusive: one sensor per agent and time (default); ``False`` lets a slot hold several
            sensors' samples (then ``n`` may reach ``M T N_onboard``).
    """
    if allocation not in ALLOCATIONS:
        raise ValueError(f"unknown allocation {allocation!r}; expected one of {list(ALLOCATIONS)}")
    S, M, T, N = lam.shape
    onboard_t = sensor_mask & agent_mask.unsqueeze(-1)
    capacity = agent_mask.sum(-1) * T if exclusive else onboard_t.sum(dim=(1, 2)) * T
    if torch.any(n > capacity) or torch.any(n < 0):
        limit = "team size * T" if exclusive else "onboard sensors * T"
        raise ValueError(f"sample counts must lie in [0, {limit}]")
    score = lam.detach().double().cpu().numpy()
    onboard = (sensor_mask & agent_mask.unsqueeze(-1)).cpu().numpy()  # (S, M, N)
    score = np.where(onboard[:, :, None, :], score, -np.inf)
    counts = n.cpu().numpy()
    q = quotas(counts, onboard, agent_mask.cpu().numpy(), allocation,
               None if weights is None else weights.detach().cpu().numpy())
    out = np.zeros((S, M, T, N), dtype=bool)
    for s in range(S):
        one = _project_one if exclusive else _project_one_shared
        out[s] = one(score[s], int(counts[s]), None if q is None else q[s])
    return torch.as_tensor(out, device=lam.device)


def _project_one(score: np.ndarray, n: int, quota: np.ndarray | None) -> np.ndarray:
    """One setup: ``score`` ``(M, T, N)`` with ``-inf`` off-board; returns bool ``(M, T, N)``."""
    M, T, N = score.shape
    out = np.zeros((M, T, N), dtype=bool)
    best = score.max(-1)  # (M, T); -inf for padded agents
    which = score.argmax(-1)
    if quota is None:
        flat = np.argsort(-best.reshape(-1), kind="stable")[:n]
        m, t = np.unravel_index(flat, (M, T))
        out[m, t, which[m, t]] = True
        return out
    left = quota.astype(np.int64).copy()
    free = np.ones((M, T), dtype=bool)
    taken = 0
    order = np.argsort(-score.reshape(-1), kind="stable")
    for f in order:
        if taken == n:
            break
        m, rem = divmod(int(f), T * N)
        t, i = divmod(rem, N)
        if not np.isfinite(score[m, t, i]):
            break
        if free[m, t] and left[i] > 0:
            out[m, t, i] = True
            free[m, t] = False
            left[i] -= 1
            taken += 1
    if taken < n and quota.sum() == n and _quotas_feasible(np.isfinite(score).any(1), T, quota):
        # first come, first served missed a quota that some assignment meets (a high-lambda
        # sample took the only slot another sensor could use): solve it as an assignment
        return _assign_quotas(score, quota)
    if taken < n:  # a quota cannot be met: fill from the best free slots
        rest = np.where(free, best, -np.inf).reshape(-1)
        flat = np.argsort(-rest, kind="stable")[: n - taken]
        m, t = np.unravel_index(flat, (M, T))
        out[m, t, which[m, t]] = True
    return out


def _project_one_shared(score: np.ndarray, n: int, quota: np.ndarray | None) -> np.ndarray:
    """Non-exclusive projection: the ``n`` best (agent, time, sensor) triples, per-sensor quotas
    met first where given (then the best remaining triples); ``score`` ``(M, T, N)``."""
    M, T, N = score.shape
    flat = score.reshape(-1)
    out = np.zeros(flat.shape, dtype=bool)
    if quota is not None:
        sensor = np.arange(flat.size) % N
        for i in range(N):
            cand = np.flatnonzero((sensor == i) & np.isfinite(flat))
            take = cand[np.argsort(-flat[cand], kind="stable")[: int(quota[i])]]
            out[take] = True
    rest = np.where(out | ~np.isfinite(flat), -np.inf, flat)
    missing = n - int(out.sum())
    if missing > 0:
        out[np.argsort(-rest, kind="stable")[:missing]] = True
    return out.reshape(M, T, N)


def systematic(
    lam: torch.Tensor, sensor_mask: torch.Tensor, agent_mask: torch.Tensor, n: torch.Tensor,
    exclusive: bool = True,
) -> torch.Tensor:
    """Systematic rounding of relaxed decisions ``lam`` ``(S, M, T, N)`` to exactly ``n`` samples.

    Top-value rounding keeps the largest ``lambda`` and so concentrates each sensor's samples
    where its relaxed weight peaks; the coverage terms, though, depend on each sensor's whole
    ``lambda``-weighted distribution. Systematic rounding keeps that distribution: sensor ``i``
    gets ``q_i`` samples (``n`` split by relaxed mass ``sum lambda_i``, largest remainder), and,
    with the team's slots ordered by time then agent and ``C_i`` the running sum of ``lambda_i``
    scaled to ``q_i``, its ``j``-th sample goes to the slot where ``C_i`` crosses ``j + 1/2``.
    Samples that collide (two sensors, or one sensor twice, on one slot under one sensor at a
    time) take the nearest free slot that carries the sensor, in crossing order.
    """
    S, M, T, N = lam.shape
    score = lam.detach().double().clamp_min(0).cpu().numpy()
    onboard = (sensor_mask & agent_mask.unsqueeze(-1)).cpu().numpy()  # (S, M, N)
    counts = n.cpu().numpy()
    out = np.zeros((S, M, T, N), dtype=bool)
    for s in range(S):
        # slots in (time, agent) order: (T * M, N)
        w = np.where(onboard[s][:, None, :], score[s], 0.0).transpose(1, 0, 2).reshape(T * M, N)
        carried = onboard[s].any(axis=0)
        mass = np.where(carried, w.sum(0), 0.0)
        if mass.sum() <= 0:
            mass = carried.astype(np.float64)
            w = np.where(np.tile(onboard[s], (T, 1)), 1.0, 0.0)
        q = quotas(counts[s:s + 1], onboard[s:s + 1], agent_mask[s:s + 1].cpu().numpy(),
                   "weights", mass[None])[0]
        can = np.tile(onboard[s], (T, 1))  # (T * M, N) slot carries sensor
        targets = []  # (crossing position, sensor, preferred slot)
        for i in np.flatnonzero(q):
            wi = np.where(can[:, i], w[:, i], 0.0)
            if wi.sum() <= 0:
                wi = can[:, i].astype(np.float64)
            cum = np.cumsum(wi) / wi.sum() * q[i]
            marks = np.arange(q[i]) + 0.5
            slots = np.searchsorted(cum, marks)
            targets += [(float(mk / q[i]), int(i), int(sl)) for mk, sl in zip(marks, slots,
                                                                               strict=True)]
        taken = np.zeros((T * M, N), dtype=bool)
        busy = np.zeros(T * M, dtype=bool)
        for _, i, slot in sorted(targets):
            free = can[:, i] & ~taken[:, i] & (~busy if exclusive else True)
            cand = np.flatnonzero(free)
            if cand.size == 0:
                continue
            best = cand[np.argmin(np.abs(cand - slot) * 2 + (cand < slot))]  # nearest, ties later
            taken[best, i] = True
            busy[best] = True
        # (T * M, N) -> (M, T, N)
        out[s] = taken.reshape(T, M, N).transpose(1, 0, 2)
        short = int(counts[s]) - int(out[s].sum())
        if short > 0:  # every quota met where a slot was free; top up with the best free slots
            free_score = np.where(onboard[s][:, None, :] & ~out[s], score[s], -np.inf)
            if exclusive:
                free_score = np.where(out[s].any(-1, keepdims=True), -np.inf, free_score)
            extra = _project_one(free_score, short, None) if exclusive else \
                _project_one_shared(free_score, short, None)
            out[s] |= extra
    return torch.as_tensor(out, device=lam.device)


def _quotas_feasible(onboard: np.ndarray, T: int, quota: np.ndarray) -> bool:
    """Hall's condition: every set ``U`` of sensors can get its ``sum_{i in U} q_i`` samples from
    the ``T`` slots of each agent carrying a sensor of ``U``; ``onboard`` ``(M, N)`` bool."""
    need = np.flatnonzero(quota > 0)
    for r in range(1, len(need) + 1):
        for subset in itertools.combinations(need, r):
            carriers = onboard[:, list(subset)].any(axis=1).sum()
            if quota[list(subset)].sum() > T * carriers:
                return False
    return True


def _assign_quotas(score: np.ndarray, quota: np.ndarray) -> np.ndarray:
    """Max-score assignment of quota units to (agent, time) slots, one sensor per slot
    (``scipy.optimize.linear_sum_assignment``); ``score`` ``(M, T, N)``, ``-inf`` off-board."""
    M, T, N = score.shape
    units = np.repeat(np.arange(N), quota.astype(np.int64))  # one column per quota unit
    flat = score.reshape(M * T, N)[:, units]
    forbidden = ~np.isfinite(flat)
    cost = np.where(forbidden, 1e12, -np.where(forbidden, 0.0, flat))
    rows, cols = linear_sum_assignment(cost)
    out = np.zeros((M * T, N), dtype=bool)
    out[rows, units[cols]] = True
    return out.reshape(M, T, N)
