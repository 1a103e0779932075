"""Per-setup seeds: every random draw of a setup comes from its own seed and a stream number.

``setup_seed(settings_seed, setup_seed, stream)`` mixes the solver's seed, the setup's seed and a
stream (``numpy.random.SeedSequence``), so a setup's draws never depend on the other setups of
its batch. Streams in use: 0 initial control parameters, 1 initial sensing logits, 2 the
heuristic's Gumbel keys, 3 random-waypoint paths, 4 random samples, 5 NSGA-II's search.
:data:`DIRECT_STREAMS` are the streams of a mission's draws
(:mod:`ergosense.mission.measurement`), which seed ``numpy.random.default_rng`` with
``[config seed, setup, stream, ...]`` directly (not through :func:`setup_seed`): 6 measurement
noise, 7 prior sample sites, 8 their noise. :data:`PRIOR_STREAMS` are the direct streams of the
inaccurate priors (:mod:`ergosense.maps.perturb`), one per ``prior.model``.
"""

from __future__ import annotations

import numpy as np

STREAMS = {"controls": 0, "logits": 1, "heuristic": 2, "waypoints": 3, "random_samples": 4,
           "nsga2": 5}
DIRECT_STREAMS = {"measurement_noise": 6, "prior_sites": 7, "prior_site_noise": 8}
PRIOR_STREAMS = {"prior_multiplicative": 3, "prior_additive": 9, "prior_shift": 10}


def setup_seed(settings_seed: int, setup_seed: int, stream: int | str) -> int:
    """A 32-bit seed for one setup's draws from ``stream`` (an int or a :data:`STREAMS` name)."""
    s = STREAMS[stream] if isinstance(stream, str) else int(stream)
    return int(np.random.SeedSequence([int(settings_seed), int(setup_seed), s])
               .generate_state(1)[0])
