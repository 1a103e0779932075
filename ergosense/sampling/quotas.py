"""Per-sensor sample quotas of an allocation, and when a set of quotas can be met (SPEC 4).

How the ``n`` samples of a setup split over its sensors is the ``allocation``:

- ``free``: no quotas; the samples go where the scores are largest.
- ``equal``: quotas ``n / N_carried`` per sensor the team carries (largest-remainder rounding).
- ``weights``: quotas proportional to the combination weights ``w*`` (largest remainder).
"""

from __future__ import annotations

import itertools

import numpy as np

ALLOCATIONS = ("free", "equal", "weights")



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



def quotas_feasible(onboard: np.ndarray, T: int, quota: np.ndarray) -> bool:
    """Hall's condition: every set ``U`` of sensors can get its ``sum_{i in U} q_i`` samples from
    the ``T`` slots of each agent carrying a sensor of ``U``; ``onboard`` ``(M, N)`` bool."""
    need = np.flatnonzero(quota > 0)
    for r in range(1, len(need) + 1):
        for subset in itertools.combinations(need, r):
            carriers = onboard[:, list(subset)].any(axis=1).sum()
            if quota[list(subset)].sum() > T * carriers:
                return False
    return True



def assign_quotas(score: np.ndarray, quota: np.ndarray) -> np.ndarray:
    """Max-score assignment of quota units to (agent, time) slots, one sensor per slot
    (``scipy.optimize.linear_sum_assignment``); ``score`` ``(M, T, N)``, ``-inf`` off-board."""
    from scipy.optimize import linear_sum_assignment  # on first use: ~1 s to import

    M, T, N = score.shape
    units = np.repeat(np.arange(N), quota.astype(np.int64))  # one column per quota unit
    flat = score.reshape(M * T, N)[:, units]
    forbidden = ~np.isfinite(flat)
    cost = np.where(forbidden, 1e12, -np.where(forbidden, 0.0, flat))
    rows, cols = linear_sum_assignment(cost)
    out = np.zeros((M * T, N), dtype=bool)
    out[rows, units[cols]] = True
    return out.reshape(M, T, N)

