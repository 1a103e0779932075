"""Solver results as the arrays of a cache entry (:mod:`.cache`) and back.

A :class:`~ergosense.methods.Plan` or :class:`~ergosense.core.optimise.Trajectory` is stored as
its tensors (those present, as contiguous numpy arrays, so a computed and a read entry are the
same arrays) and its solver records as ``<prefix>_<key>`` per-setup arrays plus
``<prefix>_iterations``; reading gives tensors of the problem's dtype and device back.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.optimise import Trajectory
from ..core.problem import Problem
from ..core.solver import SolverResult
from ..methods import Plan


def plan_to_arrays(plan: Plan) -> dict:
    """The arrays of a :class:`~ergosense.methods.Plan` as cached (inverse:
    :func:`plan_from_arrays`): its tensors where present, ``record_*`` and ``polish_*`` its
    records."""
    arrays = _tensor_arrays(plan, ("positions", "samples", "relaxed", "parameters", "logits"))
    for prefix, record in (("record", plan.record), ("polish", plan.polish_record)):
        arrays.update(_record_arrays(record, prefix))
    return arrays


def plan_from_arrays(arr: dict, method: str, problem: Problem) -> Plan:
    return Plan(method=method, positions=_tensor_from(arr, "positions", problem),
                samples=_tensor_from(arr, "samples", problem, torch.bool),
                relaxed=_tensor_from(arr, "relaxed", problem),
                parameters=_tensor_from(arr, "parameters", problem),
                logits=_tensor_from(arr, "logits", problem),
                record=_record_from(arr, "record"), polish_record=_record_from(arr, "polish"))


def trajectory_to_arrays(t: Trajectory) -> dict:
    """The arrays of a :class:`Trajectory` as cached (the inverse of
    :func:`trajectory_from_arrays`): positions, parameters, decisions and logits where present,
    ``record_*`` the per-setup record."""
    return {**_tensor_arrays(t, ("positions", "parameters", "decisions", "logits")),
            **_record_arrays(t.record, "record")}


def trajectory_from_arrays(arr: dict, problem: Problem) -> Trajectory:
    """A :class:`Trajectory` from cached arrays (``record_*`` the per-setup record)."""
    return Trajectory(positions=_tensor_from(arr, "positions", problem),
                      parameters=_tensor_from(arr, "parameters", problem),
                      record=_record_from(arr, "record"),
                      decisions=_tensor_from(arr, "decisions", problem),
                      logits=_tensor_from(arr, "logits", problem))


def _tensor_arrays(result, names) -> dict:
    """``result``'s tensors ``names`` that are present, as contiguous numpy arrays (as a cache
    file gives them back, so a computed and a read entry are the same arrays)."""
    return {name: np.ascontiguousarray(getattr(result, name).detach().cpu().numpy())
            for name in names if getattr(result, name) is not None}


def _tensor_from(arr: dict, name: str, problem: Problem, dtype=None):
    """Cached array ``name`` as a tensor of ``problem``'s dtype (or ``dtype``) and device, or
    ``None`` where absent."""
    return (None if name not in arr else torch.as_tensor(
        arr[name], dtype=problem.dtype if dtype is None else dtype, device=problem.device))


def _record_arrays(record: SolverResult | None, prefix: str) -> dict:
    """A solver record's per-setup arrays as ``<prefix>_<key>``, its iteration count as
    ``<prefix>_iterations`` (nothing for ``None``)."""
    if record is None:
        return {}
    return {**{f"{prefix}_{k}": v for k, v in record.per_setup().items()},
            f"{prefix}_iterations": np.array(record.iterations)}


def _record_from(arr: dict, prefix: str) -> SolverResult | None:
    """The inverse of :func:`_record_arrays` (``None`` where the record is absent)."""
    count = f"{prefix}_iterations"
    if count not in arr:
        return None
    fields = {k[len(prefix) + 1:]: v for k, v in arr.items()
              if k.startswith(f"{prefix}_") and k != count}
    return SolverResult.from_setup_arrays(fields, int(arr[count]))
