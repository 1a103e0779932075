"""Method registry: a method is a declared :class:`MethodSpec` or a function, found by name.

A :class:`MethodSpec` names its parts:

- ``trajectory``: ``"plain"`` (the plain ergodic trajectory on the combined map ``xi'``, shared by
  every method of a cell that uses it), ``"mosse"`` (MO-SS-E's joint optimisation, SPEC 5), or a
  registered geometric path (:func:`register_path`, e.g. ``"lawnmower"``);
- ``samples``: a registered sample chooser (:func:`register_sampler`: ``uniform``, ``heuristic``,
  ``greedy``, ``top_lambda``, ``systematic``, ``random``);
- ``allocation``: how ``top_lambda`` and ``greedy`` split the samples over sensors (``free``,
  ``equal``, ``weights``; :mod:`ergosense.sampling.quotas`);
- ``targets``: the joint problem's per-sensor sample targets (``None``: the team total only;
  ``"equal"`` / ``"weights"``: per-sensor quotas, see :func:`ergosense.core.objective.
  mosse_objective`);
- ``polish``: re-optimise the controls with the chosen samples fixed (:func:`ergosense.core.
  optimise.polish`).

A function method is ``fn(problem, settings, context) -> Plan`` (``context`` a
:class:`SolveContext`). Registering from outside the package::

    import ergosense as es
    es.register_method("mosse_weights_systematic",
                       es.MethodSpec(trajectory="mosse", samples="systematic", targets="weights"))

after which ``es.solve(problem, "mosse_weights_systematic")`` and the Hydra app's
``method=mosse_weights_systematic`` run it (the app imports plugin modules named in the
``ERGOSENSE_PLUGINS`` environment variable or the ``ergosense.plugins`` entry-point group).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ..sampling.quotas import ALLOCATIONS

TRAJECTORIES = ("plain", "mosse")  # the optimised trajectories; geometric paths are registered
TARGETS = (None, "equal", "weights")


@dataclass(frozen=True)
class MethodSpec:
    """A method declared by its parts (module docstring)."""

    trajectory: str = "plain"
    samples: str = "uniform"
    allocation: str = "free"
    targets: str | None = None
    polish: bool = False
    description: str = ""

    def check(self, name: str) -> MethodSpec:
        """``self`` if its parts exist and fit together, else a ``ValueError`` naming them."""
        where = f"method {name!r}"
        paths = path_names()
        if self.trajectory not in (*TRAJECTORIES, *paths):
            raise ValueError(f"{where}: unknown trajectory {self.trajectory!r}; expected one of "
                             f"{[*TRAJECTORIES, *paths]}")
        if self.samples not in _SAMPLERS:
            raise ValueError(f"{where}: unknown samples {self.samples!r}; expected one of "
                             f"{sampler_names()}")
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"{where}: unknown allocation {self.allocation!r}; expected one of "
                             f"{list(ALLOCATIONS)}")
        if self.targets not in TARGETS:
            raise ValueError(f"{where}: unknown targets {self.targets!r}; expected one of "
                             f"{list(TARGETS)}")
        if self.targets is not None and self.trajectory != "mosse":
            raise ValueError(f"{where}: targets apply to trajectory 'mosse' only")
        if _SAMPLERS[self.samples].needs_relaxed and self.trajectory != "mosse":
            raise ValueError(f"{where}: samples {self.samples!r} round MO-SS-E's relaxed "
                             "decisions; it needs trajectory 'mosse'")
        if self.polish and self.trajectory not in TRAJECTORIES:
            raise ValueError(f"{where}: polish re-optimises controls; trajectory "
                             f"{self.trajectory!r} has none")
        return self


@dataclass(frozen=True)
class SolveContext:
    """What :func:`ergosense.methods.solve` hands a function method besides the problem.

    Attributes:
        trajectory: a trajectory already optimised on this problem (the shared plain
            trajectory, or a joint MO-SS-E solution), or ``None``.
        polish_iterations: Adam steps of a polish pass (``None``: ``iterations // 3``).
        callbacks: solver callbacks (progress bars, logging).
        init: a warm start for the method's optimisation (a previous plan), or ``None``.
    """

    trajectory: object = None
    polish_iterations: int | None = None
    callbacks: Sequence = field(default_factory=tuple)
    init: object = None


@dataclass(frozen=True)
class Sampler:
    """A sample chooser: ``fn(problem, positions, *, relaxed, allocation, seed) -> samples``
    ``(S, M, T, N)`` bool; ``needs_relaxed``: it rounds relaxed decisions ``(S, M, T, N)``."""

    fn: Callable
    needs_relaxed: bool = False


_METHODS: dict[str, MethodSpec | Callable] = {}
_SAMPLERS: dict[str, Sampler] = {}
_PATHS: dict[str, Callable] = {}


def _check_name(kind: str, name) -> str:
    if not isinstance(name, str) or not name or not name.replace("_", "").isalnum():
        raise ValueError(f"{kind} name must be a non-empty identifier-like string, got {name!r}")
    return name


def register_method(name: str, method: MethodSpec | Callable | None = None):
    """Register ``method`` (a :class:`MethodSpec` or a function, see the module docstring) under
    ``name``; usable as a decorator for functions. Re-registering a name replaces it."""
    _check_name("method", name)

    def add(m):
        if isinstance(m, MethodSpec):
            m.check(name)
        elif not callable(m):
            raise TypeError(f"method {name!r}: expected a MethodSpec or a function, got {m!r}")
        _METHODS[name] = m
        return m

    return add if method is None else add(method)


def register_sampler(name: str, fn: Callable, *, needs_relaxed: bool = False) -> None:
    """Register a sample chooser (see :class:`Sampler`)."""
    _SAMPLERS[_check_name("sampler", name)] = Sampler(fn, needs_relaxed)


def register_path(name: str, fn: Callable) -> None:
    """Register a geometric trajectory ``fn(problem, settings) -> positions (S, M, T, 2)``."""
    if name in TRAJECTORIES:
        raise ValueError(f"path name {name!r} is reserved for an optimised trajectory")
    _PATHS[_check_name("path", name)] = fn


def method_names() -> list[str]:
    """Registered method names, in registration order (built-ins first)."""
    return list(_METHODS)


def sampler_names() -> list[str]:
    return list(_SAMPLERS)


def path_names() -> list[str]:
    return list(_PATHS)


def get_method(name: str) -> MethodSpec | Callable:
    """The registered method ``name`` (a ``ValueError`` listing the names otherwise)."""
    if name not in _METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {method_names()}")
    return _METHODS[name]


def get_sampler(name: str) -> Sampler:
    return _SAMPLERS[name]


def get_path(name: str) -> Callable:
    return _PATHS[name]
