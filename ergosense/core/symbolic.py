"""The symbolic dimensions of a compiled step that serves every batch and team size.

A package built with ``CompileOptions(persist=True, dynamic=True)`` (:mod:`.compiled`,
:mod:`.artifacts`) is one step whose batch axis (``"batch"``: the first axis of every
per-setup tensor of the step's state and of the objective's data) and agent axis (``"agents"``)
are symbolic, so one package serves every number of setups and every team size. The axes are
named by the layouts of the tensors, not found by their sizes (a team of 3 agents with 3
sensors has two axes of size 3, one of them symbolic).
"""

from __future__ import annotations

import torch
from torch.utils import _pytree as pytree

from .objective import AGENT_AXIS, SHARED, ObjectiveData
from .step import StepState

# the agent axis of each optimised parameter: ``v`` ``(S, M, T-1, C)``, ``z`` ``(S, N + 1, M, T)``
PARAM_AGENT_AXIS = {"v": 1, "z": 2}


def symbolic_dims(state: StepState, data: ObjectiveData) -> dict:
    """``{id(tensor): (tensor, {axis: name})}``: the batch axis of every per-setup tensor of
    ``state`` and ``data``, the agent axis of the parameters, their moments and last finite
    copies and of the data that have one. A team of one agent keeps its size (a capture
    specialises sizes 0 and 1): a package of single agents serves single agents."""
    teams = int(data.agent_mask.shape[1]) > 1
    named = {}

    def mark(t, agent_axis=None):
        if t is not None and t.dim():
            agents = {agent_axis: "agents"} if teams and agent_axis is not None else {}
            named[id(t)] = (t, {0: "batch", **agents})

    for group in (state.params, state.exp_avg, state.exp_avg_sq, state.held):
        for k, t in group.items():
            mark(t, PARAM_AGENT_AXIS.get(k))
    for t in (state.diverged, state.stopped, state.diverged_at, state.stopped_at, state.loss,
              *pytree.tree_leaves(state.rules)):
        mark(t)
    for k, t in data._asdict().items():
        if k not in SHARED:
            mark(t, AGENT_AXIS.get(k))
    return named


def shape_key(t: torch.Tensor, dims: dict | None) -> tuple:
    """``t``'s shape and dtype for a package key, a symbolic axis by its name."""
    named = (dims or {}).get(id(t), (None, {}))[1]
    return tuple(named.get(i, n) for i, n in enumerate(t.shape)), str(t.dtype)
