"""Sample choice: turning a trajectory (and relaxed decisions) into exactly ``n`` binary samples.

``uniform``/``heuristic`` (:mod:`.baselines`), ``greedy`` (:mod:`.greedy`), top-``lambda``
projection (:mod:`.projection`) and systematic rounding (:mod:`.systematic`), with the
per-sensor quotas of an allocation (:mod:`.quotas`).
"""
