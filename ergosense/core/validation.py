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
import torch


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


def check_instance(value, cls: type, *, name: str, what: str):
    """``value`` if it is a ``cls``, else a ``TypeError`` naming ``name``, ``what`` was expected
    (e.g. ``"an ergosense Problem (from make_problem)"``) and the type given."""
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__}")
    return value


def check_bool(value, *, name: str) -> bool:
    """``True`` or ``False`` (a numpy bool too); anything else, e.g. the string ``"no"`` (which
    Python would take as true), raises a ``TypeError`` naming ``name``."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be true or false, got {value!r}")
    return bool(value)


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


def check_seeds(seeds, S: int, name: str = "seeds") -> list[int]:
    """One non-negative integer seed (or id) per setup, ``(S,)``."""
    return [int(s) for s in check_counts(seeds, S, name).tolist()]


FLOAT_DTYPES = {"float32": torch.float32, "float64": torch.float64}
_DTYPES_EXPECTED = "torch.float32 or torch.float64 (or the strings 'float32' / 'float64')"


def check_dtype(dtype, *, name: str = "dtype") -> torch.dtype:
    """The floating dtype of a problem's tensors: ``torch.float32`` or ``torch.float64``, or the
    config's strings ``"float32"`` / ``"float64"`` (half precision and integer dtypes cannot run
    the solver)."""
    if isinstance(dtype, str):
        if dtype in FLOAT_DTYPES:
            return FLOAT_DTYPES[dtype]
        raise ValueError(f"unknown {name} {dtype!r}; expected {_DTYPES_EXPECTED}")
    if isinstance(dtype, torch.dtype):
        if dtype in FLOAT_DTYPES.values():
            return dtype
        raise ValueError(f"{name} {dtype} is not supported; expected {_DTYPES_EXPECTED}")
    raise TypeError(f"{name} must be a torch.dtype, got {dtype!r}; expected {_DTYPES_EXPECTED}")


def check_device(device, *, name: str = "device") -> torch.device:
    """A torch device that exists on this machine (a ``torch.device``, a string such as
    ``"cpu"`` or ``"cuda:0"``, or a CUDA index), checked before any tensor is made on it."""
    if isinstance(device, torch.device):
        dev = device
    elif isinstance(device, str) or (isinstance(device, numbers.Integral)
                                     and not isinstance(device, bool)):
        try:
            dev = torch.device(device)
        except (RuntimeError, ValueError):
            raise ValueError(f"{name} {device!r} is not a torch device; expected a device such "
                             "as 'cpu', 'cuda' or 'cuda:0'") from None
    else:
        raise TypeError(f"{name} must be a torch device or a string such as 'cpu' or 'cuda:0', "
                        f"got {device!r}")
    shown = device if isinstance(device, str) else str(dev)
    if dev.type in ("cpu", "meta"):
        return dev
    where = "backends.mps" if dev.type == "mps" else dev.type  # torch.cuda, torch.xpu, ...
    module = torch.backends.mps if dev.type == "mps" else getattr(torch, dev.type, None)
    probe = getattr(module, "is_available", None)
    if not callable(probe):
        return dev
    if not probe():
        raise ValueError(f"{name} {shown!r} is not available (torch.{where}.is_available() is "
                         "False); use 'cpu'")
    count = getattr(module, "device_count", None)
    if dev.index is not None and callable(count) and dev.index >= count():
        raise ValueError(f"{name} {shown!r} is not available: this machine has {count()} "
                         f"{dev.type} device(s), indices 0 to {count() - 1}")
    return dev


def _listing(rows: np.ndarray, points: np.ndarray, what: str, limit: int = 3) -> str:
    """``"<what> i at (x, y), ..."`` for the first ``limit`` of ``rows``, then how many more."""
    shown = ", ".join(f"{what} {i} at ({points[i, 0]:g}, {points[i, 1]:g})" for i in rows[:limit])
    return shown + (f" and {len(rows) - limit} more" if len(rows) > limit else "")


def check_in_domain(points: np.ndarray, lengths, *, name: str, what: str = "point") -> None:
    """Raise ``ValueError`` unless every row of ``points`` ``(P, 2)`` is finite and inside the
    domain ``[0, L1] x [0, L2]`` (its boundary included); the message names the rows and
    values that are not."""
    L1, L2 = (float(v) for v in lengths)
    prefix = f"{name} must lie inside the domain [0, L1] x [0, L2] = [0, {L1:g}] x [0, {L2:g}]"
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        rows = np.flatnonzero(~finite)
        raise ValueError(f"{prefix}; {len(rows)} of {len(points)} {what}(s) are NaN/inf (not "
                         f"finite): {_listing(rows, points, what)}")
    outside = ((points < 0) | (points > np.array([L1, L2]))).any(axis=1)
    if outside.any():
        rows = np.flatnonzero(outside)
        raise ValueError(f"{prefix} (boundary included); {len(rows)} of {len(points)} "
                         f"{what}(s) lie outside: {_listing(rows, points, what)}")


def check_sensor_suite(team, *, name: str) -> np.ndarray:
    """A team's sensor suite ``(M, N)`` as a bool array: booleans, or numbers exactly 0 or 1
    (agent ``m`` carries sensor ``i`` or not)."""
    arr = np.asarray(team)
    if arr.dtype == np.bool_:
        return arr
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise TypeError(f"{name} must hold booleans or 0/1, got dtype {arr.dtype}")
    bad = np.argwhere(~np.isin(arr, (0, 1)))
    if bad.size:
        at = tuple(int(i) for i in bad[0])
        raise ValueError(f"{name} must hold booleans or 0/1 (agent carries the sensor or not), "
                         f"got {arr[at].item()!r} at [agent {at[0]}, sensor {at[1]}] "
                         f"({len(bad)} such entr{'y' if len(bad) == 1 else 'ies'})")
    return arr.astype(bool)
