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


def check_positive(value, *, name: str, what: str = "") -> float:
    """A finite number ``> 0``; ``what`` says what it is in the messages (e.g. "a positive cell
    size in metres"; default "a positive number", or "... finite number" once it is one)."""
    v = _real(value, name, what or "a positive number")
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be {what or 'a positive finite number'}, got "
                         f"{_shown(value, v)!r}")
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


def check_integer(value, *, name: str, minimum: int = 0,
                  wrong_type: type[Exception] = TypeError) -> int:
    """An integer (a Python or numpy integer; not a bool, nor a float even if whole) ``>=
    minimum``; a value of another type raises ``wrong_type``, one below ``minimum``
    ``ValueError``. (:func:`check_positive_int` is the lenient twin that takes ``3.0``.)"""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise wrong_type(f"{name} must be an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {int(value)}")
    return int(value)


def check_interval(value, *, name: str, low: float, high: float, closed: str = "left",
                   unit: str = "") -> float:
    """A finite number in the interval from ``low`` to ``high``; ``closed`` = ``left`` (``[low,
    high)``), ``right``, ``both`` or ``neither``."""
    v = _real(value, name, f"a number between {low:g} and {high:g}")
    lo_ok = v >= low if closed in ("left", "both") else v > low
    hi_ok = v <= high if closed in ("right", "both") else v < high
    if not (math.isfinite(v) and lo_ok and hi_ok):
        left = "[" if closed in ("left", "both") else "("
        right = "]" if closed in ("right", "both") else ")"
        unit = f" {unit}" if unit else ""
        raise ValueError(f"{name} must be in {left}{low:g}, {high:g}{right}{unit}, got {value!r}")
    return v


def check_lengths(lengths, *, name: str = "lengths") -> tuple[float, float]:
    """The domain's side lengths: a pair ``(L1, L2)`` of positive finite numbers."""
    message = f"{name} must be a pair (L1, L2) of positive numbers, got {lengths!r}"
    try:
        pair = tuple(lengths)
        out = tuple(float(v) for v in pair)
    except (TypeError, ValueError):
        raise ValueError(message) from None
    if len(out) != 2 or any(isinstance(v, bool | str | bytes) for v in pair) or not all(
            math.isfinite(v) and v > 0 for v in out):
        raise ValueError(message)
    return out


def check_agent_mask(agent_mask, S: int, M: int) -> np.ndarray:
    """A bool ``(S, M)`` agent mask (tensor or array) as a numpy array."""
    mask = np.asarray(agent_mask.detach().cpu() if hasattr(agent_mask, "detach") else agent_mask)
    if mask.dtype != np.bool_:
        raise ValueError(f"agent_mask must be a bool tensor, got dtype {mask.dtype}")
    if mask.shape != (S, M):
        raise ValueError(f"agent_mask must have shape ({S}, {M}), got {tuple(mask.shape)}")
    return mask


def check_counts(values, S: int, name: str) -> np.ndarray:
    """``(S,)`` non-negative integers (a tensor or array-like) as an int64 array."""
    if hasattr(values, "detach"):
        values = values.detach().cpu().numpy()
    arr = np.asarray(values)
    if arr.shape != (S,):
        raise ValueError(f"{name} must have shape ({S},), got {tuple(arr.shape)}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must be integers, got dtype {arr.dtype}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be non-negative integers, got min {int(arr.min())}")
    return arr.astype(np.int64)


def check_seeds(seeds, S: int) -> list[int]:
    """One non-negative integer seed per setup, ``(S,)``."""
    return [int(s) for s in check_counts(seeds, S, "seeds").tolist()]
