"""Systematic rounding of relaxed decisions to exactly ``n`` binary samples."""

from __future__ import annotations

import numpy as np
import torch

from ..core.sensing import onboard_mask
from .projection import project_one, project_one_shared
from .quotas import quotas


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
    Only a setup's real agents take part (padded agents are dropped before the slots are
    ordered), so padding a team changes nothing.
    """
    S, M, T, N = lam.shape
    score = lam.detach().double().clamp_min(0).cpu().numpy()
    onboard = onboard_mask(sensor_mask, agent_mask).cpu().numpy()  # (S, M, N)
    real = agent_mask.cpu().numpy()
    counts = n.cpu().numpy()
    out = np.zeros((S, M, T, N), dtype=bool)
    for s in range(S):
        agents = np.flatnonzero(real[s])
        out[s, agents] = _systematic_one(score[s, agents], onboard[s, agents], int(counts[s]),
                                         exclusive)
    return torch.as_tensor(out, device=lam.device)


def slot_weights(score: np.ndarray, onboard: np.ndarray, n: int):
    """One setup's slots in (time, agent) order and what systematic rounding splits over them:
    ``(w, can, q)``, the onboard relaxed weights ``(T M, N)`` (every onboard slot 1 where they
    hold no mass), whether a slot carries each sensor ``(T M, N)``, and the per-sensor quotas
    ``(N,)`` of ``n`` by relaxed mass (largest remainder); ``score`` ``(M, T, N)``, ``onboard``
    ``(M, N)``."""
    M, T, N = score.shape
    w = np.where(onboard[:, None, :], score, 0.0).transpose(1, 0, 2).reshape(T * M, N)
    can = np.tile(onboard, (T, 1))
    carried = onboard.any(axis=0)
    mass = np.where(carried, w.sum(0), 0.0)
    if mass.sum() <= 0:
        mass = carried.astype(np.float64)
        w = np.where(can, 1.0, 0.0)
    q = quotas(np.array([n]), onboard[None], np.ones((1, M), dtype=bool), "weights",
               mass[None])[0]
    return w, can, q


def _systematic_one(score: np.ndarray, onboard: np.ndarray, n: int, exclusive: bool):
    """One setup's real agents: ``score`` ``(M, T, N)``, ``onboard`` ``(M, N)``; returns bool
    ``(M, T, N)`` with ``n`` samples (:func:`systematic`)."""
    M, T, N = score.shape
    w, can, q = slot_weights(score, onboard, n)
    # the targets (crossing position j + 1/2 over q_i, sensor, preferred slot), in that order
    position, sensor, preferred = [], [], []
    for i in np.flatnonzero(q > 0):  # (a team carrying nothing has no quotas to place)
        wi = np.where(can[:, i], w[:, i], 0.0)
        if wi.sum() <= 0:
            wi = can[:, i].astype(np.float64)
        cum = np.cumsum(wi) / wi.sum() * q[i]
        marks = np.arange(q[i]) + 0.5
        position.append(marks / q[i])
        sensor.append(np.full(q[i], i))
        preferred.append(np.searchsorted(cum, marks))
    if not position:
        taken = np.zeros((T * M, N), dtype=bool)
    else:
        sensor, preferred = np.concatenate(sensor), np.concatenate(preferred)
        order = np.lexsort((preferred, sensor, np.concatenate(position)))
        taken = _place(can, M, sensor[order].tolist(), preferred[order].tolist(), exclusive)
    out = taken.reshape(T, M, N).transpose(1, 0, 2)  # (T * M, N) -> (M, T, N)
    short = n - int(out.sum())
    if short > 0:  # every quota met where a slot was free; top up with the best free slots
        free_score = np.where(onboard[:, None, :] & ~out, score, -np.inf)
        if exclusive:
            free_score = np.where(out.any(-1, keepdims=True), -np.inf, free_score)
        extra = project_one(free_score, short, None) if exclusive else \
            project_one_shared(free_score, short, None)
        out = out | extra
    return out


def _place(can: np.ndarray, M: int, sensors: list, preferred: list,
           exclusive: bool) -> np.ndarray:
    """Each target in turn takes its ``preferred`` slot if free, else the nearest free slot that
    carries its sensor (ties to the later slot). Slots are ``(time, agent)`` in that order, slot
    ``s`` being agent ``s mod M``'s (``can`` ``(T M, N)``: whether it carries each sensor); a
    slot is free for sensor ``i`` if it carries ``i``, ``i`` is not yet there and
    (``exclusive``) no sensor is. Returns the taken ``(T M, N)``."""
    n_slots, N = can.shape
    taken = np.zeros((n_slots, N), dtype=bool)
    busy = np.zeros(n_slots, dtype=bool)
    carries = can[:M].tolist()  # the first time step's slots: agent a's sensors
    taken_at = [False] * (n_slots * N)  # the same as ``taken``, read fast
    busy_at = [False] * n_slots
    for i, slot in zip(sensors, preferred, strict=True):
        if (slot < n_slots and carries[slot % M][i] and not taken_at[slot * N + i]
                and not (exclusive and busy_at[slot])):
            best = slot  # distance 0: the nearest free slot
        else:
            free = can[:, i] & ~taken[:, i]
            if exclusive:
                free &= ~busy
            cand = np.flatnonzero(free)
            if cand.size == 0:
                continue
            best = int(cand[np.argmin(np.abs(cand - slot) * 2 + (cand < slot))])  # ties later
        taken[best, i] = True
        busy[best] = True
        taken_at[best * N + i] = True
        busy_at[best] = True
    return taken
