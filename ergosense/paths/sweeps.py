"""Baseline trajectories: a boustrophedon (lawnmower) sweep and seeded random waypoints.

Geometry: the domain is ``[0, L1] x [0, L2]``; positions are ``(S, M, T, 2)`` for ``S`` setups,
``M`` agents (teams padded to the largest team, ``agent_mask (S, M)`` marks the real agents) and
``T`` time steps ``t = 0 .. T-1``, with ``x_0`` the agent's start. Both planners move every real
agent at the speed bound along a polyline: ``x_t`` is the point at arc length ``t h`` along it,
``h = u_max dt``. A step that stays on one segment has length exactly ``h``; a step that turns a
corner (or the end of a retraced pattern) has a chord shorter than ``h``, never longer, so
``|x_{t+1} - x_t| <= u_max dt`` holds for every step. Polylines lie in the domain (a convex set),
hence so does every position. Padded agents stay at their start.

Lawnmower (:func:`lawnmower_paths`):

- *Strips.* A team of ``M_r`` real agents splits ``[0, L1]`` into ``M_r`` equal strips
  ``[r w, (r + 1) w]``, ``w = L1 / M_r``. Agents are ranked by the ``x1`` of their start (ties by
  agent index) and the agent of rank ``r`` gets strip ``r`` (:func:`strip_bounds`). This
  order-preserving assignment minimises the total ``x1`` distance to travel and keeps the agents'
  sweeps side by side in the order of their starts.
- *Lanes.* A strip swept with ``p`` lanes is cut into ``p`` equal sub-strips of width
  ``d = w / p``; lane ``j`` runs parallel to ``x2`` at the centre ``x1 = r w + (j + 1/2) d`` of
  sub-strip ``j``, from ``x2 = e`` to ``x2 = L2 - e`` with the end margin
  ``e = min(d / 2, L2 / 4)`` (half the lane spacing, so the lane ends are as far from the border
  as the outer lanes are from the strip's edges; at most a quarter of ``L2`` so that a lane keeps
  at least half the domain's height). Consecutive lanes are joined at alternate ends by crossings
  of length ``d``: the pattern is ``p (L2 - 2 e) + (p - 1) d`` long.
- *Entry.* The pattern can be entered at either end of its first or its last lane (four
  corners); the agent goes straight from its start to the nearest one (ties in the order
  first-lane bottom, first-lane top, last-lane bottom, last-lane top) and sweeps from there.
- *Lane count.* ``p`` is the largest count whose whole path (transit plus sweep) fits in the
  available length ``u_max dt (T - 1)``, optionally at most ``max_lanes``, and at least 1 (a
  path that cannot finish one lane is followed as far as time allows).
- *Retrace.* When the pattern is done before time runs out, the agent sweeps it backwards, then
  forwards again, and so on (arc length reflected at the pattern's ends), so it keeps moving at
  the bound on the pattern.

Random waypoints (:func:`random_waypoint_paths`): each real agent draws waypoints uniformly in the
domain shrunk by ``margin`` (a fraction of each side length) and travels straight from its start
to each in turn. The agent of rank ``k`` among its team's real agents (by index) draws from
``numpy.random.default_rng([seed, 0, k])`` only, so its path does not depend on the padding, the
batch, or ``T`` (a longer horizon extends the same path).

Both are computed in float64 with NumPy, one agent at a time (the geometry is per agent, the time
axis vectorised), then returned in the dtype and on the device of ``starts`` (in float32 the step
bound therefore holds to float32 rounding). A step longer than the whole pattern (``u_max dt`` of
the order of the domain) may alias with the retraced pattern and so move less than the bound.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import torch

from ..core.validation import (
    check_agent_mask,
    check_integer,
    check_lengths,
    check_positive,
    check_seeds,
)

WAYPOINT_STREAM = 0
"""The stream index of :func:`random_waypoint_paths` in an agent's seed ``[seed, stream, k]``."""

_WAYPOINT_CHUNK = 64  # waypoints drawn per call of the generator (the stream is the same)


# --------------------------------------------------------------------------------------------
# argument checks (shared with :mod:`ergosense.sampling.random`)


