"""Input checks shared by every entry point.

Each check raises ``ValueError`` (or ``TypeError`` for a wrong type) whose message names the bad
value and what was expected, so that a researcher feeding their own maps or configs sees at once
what to fix.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable

import numpy as np


def check_maps(maps, *, name: str = "maps", ndim: int | None = None) -> np.ndarray:
    """Validate a stack of objective maps and return it as a float64 array.

    Args:
        maps: array of shape ``(..., G1, G2)``; the last two axes are the grid (``G1`` cells along
            ``x_1``, ``G2`` along ``x_2``, ``[i, j]`` is the cell centred at
            ``((i + 0.5) L1 / G1, (j + 0.5) L2 / G2)``).
        name: how the value is called in error messages.
        ndim: if given, the exact number of dimensions expected.

    Raises:
        ValueError: not at least 2-D (or not ``ndim``-D), a grid axis shorter than 2, NaN/inf,
            negative values, or a map that is zero everywhere.
    """
    arr = np.asarray(maps)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise TypeError(
            f"{name} must be a numeric array, got dtype {arr.dtype} (expected integer or float)"
        )
    arr = arr.astype(np.float64, copy=False)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {tuple(arr.shape)}")
    if arr.ndim < 2:
        raise ValueError(
            f"{name} must be a grid of shape (..., G1, G2), got shape {tuple(arr.shape)}"
        )
    if arr.shape[-1] < 2 or arr.shape[-2] < 2:
        raise ValueError(f"{name} grid must be at least 2 x 2 cells, got shape {tuple(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} contains {bad} NaN/inf value(s); expected finite values")
    if np.any(arr < 0):
        raise ValueError(
            f"{name} contains negative values (min {arr.min():.4g}); expected a non-negative map"
        )
    flat = arr.reshape(-1, arr.shape[-2] * arr.shape[-1])
    zero = np.flatnonzero(~(flat > 0).any(axis=1))
    if zero.size:
        lead = [int(i) for i in np.unravel_index(zero[0], arr.shape[:-2])] if arr.ndim > 2 else []
        raise ValueError(f"{name}{lead} is zero everywhere; expected positive mass")
    return arr


def _real(value, name: str, expected: str) -> float:
    """``value`` as a float if it is a real number (not a bool or a string), else ``TypeError``."""
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real):
        try:  # numpy scalars and 0-d arrays of a real dtype are fine
            arr = np.asarray(value)
            if arr.ndim == 0 and (np.issubdtype(arr.dtype, np.integer)
                                  or np.issubdtype(arr.dtype, np.floating)):
                return float(arr)
        except (TypeError, ValueError):
            pass
        raise TypeError(f"{name} must be {expected}, got {value!r}")
    return float(value)


def _shown(value, v: float):
    """How a bad value is shown: a Python int/float as given, anything else as its float."""
    return value if isinstance(value, int | float) and not isinstance(value, bool) else v


def check_budget(budget, *, name: str = "budget") -> float:
    """A sensing budget is a fraction in ``(0, 1]`` (SPEC 4)."""
    value = _real(budget, name, "a number in (0, 1]")
    if not math.isfinite(value) or not 0.0 < value <= 1.0:
        raise ValueError(f"{name} must be a fraction in (0, 1], got {_shown(budget, value)!r}")
    return value


def check_positive_int(value, *, name: str, minimum: int = 1) -> int:
    v = _real(value, name, f"an integer >= {minimum}")
    if not math.isfinite(v) or v != int(v):
        raise TypeError(f"{name} must be an integer >= {minimum}, got {v!r}")
    if v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {int(v)}")
    return int(v)


def check_positive(value, *, name: str) -> float:
    v = _real(value, name, "a positive number")
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {_shown(value, v)!r}")
    return v


def check_non_negative(value, *, name: str, unit: str = "") -> float:
    v = _real(value, name, "a number >= 0")
    if not math.isfinite(v) or v < 0:
        unit = f" ({unit})" if unit else ""
        raise ValueError(f"{name} must be a finite number >= 0{unit}, got {_shown(value, v)!r}")
    return v


def check_choice(value: str, choices: Iterable[str], *, name: str) -> str:
    choices = sorted(choices)
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; expected one of {choices}")
    return value
