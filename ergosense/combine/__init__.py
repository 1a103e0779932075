"""The combined map ``xi'`` (SPEC 6): MO-ES candidates, Pareto filter, TOPSIS choice."""

from .moes import Combination, CombineSettings, candidate_weights, combine, mo_es, nsga2_search
from .nsga2 import hypervolume, reference_point

__all__ = ["CombineSettings", "Combination", "candidate_weights", "combine", "hypervolume",
           "mo_es", "nsga2_search", "reference_point"]
