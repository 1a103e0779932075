"""ergosense: multi-objective sparse-sensing ergodic search (MO-SS-E), batched in PyTorch.

The architecture, by package:

- :mod:`ergosense.core` — the engine: basis and metric, dynamics and boundary, the batched
  :class:`Problem`, relaxed sensing decisions, objectives, the :class:`Solver`, the optimisation
  problems (:func:`optimise_plain`, :func:`optimise_mosse`, :func:`polish`), evaluation;
- :mod:`ergosense.sampling` — choosing binary samples (uniform, heuristic, greedy, top-lambda,
  systematic);
- :mod:`ergosense.methods` — the method registry and :func:`solve`;
- :mod:`ergosense.combine` — the combined map (MO-ES, Pareto, TOPSIS);
- :mod:`ergosense.maps` — synthetic, terrain and user maps;
- :mod:`ergosense.experiment` / :mod:`ergosense.report` — sweeps, result files, tables, figures;
- :mod:`ergosense.cli` — the ``ergosense`` and ``ergosense-collect`` commands.
"""

from .combine import Combination, CombineSettings, combine
from .core.basis import Domain, FourierBasis
from .core.dynamics import Dynamics, dynamics_names, make_dynamics, register_dynamics
from .core.evaluate import Evaluation, evaluate
from .core.metric import ergodic_metric, score_trajectory
from .core.objective import ObjectiveSettings
from .core.optimise import Trajectory, optimise_mosse, optimise_plain, polish
from .core.problem import Problem, make_problem, random_starts, sample_count
from .core.solver import Plateau, Solver, SolverResult, SolverSettings, SolverState
from .methods import (
    MethodSpec,
    Plan,
    SolveContext,
    method_names,
    plain_trajectory,
    register_method,
    register_path,
    register_sampler,
    solve,
)

__version__ = "0.2.0"

__all__ = [
    "Combination", "CombineSettings", "Domain", "Dynamics", "Evaluation", "FourierBasis",
    "MethodSpec", "ObjectiveSettings", "Plan", "Plateau", "Problem", "SolveContext", "Solver",
    "SolverResult", "SolverSettings", "SolverState", "Trajectory", "__version__", "combine",
    "dynamics_names", "ergodic_metric", "evaluate", "make_dynamics", "make_problem",
    "method_names", "optimise_mosse", "optimise_plain", "plain_trajectory", "polish",
    "random_starts", "register_dynamics", "register_method", "register_path",
    "register_sampler", "sample_count", "score_trajectory", "solve",
]
