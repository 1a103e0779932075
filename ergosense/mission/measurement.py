"""The measurement model of a mission (SPEC 10): what a sample of sensor ``i`` at ``x`` returns.

    y = phi_i(x) + s_i * scale_i * eps,     eps ~ N(0, 1),

with ``phi_i(x)`` the TRUE map at the cell containing ``x`` (the planner never sees it),
``s_i = closed_loop.noise[i]`` and ``scale_i`` the maximum of the setup's PRIOR map ``i`` (a scale
the planner knows). Only the sensor that sampled observes. The noise is drawn once per setup from
``numpy.random.default_rng([seed, setup, 6, m])`` (stream 6 of
:data:`ergosense.core.seeding.DIRECT_STREAMS`) for agent ``m`` as an ``(T, N)`` field, so a
sample at (agent, time, sensor) has the same noise whatever the method or budget (common random
numbers: paired comparisons), and padding a team changes nothing. Prior sample sites
(``closed_loop.prior_samples``) are uniform in the domain from ``default_rng([seed, setup, 7])``,
their noise from ``default_rng([seed, setup, 8])``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..core.basis import Domain
from ..core.seeding import DIRECT_STREAMS


@dataclass
class Observations:
    """Padded observations per (element, sensor) batch element ``b = e N + i``.

    Attributes:
        x: ``(B, n, 2)`` sample positions; y: ``(B, n)`` measured values; mask: ``(B, n)``.
    """

    x: torch.Tensor
    y: torch.Tensor
    mask: torch.Tensor


def map_values(maps: torch.Tensor, x: torch.Tensor, lengths) -> torch.Tensor:
    """Values ``(B, P)`` of grid maps ``(B, G1, G2)`` at the cells containing points
    ``(B, P, 2)`` (points outside the domain take the nearest border cell)."""
    B, G1, G2 = maps.shape
    return torch.gather(maps.reshape(B, G1 * G2), 1, Domain(*lengths).cell_index(x, (G1, G2)))


def noise_field(seed: int, setup_ids, M: int, T: int, N: int) -> np.ndarray:
    """Standard normal noise ``(S, M, T, N)`` per setup and agent (module docstring)."""
    stream = DIRECT_STREAMS["measurement_noise"]
    return np.stack([
        np.stack([np.random.default_rng([int(seed), int(s), stream, m]).standard_normal((T, N))
                  for m in range(M)])
        for s in setup_ids
    ]) if len(setup_ids) else np.zeros((0, M, T, N))


def measure(positions: torch.Tensor, samples: torch.Tensor, true_maps: torch.Tensor,
            scale: torch.Tensor, noise: torch.Tensor, eps: torch.Tensor, lengths) -> Observations:
    """The observations of binary ``samples`` along ``positions`` (module docstring).

    Args:
        positions: ``(E, M, T, 2)``; samples: ``(E, M, T, N)`` bool (real agents only).
        true_maps: ``(E, N, G1, G2)``; scale: ``(E, N)``; noise: ``(N,)`` relative stds;
        eps: ``(E, M, T, N)`` standard normal noise of every possible sample.
    Returns:
        :class:`Observations` with ``B = E N`` elements, padded to the largest count.
    """
    E, M, T, N = samples.shape
    pts = positions[:, :, :T].reshape(E, M * T, 2).to(torch.float64)
    flat = samples.reshape(E, M * T, N)
    counts = flat.sum(1)  # (E, N)
    n = int(counts.max()) if counts.numel() else 0
    x = torch.zeros(E, N, n, 2, dtype=torch.float64)
    y = torch.zeros(E, N, n, dtype=torch.float64)
    mask = torch.zeros(E, N, n, dtype=torch.bool)
    truth = map_values(true_maps.reshape(E * N, *true_maps.shape[-2:]).to(torch.float64),
                       pts.repeat_interleave(N, 0), lengths).reshape(E, N, M * T)
    sd = (noise.to(torch.float64)[None, :] * scale.to(torch.float64))  # (E, N)
    e_flat = eps.reshape(E, M * T, N).to(torch.float64)
    for e in range(E):
        for i in range(N):
            where = torch.nonzero(flat[e, :, i]).flatten()
            k = len(where)
            x[e, i, :k] = pts[e, where]
            y[e, i, :k] = truth[e, i, where] + sd[e, i] * e_flat[e, where, i]
            mask[e, i, :k] = True
    return Observations(x.reshape(E * N, n, 2), y.reshape(E * N, n), mask.reshape(E * N, n))


def prior_observations(seed: int, setup_ids, element_setup, count: int, true_maps, scale,
                       noise, lengths) -> Observations:
    """``count`` seeded prior sample sites per (setup, sensor), measured (module docstring);
    the elements of one setup share them. ``true_maps`` ``(E, N, G1, G2)``."""
    E, N = true_maps.shape[:2]
    L = np.asarray(lengths, dtype=np.float64)
    sites, eps = {}, {}
    for s in np.unique(setup_ids):
        rng = np.random.default_rng([int(seed), int(s), DIRECT_STREAMS["prior_sites"]])
        sites[s] = rng.uniform(0, 1, (N, count, 2)) * L
        rng = np.random.default_rng([int(seed), int(s), DIRECT_STREAMS["prior_site_noise"]])
        eps[s] = rng.standard_normal((N, count))
    ids = np.asarray(setup_ids)[np.asarray(element_setup)]
    x = torch.as_tensor(np.stack([sites[s] for s in ids]))  # (E, N, count, 2)
    e = torch.as_tensor(np.stack([eps[s] for s in ids]))
    truth = map_values(true_maps.reshape(E * N, *true_maps.shape[-2:]).to(torch.float64),
                       x.reshape(E * N, count, 2), lengths).reshape(E, N, count)
    sd = noise.to(torch.float64)[None, :, None] * scale.to(torch.float64)[..., None]
    return Observations(x.reshape(E * N, count, 2), (truth + sd * e).reshape(E * N, count),
                        torch.ones(E * N, count, dtype=torch.bool))


def concat(a: Observations, b: Observations) -> Observations:
    """The observations of both (per batch element, padded)."""
    return Observations(torch.cat([a.x, b.x], 1), torch.cat([a.y, b.y], 1),
                        torch.cat([a.mask, b.mask], 1))
