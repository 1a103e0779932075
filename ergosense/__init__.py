"""ergosense: multi-objective sparse-sensing ergodic search (MO-SS-E), batched in PyTorch."""

from .basis import Domain, FourierBasis
from .evaluate import Evaluation, evaluate
from .methods import Plan, Trajectory, method_names, plain_trajectory, solve
from .metric import ergodic_metric, score_trajectory
from .objective import ObjectiveWeights
from .problem import Problem, make_problem, random_starts, sample_count
from .solver import SolverSettings

__version__ = "0.1.0"

__all__ = [
    "Domain", "FourierBasis", "Evaluation", "evaluate", "Plan", "Trajectory", "method_names",
    "plain_trajectory", "solve", "ergodic_metric", "score_trajectory", "ObjectiveWeights",
    "Problem", "make_problem", "random_starts", "sample_count", "SolverSettings", "__version__",
]
