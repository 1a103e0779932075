"""Methods: the registry, the built-in methods, and :func:`solve`."""

from . import builtin as _builtin  # noqa: F401  (registers the built-in methods)
from .registry import (
    MethodSpec,
    SolveContext,
    get_method,
    method_names,
    register_method,
    register_path,
    register_sampler,
)
from .solve import Plan, plain_trajectory, sensor_targets, solve

__all__ = ["MethodSpec", "Plan", "SolveContext", "get_method", "method_names",
           "plain_trajectory", "register_method", "register_path", "register_sampler",
           "sensor_targets", "solve"]
