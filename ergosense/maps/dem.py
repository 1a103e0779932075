"""Digital elevation models: the packaged SRTM DEM, windows and resampling (SPEC 9).

The objective maps derived from a DEM are in :mod:`.shade`, :mod:`.slope`, :mod:`.entropy`, and
the varied setups in :mod:`.terrain`.

The paper (Sec. IV-B) uses Cuprite, NV data: an entropy map from ASTER (remote) and AVIRIS-NG
(in-situ proxy) spectra, and shade and slope maps from a DEM. Those files do not ship with any
package, so the default dataset is built from a real DEM that ships inside matplotlib
(``sample_data/jacksboro_fault_dem.npz``: SRTM 3 arc-second elevations of the Jacksboro fault,
Tennessee; public domain).

Conventions
-----------
* Elevation arrays follow the project's grid convention: shape ``(G1, G2)``, ``z[i, j]`` is the
  elevation in metres of the cell centred at ``((i + 0.5) dx, (j + 0.5) dy)``; axis 0 points east,
  axis 1 points north. ``dx`` (east) and ``dy`` (north) are cell sizes in metres and need not be
  equal (the Jacksboro cells are about 74 m x 93 m).
* Sun azimuth is in degrees clockwise from north (0 = north, 90 = east), sun elevation in degrees
  above the horizon, ``0 < elevation < 90``.
* Every objective map is non-negative with positive mass, high where the rover wants to be.

DEM orientation (``load_dem``): in the matplotlib file, row 0 is the NORTH edge and column 0 the
WEST edge. Evidence: the file's latitude of row 0 (stored under ``ymin``, 36.733 deg) is larger
than that of the last row (``ymax``, 36.446 deg), and the span ``(ymin - ymax) / dy`` is exactly
the 344 rows; matplotlib's ``LightSource.hillshade``, which the gallery uses with this file, states
that row 0 is the top ("dy is implicitly negative") and its azimuth is clockwise from north. The
north-up picture shows the NW-SE trending Jacksboro fault with the NE-SW Pine Mountain ridge east of
it, as in the regional geology. The tests check the conversion both against the metadata and
against ``LightSource.hillshade``. The file is converted with ``z_ij = flipud(z_file).T``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ergosense.core.validation import check_interval, check_positive
from ergosense.maps.synthetic import grid_shape

#: Order of the maps returned by :func:`terrain_maps` (axis 1 of the result).
TERRAIN_OBJECTIVES: tuple[str, ...] = ("entropy", "shade", "slope")

#: Metres per degree of latitude on a sphere of the mean Earth radius 6 371 008.8 m
#: (``pi / 180 * R``); a degree of longitude is this times ``cos(latitude)``.
METRES_PER_DEGREE: float = math.pi / 180.0 * 6_371_008.8

_JACKSBORO = "jacksboro_fault_dem.npz"


@dataclass(frozen=True, eq=False)
class DEM:
    """A digital elevation model in the project's ij convention.

    Attributes:
        elevation: ``(G1, G2)`` float64 elevations in metres; axis 0 east, axis 1 north.
        dx_m: cell size along axis 0 (east), metres.
        dy_m: cell size along axis 1 (north), metres.
        source: where it came from (file path or description).
    """

    elevation: np.ndarray
    dx_m: float
    dy_m: float
    source: str

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.elevation.shape)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Physical size ``(G1 dx, G2 dy)`` in metres."""
        return self.elevation.shape[0] * self.dx_m, self.elevation.shape[1] * self.dy_m


def check_cell(value, name: str) -> float:
    """A DEM cell size: a positive finite number of metres."""
    return check_positive(value, name=name, what="a positive cell size in metres")


def check_floor(value, name: str) -> float:
    """A map's floor value, a fraction in ``[0, 1)``."""
    return check_interval(value, name=name, low=0.0, high=1.0, closed="left")


def check_elevation(elevation, *, name: str = "elevation") -> np.ndarray:
    """A finite 2-D float64 elevation grid of at least 2 x 2 cells (values may be any sign)."""
    arr = np.asarray(elevation)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D grid (G1, G2), got shape {tuple(arr.shape)}")
    if min(arr.shape) < 2:
        raise ValueError(f"{name} must be at least 2 x 2 cells, got shape {tuple(arr.shape)}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} contains {bad} NaN/inf value(s); expected finite elevations")
    return arr


