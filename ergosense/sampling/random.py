"""Uniformly random measurement choices: the sampling part of a random baseline.

Samples are bool ``(S, M, T, N)``: ``[s, m, t, i]`` is true when agent ``m`` of setup ``s``
measures with sensor ``i`` at time ``t``. Only the onboard sensors (``sensor_mask (S, M, N)``) of
real agents (``agent_mask (S, M)``) measure, and setup ``s`` takes exactly ``n_samples[s]``
samples.

- ``exclusive=True`` (at most one sensor per agent and time): ``n`` distinct (agent, time) slots
  uniformly without replacement among the slots of the real agents that carry at least one
  sensor, each slot measuring with one of its agent's onboard sensors chosen uniformly.
- ``exclusive=False``: ``n`` distinct (agent, time, sensor) triples uniformly without replacement
  among the onboard triples of the real agents.

Draws: the real agent of rank ``k`` among its setup's real agents (by index) owns the generator
``numpy.random.default_rng([seed, 1, k])`` and draws, for each of its ``T`` slots, an independent
uniform key (one per sensor when not exclusive) and, when exclusive, a uniform number that picks
its sensor. The ``n`` smallest keys of the setup win, which is a uniform draw without
replacement. Nothing depends on the padding, the batch, or ``n``: a larger ``n`` keeps the samples
of a smaller one and adds to them.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.validation import check_agent_mask, check_counts, check_integer, check_seeds

SAMPLE_STREAM = 1
"""The stream index of :func:`random_samples` in an agent's seed ``[seed, stream, k]``."""


def random_samples(sensor_mask: torch.Tensor, agent_mask: torch.Tensor, n_samples, seeds, *,
                   T: int, exclusive: bool = True) -> torch.Tensor:
    """Uniformly random samples, seeded per setup and agent (module docstring).

    Args:
        sensor_mask: ``(S, M, N)`` bool, agent ``m`` carries sensor ``i``.
        agent_mask: ``(S, M)`` bool, agent ``m`` is real.
        n_samples: ``(S,)`` non-negative ints, the samples each setup takes (tensor or
            array-like).
        seeds: ``(S,)`` non-negative int per-setup seeds (tensor or array-like).
        T: time steps.
        exclusive: at most one sensor per agent and time.

    Returns:
        bool ``(S, M, T, N)`` on the device of ``sensor_mask``.

    Raises:
        ValueError: masks of the wrong shape or dtype, bad ``n_samples``, ``seeds`` or ``T``, or
            ``n_samples[s]`` above setup ``s``'s capacity (its real agents' slots with an
            onboard sensor when exclusive, its onboard triples otherwise, times ``T``).
    """
    if not isinstance(sensor_mask, torch.Tensor) or sensor_mask.dtype != torch.bool:
        raise ValueError(f"sensor_mask must be a bool torch tensor (S, M, N), got "
                         f"{getattr(sensor_mask, 'dtype', type(sensor_mask).__name__)}")
    if sensor_mask.ndim != 3:
        raise ValueError(
            f"sensor_mask must have shape (S, M, N), got {tuple(sensor_mask.shape)}"
        )
    S, M, N = sensor_mask.shape
    T = check_integer(T, name="T (time steps)", minimum=1)
    mask = check_agent_mask(agent_mask, S, M)
    counts = check_counts(n_samples, S, "n_samples")
    seed_list = check_seeds(seeds, S)
    onboard = sensor_mask.detach().cpu().numpy() & mask[:, :, None]
    out = np.zeros((S, M, T, N), dtype=bool)
    for s in range(S):
        real = np.flatnonzero(mask[s])
        n = int(counts[s])
        capacity = T * int((onboard[s].any(-1) if exclusive else onboard[s]).sum())
        if n > capacity:
            unit = "(agent, time) slots with an onboard sensor" if exclusive \
                else "onboard (agent, time, sensor) triples"
            raise ValueError(
                f"n_samples[{s}] = {n} exceeds the capacity of setup {s}: {capacity} {unit}"
            )
        if n == 0:
            continue
        keys = np.full((real.size, T, N), np.inf)
        choice = np.zeros((real.size, T), dtype=np.int64)
        for k, m in enumerate(real):
            rng = np.random.default_rng([seed_list[s], SAMPLE_STREAM, k])
            sensors = np.flatnonzero(onboard[s, m])
            if exclusive:
                key = rng.random(T)
                pick = np.minimum((rng.random(T) * max(sensors.size, 1)).astype(np.int64),
                                  max(sensors.size - 1, 0))
                if sensors.size:
                    choice[k] = sensors[pick]
                    keys[k, :, 0] = key
            else:
                key = rng.random((T, N))
                keys[k][:, sensors] = key[:, sensors]
        flat = keys[:, :, 0].ravel() if exclusive else keys.ravel()
        win = np.argpartition(flat, n - 1)[:n]
        if exclusive:
            k, t = np.unravel_index(win, (real.size, T))
            out[s, real[k], t, choice[k, t]] = True
        else:
            k, t, i = np.unravel_index(win, (real.size, T, N))
            out[s, real[k], t, i] = True
    return torch.as_tensor(out, device=sensor_mask.device)
