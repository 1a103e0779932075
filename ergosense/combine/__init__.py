"""The combined map ``xi'`` (SPEC 6): MO-ES candidates, Pareto filter, TOPSIS choice.

:mod:`.nsga2` (pymoo) is imported on first use, not with the package: pymoo and the scipy
modules it loads cost about a second of every process start.
"""

from .moes import Combination, CombineSettings, candidate_weights, combine, mo_es, nsga2_search

__all__ = ["CombineSettings", "Combination", "candidate_weights", "combine", "hypervolume",
           "mo_es", "nsga2_search", "reference_point"]

_FROM_NSGA2 = ("hypervolume", "reference_point")


def __getattr__(name: str):
    if name in _FROM_NSGA2:
        from . import nsga2

        return getattr(nsga2, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