def check_sun(sun_azimuth, sun_elevation) -> tuple[float, float]:
    az, el = float(sun_azimuth), float(sun_elevation)
    if not math.isfinite(az):
        raise ValueError(f"sun_azimuth must be a finite angle in degrees, got {sun_azimuth!r}")
    if not (math.isfinite(el) and 0.0 < el < 90.0):
        raise ValueError(f"sun_elevation must be in (0, 90) degrees, got {sun_elevation!r}")
    return az, el


@functools.lru_cache(maxsize=1)
def _jacksboro() -> DEM:
    from matplotlib import cbook

    data = cbook.get_sample_data(_JACKSBORO)
    if not hasattr(data, "files"):  # older matplotlib returns a file object
        data = np.load(data)
    with data:
        z = np.asarray(data["elevation"], dtype=np.float64)
        lat_row0, lat_last = float(data["ymin"]), float(data["ymax"])
        lon_west, lon_east = float(data["xmin"]), float(data["xmax"])
        ddx, ddy = float(data["dx"]), float(data["dy"])
    # Row 0 is north (its latitude, stored as "ymin", is the larger one), column 0 is west.
    if lat_row0 < lat_last:  # pragma: no cover - the shipped file is north-up
        z = z[::-1]
    if lon_east < lon_west:  # pragma: no cover
        z = z[:, ::-1]
    elevation = np.ascontiguousarray(z[::-1].T)  # (east, north)
    elevation.setflags(write=False)
    lat_mid = 0.5 * (lat_row0 + lat_last)
    dx_m = ddx * METRES_PER_DEGREE * math.cos(math.radians(lat_mid))
    dy_m = ddy * METRES_PER_DEGREE
    return DEM(elevation, dx_m, dy_m, f"matplotlib sample_data/{_JACKSBORO} (SRTM, public domain)")


def load_dem() -> DEM:
    """The Jacksboro fault SRTM DEM shipped with matplotlib, in the ij convention.

    Returns:
        :class:`DEM` with ``elevation`` of shape ``(403, 344)`` (403 cells east, 344 north), metres;
        ``dx_m ~ 74.4`` (3 arc-seconds of longitude at the mean latitude 36.59 deg,
        ``dlon * METRES_PER_DEGREE * cos(lat)``) and ``dy_m ~ 92.7`` (``dlat * METRES_PER_DEGREE``).
        The array is read-only and cached; copy it to modify.
    """
    return _jacksboro()


def dem_window(elevation, offset, shape) -> np.ndarray:
    """The sub-grid ``elevation[i0:i0 + W1, j0:j0 + W2]`` of a ``(G1, G2)`` grid.

    Args:
        elevation: ``(G1, G2)`` array.
        offset: ``(i0, j0)`` first cell.
        shape: ``(W1, W2)`` window size in cells.
    """
    z = np.asarray(elevation)
    (i0, j0), (w1, w2) = (int(o) for o in offset), (int(w) for w in shape)
    if i0 < 0 or j0 < 0 or w1 < 1 or w2 < 1 or i0 + w1 > z.shape[0] or j0 + w2 > z.shape[1]:
        raise ValueError(
            f"window offset {tuple(offset)} + shape {tuple(shape)} does not fit a grid of shape "
            f"{z.shape}"
        )
    return z[i0 : i0 + w1, j0 : j0 + w2]


def window_fraction(window) -> np.ndarray:
    """``window`` as a ``(2,)`` array of side fractions in ``(0, 1]`` (one value: both sides)."""
    try:
        frac = np.broadcast_to(np.asarray(window, dtype=np.float64), (2,))
    except (TypeError, ValueError):
        raise ValueError(
            f"window must be a fraction in (0, 1] (or a pair), got {window!r}"
        ) from None
    if np.any(~np.isfinite(frac)) or np.any(frac <= 0) or np.any(frac > 1):
        raise ValueError(f"window must be a fraction in (0, 1] (or a pair), got {window!r}")
    return frac


def window_cells(shape, window) -> tuple[int, int]:
    """``(W1, W2)``, ``W_d = max(2, round(window_d H_d))`` cells of a ``(H1, H2)`` grid."""
    w1, w2 = (max(2, round(f * int(n))) for f, n in zip(window_fraction(window), shape,
                                                         strict=True))
    if w1 > int(shape[0]) or w2 > int(shape[1]):
        raise ValueError(f"a window needs a grid of at least 2 x 2 cells, got shape "
                         f"{tuple(int(n) for n in shape)}")
    return w1, w2