def check_starts(starts, agent_mask, lengths) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(starts, torch.Tensor) or not starts.is_floating_point():
        raise TypeError(f"starts must be a floating-point torch tensor (S, M, 2), got {starts!r}")
    if starts.ndim != 3 or starts.shape[-1] != 2:
        raise ValueError(f"starts must have shape (S, M, 2), got {tuple(starts.shape)}")
    S, M, _ = starts.shape
    mask = check_agent_mask(agent_mask, S, M)
    x0 = starts.detach().cpu().double().numpy()
    real = x0[mask]
    hi = np.array(lengths)
    if not np.all(np.isfinite(real)) or np.any(real < 0) or np.any(real > hi):
        bad = np.argwhere(mask & ~(np.isfinite(x0) & (x0 >= 0) & (x0 <= hi)).all(-1))[0]
        raise ValueError(
            f"starts[{int(bad[0])}, {int(bad[1])}] = {x0[bad[0], bad[1]].tolist()} lies outside "
            f"the domain [0, {lengths[0]}] x [0, {lengths[1]}]; expected real agents to start "
            "inside it"
        )
    return x0, mask


def check_path_arguments(T, dt, u_max, lengths) -> tuple[int, float, tuple[float, float]]:
    T = check_integer(T, name="T (time steps)", minimum=1)
    step = check_positive(u_max, name="u_max") * check_positive(dt, name="dt")
    return T, step, check_lengths(lengths)


# --------------------------------------------------------------------------------------------
# polylines


