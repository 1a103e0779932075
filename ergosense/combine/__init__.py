"""The combined map ``xi'`` (SPEC 6): MO-ES candidates, Pareto filter, TOPSIS choice."""

from .moes import Combination, CombineSettings, candidate_weights, combine, mo_es

__all__ = ["CombineSettings", "Combination", "candidate_weights", "combine", "mo_es"]