def draw_window_offset(rng: np.random.Generator, shape, cells) -> tuple[int, int]:
    """A uniform random offset ``(i0, j0)`` of a ``cells`` window in a ``(H1, H2)`` grid,
    ``i0`` then ``j0`` drawn from ``rng`` (the rule of every random window)."""
    i0 = int(rng.integers(0, int(shape[0]) - cells[0] + 1))
    j0 = int(rng.integers(0, int(shape[1]) - cells[1] + 1))
    return i0, j0


def _resample_matrix(n_old: int, n_new: int) -> np.ndarray:
    """``(n_new, n_old)`` weights of 1-D resampling between cell-centred grids on ``[0, 1]``.

    Down-sampling (``n_new <= n_old``) averages over each new cell's footprint (weights are the
    overlap lengths, rows sum to 1). Up-sampling interpolates linearly between old cell centres
    (clamped at the ends).
    """
    if n_new == n_old:
        return np.eye(n_old)
    if n_new < n_old:
        old = np.arange(n_old + 1) / n_old
        new = np.arange(n_new + 1) / n_new
        lo = np.maximum(new[:-1, None], old[None, :-1])
        hi = np.minimum(new[1:, None], old[None, 1:])
        w = np.clip(hi - lo, 0.0, None)
        return w / w.sum(axis=1, keepdims=True)
    p = np.clip((np.arange(n_new) + 0.5) * n_old / n_new - 0.5, 0.0, n_old - 1.0)
    k = np.minimum(np.floor(p).astype(int), n_old - 2)
    f = p - k
    m = np.zeros((n_new, n_old))
    rows = np.arange(n_new)
    m[rows, k] = 1.0 - f
    m[rows, k + 1] += f
    return m


def _resample_taps(n_old: int, n_new: int) -> tuple[np.ndarray, np.ndarray]:
    """The non-zero weights of :func:`_resample_matrix` as ``(idx, w)``, each ``(n_new, K)``.

    Row ``m`` of the matrix is ``sum_k w[m, k] e_{idx[m, k]}``; unused taps have weight 0.
    """
    m = _resample_matrix(n_old, n_new)
    nz = m > 0
    K = int(nz.sum(axis=1).max())
    first = np.argmax(nz, axis=1)  # the non-zeros of each row are contiguous
    idx = np.minimum(first[:, None] + np.arange(K)[None, :], n_old - 1)
    w = np.take_along_axis(m, idx, axis=1)
    w[first[:, None] + np.arange(K)[None, :] > n_old - 1] = 0.0
    return idx, w


def _resample_axis(a: np.ndarray, n_new: int, axis: int) -> np.ndarray:
    n_old = a.shape[axis]
    if n_new == n_old:
        return a
    idx, w = _resample_taps(n_old, n_new)
    shape = [1] * a.ndim
    shape[axis] = n_new
    out = np.zeros(a.shape[:axis] + (n_new,) + a.shape[axis + 1 :])
    for k in range(idx.shape[1]):
        out += w[:, k].reshape(shape) * np.take(a, idx[:, k], axis=axis)
    return out


def resample(arr, shape) -> np.ndarray:
    """Resample the last two (grid) axes of ``arr`` to ``shape`` (cell-centred, separable).

    ``out = M1 @ arr @ M2.T`` with ``M_d`` from :func:`_resample_matrix`: area averages when
    shrinking an axis (so a binary shadow mask becomes the shadowed fraction of each coarse cell),
    linear interpolation when growing one. Weights are non-negative, so non-negative maps stay
    non-negative. The products are evaluated as a few weighted gathers (the matrices are banded),
    without BLAS: multi-threaded BLAS on tiny products is slow on a busy machine.

    Args:
        arr: ``(..., H1, H2)``.
        shape: ``(G1, G2)`` or an int ``G``.

    Returns:
        ``(..., G1, G2)`` float64.
    """
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim < 2:
        raise ValueError(f"resample needs an array (..., H1, H2), got shape {a.shape}")
    G1, G2 = grid_shape(shape)
    out = _resample_axis(_resample_axis(a, G2, a.ndim - 1), G1, a.ndim - 2)
    return a.copy() if out is a else out
