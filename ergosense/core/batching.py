"""Solving a padded batch one team size (and one chunk) at a time.

A :class:`~ergosense.core.problem.Problem` pads every team to the largest one in the batch, ``M``.
Padded agents contribute exactly nothing to any objective, but they still cost compute: a batch
of teams of 3..10 padded to 10 holds 1.54x the real agent-steps. Because every setup's
optimisation is independent of the rest of its batch (element-wise Adam, per-setup seeds drawn
per agent), the setups of each team size can be solved as their own batch, trimmed to their own
``M``, and reassembled: the same numbers without the padding cost.

Very large batches also cost more per agent-step (their temporaries leave the cache), so each
team-size group is further cut into near-equal chunks of at most ``chunk_points`` agent-steps
(``setups x M x T``); the default ``chunk_points = 50000`` and the measurements behind it are in
``benchmarks/README.md``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from .problem import Problem
from .solver import SolverResult


def needs_grouping(problem: Problem, chunk_points: int) -> bool:
    """Whether ``problem`` mixes team sizes or (with ``chunk_points > 0``) holds more than
    ``chunk_points`` agent-steps in more than one setup."""
    sizes = problem.team_sizes
    if bool((sizes != sizes[0]).any()):
        return True
    points = problem.n_setups * problem.max_agents * problem.T
    return chunk_points > 0 and problem.n_setups > 1 and points > chunk_points


def team_size_chunks(problem: Problem, chunk_points: int = 0,
                     pack_points: int = 0) -> list[np.ndarray]:
    """Setup indices of each team-size group, cut into near-equal chunks of at most
    ``chunk_points`` agent-steps (``0``: one chunk per team size). Ascending team size.

    ``pack_points > 0`` first packs consecutive team sizes into one group (padded to its
    largest team) while the padded agent-steps it adds stay within ``pack_points`` and the group
    within ``chunk_points``: every batch has a fixed cost per iteration (op dispatch, Python),
    worth about ``pack_points`` agent-steps of computation, so small groups are cheaper padded
    together than one by one (``benchmarks/README.md``).
    """
    sizes = problem.team_sizes.cpu().numpy()
    T = problem.T
    groups = []  # (members, largest team)
    for g in np.unique(sizes):
        members = np.flatnonzero(sizes == g)
        if groups and pack_points > 0:
            prev, _ = groups[-1]
            waste = int((int(g) - sizes[prev]).sum()) * T
            total = (len(prev) + len(members)) * int(g) * T
            if waste <= pack_points and (chunk_points <= 0 or total <= chunk_points):
                groups[-1] = (np.concatenate([prev, members]), int(g))
                continue
        groups.append((members, int(g)))
    chunks = []
    for members, g in groups:
        per_chunk = len(members)
        if chunk_points > 0:
            per_chunk = max(1, chunk_points // (g * T))
        n_chunks = math.ceil(len(members) / per_chunk)
        chunks += [c for c in np.array_split(members, n_chunks) if len(c)]
    return chunks


def by_setup_chunks(problem: Problem, chunk_points: int, score, *tensors: torch.Tensor):
    """``score(sub_problem, *sub_tensors)`` on consecutive chunks of setups of at most
    ``chunk_points`` agent-steps (at least one setup each; padded agent columns trimmed), for
    per-setup work whose memory grows with the batch; ``tensors`` ``(S, M, T, ...)``. Returns
    the list of the chunks' results, or ``None`` when the whole batch fits in one chunk."""
    S, M, T = tensors[0].shape[:3]
    per = max(1, chunk_points // max(1, M * T))
    if S <= per:
        return None
    parts = []
    for a in range(0, S, per):
        sub = problem.select(slice(a, a + per))
        parts.append(score(sub, *(t[a:a + per, :sub.max_agents] for t in tensors)))
    return parts


def by_team_size(problem: Problem, run, chunk_points: int = 0, pack_points: int = 0):
    """Run ``run(sub_problem, index)`` on each chunk of :func:`team_size_chunks` (with
    ``chunk_points`` and ``pack_points``) and reassemble.

    ``run`` returns ``(agent_arrays, records)``: tensors ``(S_g, M_g, ...)`` with an agent axis
    (padded back with zeros, positions with the start) and a dict of
    :class:`~ergosense.core.solver.SolverResult` (or ``None``) by name. Returns the agent tensors
    over the whole batch and each record merged over it (:func:`merge_records`; ``None`` where
    a chunk had none).
    """
    S, M = problem.n_setups, problem.max_agents
    agent_out, parts = {}, {}
    for idx in team_size_chunks(problem, chunk_points, pack_points):
        sub = problem.select(idx)
        agents, records = run(sub, idx)
        where = torch.as_tensor(idx, device=problem.device)
        for k, v in agents.items():
            if k not in agent_out:  # padded agents are filled in below
                agent_out[k] = torch.zeros((S, M, *v.shape[2:]), dtype=v.dtype, device=v.device)
            agent_out[k][where, : v.shape[1]] = v
        for k, rec in records.items():
            parts.setdefault(k, []).append((idx, rec))
    # padded agents (also those inside a packed batch) come back at their start, zeros elsewhere
    pad = ~problem.agent_mask
    if bool(pad.any()):
        for k, full in agent_out.items():
            if k == "positions":
                full[pad] = problem.starts[:, :, None, :].expand_as(full)[pad]
            else:
                full[pad] = 0
    merged = {k: None if any(r is None for _, r in p) else merge_records(p, S)
              for k, p in parts.items()}
    return agent_out, merged


def merge_records(parts, S: int) -> SolverResult:
    """One record over ``S`` setups from ``(index, record)`` parts; a per-setup entry never
    written is NaN (floats), ``False`` or ``-1``; ``iterations`` is the largest part's."""
    arrays, history = {}, None
    for idx, rec in parts:
        for k, v in rec.per_setup().items():
            v = np.asarray(v)
            if k not in arrays:
                fill = {"b": False, "i": -1, "u": 0}.get(v.dtype.kind, np.nan)
                arrays[k] = np.full(S, fill, dtype=v.dtype if v.dtype.kind in "biu" else float)
            arrays[k][idx] = v
        if rec.history.size:
            history = np.full((len(rec.history), S), np.nan) if history is None else history
            history[:, idx] = rec.history
    return SolverResult.from_setup_arrays(arrays, max(r.iterations for _, r in parts), history)


def grouped_solve(problem: Problem, settings, solve_chunk, assemble, agent_fields: tuple,
                  record_fields: tuple):
    """The one adapter that solves ``problem`` per team size and chunk, or ``None`` when
    ``settings.grouped`` is off or the batch needs no grouping (:func:`needs_grouping`).

    ``solve_chunk(sub, idx, flat)`` solves the sub-batch ``sub`` (setups ``idx``, agents
    trimmed) with ``flat`` = ``settings`` without grouping and returns an object whose
    attributes ``agent_fields`` are tensors ``(S_g, M_g, ...)`` (or ``None``) and
    ``record_fields`` solver records (or ``None``); ``assemble(agents, records)`` builds the
    whole batch's result from the dicts :func:`by_team_size` reassembles.
    """
    if not (settings.grouped and needs_grouping(problem, settings.chunk_points)):
        return None
    flat = replace(settings, grouped=False)

    def run(sub, idx):
        out = solve_chunk(sub, idx, flat)
        agents = {k: getattr(out, k) for k in agent_fields if getattr(out, k) is not None}
        return agents, {k: getattr(out, k) for k in record_fields}

    agents, records = by_team_size(problem, run, settings.chunk_points, settings.pack_points)
    return assemble(agents, records)
