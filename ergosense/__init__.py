"""ergosense: multi-objective sparse-sensing ergodic search (MO-SS-E), batched in PyTorch.

The architecture, by package:

- :mod:`ergosense.core` — the engine: basis and metric, dynamics and boundary, the batched
  :class:`Problem`, relaxed sensing decisions, objectives, the :class:`Solver`, the optimisation
  problems (:func:`optimise_plain`, :func:`optimise_mosse`, :func:`polish`), evaluation;
- :mod:`ergosense.sampling` — choosing binary samples (uniform, heuristic, greedy, top-lambda,
  systematic, random; per-sensor quotas);
- :mod:`ergosense.paths` — geometric baseline trajectories (lawnmower, random waypoints);
- :mod:`ergosense.methods` — the method registry and :func:`solve`;
- :mod:`ergosense.combine` — the combined map (MO-ES, Pareto, TOPSIS;
  :func:`ergosense.combine.combine`);
- :mod:`ergosense.maps` — synthetic, terrain and user maps, inaccurate priors;
- :mod:`ergosense.mission` — closed-loop missions (:func:`run_mission`): measure, update the
  belief, replan;
- :mod:`ergosense.belief` — Gaussian-process beliefs over the maps (exact and reduced-rank);
- :mod:`ergosense.experiment` / :mod:`ergosense.report` — sweeps, result files, tables, figures;
- :mod:`ergosense.cli` — the ``ergosense`` and ``ergosense-collect`` commands.

``__all__`` is the public API a user needs: building a problem, solving and evaluating it, the
solver object, the combined map's settings, closed-loop missions and their belief, and the
registries that extend the methods and dynamics. The packages hold the rest.
"""

from . import belief, combine, mission
from .combine import Combination, CombineSettings
from .core.basis import Domain
from .core.dynamics import Dynamics, dynamics_names, register_dynamics
from .core.evaluate import Evaluation, evaluate
from .core.metric import ergodic_metric, score_trajectory
from .core.objective import ObjectiveSettings
from .core.optimise import Trajectory, optimise_mosse, optimise_plain, polish
from .core.problem import Problem, make_problem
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
from .mission import MapBelief, Mission, MissionSettings, run_mission

__version__ = "0.2.0"

__all__ = [
    "__version__",
    # a problem: maps, teams, budgets
    "Domain", "Problem", "make_problem",
    # solving and scoring it
    "solve", "Plan", "method_names", "plain_trajectory", "SolverSettings", "ObjectiveSettings",
    "evaluate", "Evaluation", "score_trajectory", "ergodic_metric",
    # the solver object underneath
    "Solver", "SolverResult", "SolverState", "Plateau", "Trajectory", "optimise_plain",
    "optimise_mosse", "polish",
    # the combined map (ergosense.combine)
    "combine", "Combination", "CombineSettings",
    # closed-loop missions and their belief (ergosense.mission, ergosense.belief)
    "mission", "run_mission", "MissionSettings", "Mission", "MapBelief", "belief",
    # extending: methods, paths, samplers, dynamics
    "MethodSpec", "SolveContext", "register_method", "register_path", "register_sampler",
    "Dynamics", "dynamics_names", "register_dynamics",
]