def _polyline_at(vertices: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s`` ``(K,)`` along the polyline ``vertices`` ``(V, 2)``.

    ``s`` is clipped to ``[0, length]``; zero-length segments are dropped. Returns ``(K, 2)``.
    """
    seg = np.hypot(*np.diff(vertices, axis=0).T)
    keep = np.concatenate([[True], seg > 0])
    v = vertices[keep]
    if v.shape[0] == 1:
        return np.broadcast_to(v[0], (s.shape[0], 2)).copy()
    c = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    return np.stack([np.interp(s, c, v[:, 0]), np.interp(s, c, v[:, 1])], axis=-1)


def _length(vertices: np.ndarray) -> float:
    return float(np.hypot(*np.diff(vertices, axis=0).T).sum())


# --------------------------------------------------------------------------------------------
# lawnmower


def strip_bounds(starts: torch.Tensor, agent_mask: torch.Tensor, *,
                 lengths=(1.0, 1.0)) -> torch.Tensor:
    """Each agent's lawnmower strip ``[lo, hi]`` along ``x1`` (module docstring).

    Args:
        starts: ``(S, M, 2)`` start positions (padded agents: anywhere).
        agent_mask: ``(S, M)`` bool, agent ``m`` is real.
        lengths: the domain's side lengths ``(L1, L2)``.

    Returns:
        ``(S, M, 2)`` in the dtype and on the device of ``starts``: the real agent of ``x1``-rank
        ``r`` in a team of ``M_r`` gets ``[r L1 / M_r, (r + 1) L1 / M_r]``; padded agents get
        NaN.
    """
    lengths = check_lengths(lengths)
    x0, mask = check_starts(starts, agent_mask, lengths)
    return torch.as_tensor(_strips(x0, mask, lengths[0]), dtype=starts.dtype,
                           device=starts.device)


def _strips(x0: np.ndarray, mask: np.ndarray, L1: float) -> np.ndarray:
    out = np.full(x0.shape, np.nan)
    for s in range(x0.shape[0]):
        real = np.flatnonzero(mask[s])
        if real.size == 0:
            continue
        order = real[np.argsort(x0[s, real, 0], kind="stable")]  # ties: by agent index
        w = L1 / real.size
        rank = np.arange(real.size)
        out[s, order, 0] = rank * w
        out[s, order, 1] = np.where(rank == real.size - 1, L1, (rank + 1) * w)
    return out


def _pattern_length(p, w: float, L2: float):
    """Length of a ``p``-lane pattern in a strip of width ``w`` (``p`` a number or an array)."""
    d = w / p
    e = np.minimum(d / 2, L2 / 4)
    return p * (L2 - 2 * e) + (p - 1) * d


def _most_lanes(limit: float, w: float, L2: float, cap: int) -> int:
    """The largest ``p`` in ``[1, cap]`` whose pattern is at most ``limit`` long (0 if none).

    The pattern length increases with ``p`` and is at least ``p L2 / 2``: bisection.
    """
    lo, hi = 0, int(min(cap, 2.0 * max(limit, 0.0) / L2 + 1.0))
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if _pattern_length(float(mid), w, L2) <= limit:
            lo = mid
        else:
            hi = mid - 1
    return lo


def _pattern(lo: float, w: float, L2: float, p) -> tuple[np.ndarray, np.ndarray]:
    """The four entry corners ``(4, ..., 2)`` and the end margin ``e`` of ``p``-lane patterns.

    Corner order: first lane bottom, first lane top, last lane bottom, last lane top.
    """
    d = w / p
    e = np.minimum(d / 2, L2 / 4)
    first, last = lo + 0.5 * d, lo + (p - 0.5) * d
    xs = np.stack(np.broadcast_arrays(first, first, last, last))
    ys = np.stack(np.broadcast_arrays(e, L2 - e, e, L2 - e))
    return np.stack([xs, ys], axis=-1), e


def _lawnmower_agent(start: np.ndarray, lo: float, hi: float, L2: float, avail: float,
                     max_lanes: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Transit vertices ``(2, 2)`` and pattern vertices ``(2 p, 2)`` of one agent."""
    w = hi - lo
    cap = max_lanes if max_lanes is not None else 1 << 62
    # every count up to p_all fits whatever the transit (at most the distance to the strip's
    # farthest point); no count above p_any fits even without one: the answer lies in between
    farthest = math.hypot(max(start[0] - lo, hi - start[0]), max(start[1], L2 - start[1]))
    p_all = _most_lanes(avail * (1 + 1e-12) - farthest, w, L2, cap)
    p_any = _most_lanes(avail * (1 + 1e-12), w, L2, cap)
    p = np.arange(max(p_all, 1), max(p_any, 1) + 1, dtype=np.float64)
    corners, _ = _pattern(lo, w, L2, p)  # (4, P, 2)
    transit = np.hypot(*(corners - start).transpose(2, 0, 1)).min(0)
    fits = np.flatnonzero(transit + _pattern_length(p, w, L2) <= avail * (1 + 1e-12))
    n_lanes = int(p[fits[-1]]) if fits.size else 1

    corners, e = _pattern(lo, w, L2, float(n_lanes))  # (4, 2)
    k = int(np.argmin(np.hypot(*(corners - start).T)))
    lanes = lo + (np.arange(n_lanes) + 0.5) * (w / n_lanes)
    if k >= 2:
        lanes = lanes[::-1]
    up = np.arange(n_lanes) % 2 == k % 2  # entering at the bottom, lanes 0, 2, 4, .. go up
    ends = np.stack([np.where(up, e, L2 - e), np.where(up, L2 - e, e)], axis=-1)
    pattern = np.stack([np.repeat(lanes, 2), ends.ravel()], axis=-1)
    return np.stack([start, pattern[0]]), pattern


def _retraced(s: np.ndarray, length: float) -> np.ndarray:
    """Arc lengths ``s >= 0`` folded onto ``[0, length]``: forwards, backwards, forwards, ..."""
    if length <= 0:
        return np.zeros_like(s)
    phase = np.mod(s, 2 * length)
    return np.where(phase <= length, phase, 2 * length - phase)


def lawnmower_paths(starts: torch.Tensor, agent_mask: torch.Tensor, *, T: int, dt: float,
                    u_max: float, lengths=(1.0, 1.0), max_lanes: int | None = None
                    ) -> torch.Tensor:
    """Boustrophedon sweeps, one strip of the domain per real agent (module docstring).

    Args:
        starts: ``(S, M, 2)`` start positions; real agents' starts must lie in the domain.
        agent_mask: ``(S, M)`` bool, agent ``m`` is real.
        T: time steps (positions ``t = 0 .. T-1``, ``x_0`` the start).
        dt, u_max: step duration and speed bound; every step is at most ``u_max dt`` long.
        lengths: the domain's side lengths ``(L1, L2)``.
        max_lanes: an upper bound on each agent's lane count (default: none); a pattern shorter
            than the horizon is retraced.

    Returns:
        positions ``(S, M, T, 2)`` in the dtype and on the device of ``starts``; padded agents
        stay at their start.

    Raises:
        ValueError: a bad ``T``, ``dt``, ``u_max``, ``lengths`` or ``max_lanes``, a mask of the
            wrong shape, or a real start outside the domain.
    """
    T, step, lengths = check_path_arguments(T, dt, u_max, lengths)
    if max_lanes is not None:
        max_lanes = check_integer(max_lanes, name="max_lanes", minimum=1)
    x0, mask = check_starts(starts, agent_mask, lengths)
    S, M, _ = x0.shape
    L1, L2 = lengths
    strips = _strips(x0, mask, L1)
    s_t = np.arange(T) * step
    avail = step * (T - 1)
    out = np.broadcast_to(x0[:, :, None, :], (S, M, T, 2)).copy()
    for s, m in zip(*np.nonzero(mask), strict=True):
        transit, pattern = _lawnmower_agent(x0[s, m], strips[s, m, 0], strips[s, m, 1], L2,
                                            avail, max_lanes)
        a = _length(transit)
        on_pattern = s_t > a
        out[s, m] = _polyline_at(transit, s_t)
        out[s, m, on_pattern] = _polyline_at(pattern,
                                             _retraced(s_t[on_pattern] - a, _length(pattern)))
    out = np.clip(out, 0.0, np.array(lengths))  # float rounding only: every vertex is inside
    result = torch.as_tensor(out, dtype=starts.dtype, device=starts.device)
    padded = torch.as_tensor(~mask, device=starts.device)
    result[padded] = starts.detach()[padded].unsqueeze(1).expand(-1, T, -1)
    return result


# --------------------------------------------------------------------------------------------
# random waypoints


def _waypoint_agent(start: np.ndarray, rng: np.random.Generator, lo: np.ndarray,
                    hi: np.ndarray, need: float) -> np.ndarray:
    """Vertices ``(V, 2)``: the start, then waypoints until the path is ``need`` long."""
    vertices = [start[None]]
    total, last = 0.0, start
    while True:
        chunk = rng.uniform(lo, hi, size=(_WAYPOINT_CHUNK, 2))
        legs = np.hypot(*np.diff(np.concatenate([last[None], chunk]), axis=0).T)
        cum = total + np.cumsum(legs)
        reach = int(np.searchsorted(cum, need))  # the first waypoint at which the path is long
        if reach < _WAYPOINT_CHUNK:  # enough
            vertices.append(chunk[:reach + 1])
            break
        vertices.append(chunk)
        total, last = float(cum[-1]), chunk[-1]
    return np.concatenate(vertices)


def random_waypoint_paths(starts: torch.Tensor, agent_mask: torch.Tensor, seeds, *, T: int,
                          dt: float, u_max: float, lengths=(1.0, 1.0),
                          margin: float = 0.0) -> torch.Tensor:
    """Straight legs at the speed bound through seeded uniform waypoints (module docstring).

    Args:
        starts: ``(S, M, 2)`` start positions; real agents' starts must lie in the domain.
        agent_mask: ``(S, M)`` bool, agent ``m`` is real.
        seeds: ``(S,)`` non-negative int per-setup seeds (tensor or array-like); the real agent
            of rank ``k`` in setup ``s`` draws from ``numpy.random.default_rng([seeds[s], 0, k])``.
        T: time steps (positions ``t = 0 .. T-1``, ``x_0`` the start).
        dt, u_max: step duration and speed bound; every step is at most ``u_max dt`` long.
        lengths: the domain's side lengths ``(L1, L2)``.
        margin: waypoints are uniform in ``[margin L1, (1 - margin) L1] x [margin L2,
            (1 - margin) L2]``; ``0 <= margin < 0.5``.

    Returns:
        positions ``(S, M, T, 2)`` in the dtype and on the device of ``starts``; padded agents
        stay at their start.

    Raises:
        ValueError: a bad ``T``, ``dt``, ``u_max``, ``lengths``, ``margin`` or ``seeds``, a mask
            of the wrong shape, or a real start outside the domain.
    """
    T, step, lengths = check_path_arguments(T, dt, u_max, lengths)
    if isinstance(margin, bool) or not isinstance(margin, numbers.Real) \
            or not 0.0 <= float(margin) < 0.5:
        raise ValueError(f"margin must be a number in [0, 0.5), got {margin!r}")
    x0, mask = check_starts(starts, agent_mask, lengths)
    S, M, _ = x0.shape
    seed_list = check_seeds(seeds, S)
    size = np.array(lengths)
    lo, hi = size * float(margin), size * (1.0 - float(margin))
    s_t = np.arange(T) * step
    out = np.broadcast_to(x0[:, :, None, :], (S, M, T, 2)).copy()
    for s in range(S):
        for k, m in enumerate(np.flatnonzero(mask[s])):
            rng = np.random.default_rng([seed_list[s], WAYPOINT_STREAM, k])
            vertices = _waypoint_agent(x0[s, m], rng, lo, hi, s_t[-1])
            out[s, m] = _polyline_at(vertices, s_t)
    out = np.clip(out, 0.0, size)  # float rounding only: every vertex is inside
    result = torch.as_tensor(out, dtype=starts.dtype, device=starts.device)
    padded = torch.as_tensor(~mask, device=starts.device)
    result[padded] = starts.detach()[padded].unsqueeze(1).expand(-1, T, -1)
    return result
