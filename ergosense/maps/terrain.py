"""Real-world objective maps from a digital elevation model: entropy, shade, slope (SPEC 9).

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
from scipy import ndimage
from scipy.linalg import cho_factor, cho_solve

from ergosense.maps.synthetic import _grid_shape, _setup_ids, setup_rng
from ergosense.validation import check_maps

__all__ = [
    "DEM",
    "METRES_PER_DEGREE",
    "TERRAIN_OBJECTIVES",
    "TerrainInfo",
    "cast_shadow",
    "dem_window",
    "entropy_map",
    "gp_posterior_variance",
    "load_dem",
    "predictive_entropy",
    "resample",
    "shade_map",
    "slope_angle",
    "slope_map",
    "terrain_gradient",
    "terrain_maps",
    "threshold_entropy",
]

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


def _check_elevation(elevation, *, name: str = "elevation") -> np.ndarray:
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


def _check_cell(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive cell size in metres, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive cell size in metres, got {value!r}")
    return v


def _check_sun(sun_azimuth, sun_elevation) -> tuple[float, float]:
    az, el = float(sun_azimuth), float(sun_elevation)
    if not math.isfinite(az):
        raise ValueError(f"sun_azimuth must be a finite angle in degrees, got {sun_azimuth!r}")
    if not (math.isfinite(el) and 0.0 < el < 90.0):
        raise ValueError(f"sun_elevation must be in (0, 90) degrees, got {sun_elevation!r}")
    return az, el


def _check_floor(value, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v < 1.0):
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return v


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
    G1, G2 = _grid_shape(shape)
    out = _resample_axis(_resample_axis(a, G2, a.ndim - 1), G1, a.ndim - 2)
    return a.copy() if out is a else out


# --------------------------------------------------------------------------------------------
# Shade: cast shadows by ray marching towards the sun
# --------------------------------------------------------------------------------------------


def _shifted(z: np.ndarray, di: int, dj: int) -> np.ndarray:
    """``out[i, j] = z[i + di, j + dj]`` where that cell exists, ``-inf`` elsewhere."""
    G1, G2 = z.shape
    out = np.full_like(z, -np.inf)
    if abs(di) >= G1 or abs(dj) >= G2:
        return out
    src_i = slice(max(di, 0), G1 + min(di, 0))
    dst_i = slice(max(-di, 0), G1 + min(-di, 0))
    src_j = slice(max(dj, 0), G2 + min(dj, 0))
    dst_j = slice(max(-dj, 0), G2 + min(-dj, 0))
    out[dst_i, dst_j] = z[src_i, src_j]
    return out


def _sample_on_line(z: np.ndarray, axis: int, shift: int, frac: float) -> np.ndarray:
    """Elevation at offset ``shift`` (integer, along ``axis``) and ``frac`` (cells, other axis).

    On a grid line through cell centres the bilinear surface is linear in the other coordinate,
    so this is exact bilinear interpolation. Points beyond the outermost cell centres are
    ``-inf`` (terrain outside the DEM is unknown and never casts a shadow).
    """
    m = math.floor(frac)
    w = frac - m
    if w < 1e-9:
        w = 0.0
    elif w > 1.0 - 1e-9:
        m, w = m + 1, 0.0
    if axis == 0:
        a = _shifted(z, shift, m)
        if w == 0.0:
            return a
        return (1.0 - w) * a + w * _shifted(z, shift, m + 1)
    a = _shifted(z, m, shift)
    if w == 0.0:
        return a
    return (1.0 - w) * a + w * _shifted(z, m + 1, shift)


def cast_shadow(elevation, dx: float, dy: float, sun_azimuth: float, sun_elevation: float):
    """Cast-shadow mask: ``True`` where terrain between a cell and the sun blocks the sun.

    For the cell at ``p`` with elevation ``z(p)``, the horizontal unit vector towards the sun is
    ``u = (sin A, cos A)`` (east, north; ``A`` the azimuth clockwise from north) and the sun line
    rises as ``z(p) + t tan(e)`` over horizontal distance ``t`` (metres). The cell is in shadow iff

        max_t  z(p + t u) - t tan(e)  >  z(p),      0 < t <= t_max,

    with ``z`` the bilinear surface through the cell centres. The ray is sampled exactly where it
    crosses the grid lines through cell centres (``t = n dx / |sin A|`` for the lines of constant
    ``i`` and ``t = n dy / |cos A|`` for constant ``j``, so non-square cells are stepped in metres);
    on those lines the bilinear surface is linear, so each sample is exact. The march stops at
    ``t_max = min(relief / tan(e), diagonal of the grid)`` beyond which no terrain can reach the sun
    line; rays that leave the grid are unobstructed from there on. The loop runs over ray steps;
    every step is vectorised over all cells.

    Args:
        elevation: ``(G1, G2)`` metres (axis 0 east, axis 1 north).
        dx, dy: cell sizes in metres along axis 0 and axis 1.
        sun_azimuth: degrees clockwise from north.
        sun_elevation: degrees above the horizon, in ``(0, 90)``.

    Returns:
        ``(G1, G2)`` bool array, ``True`` in shadow.
    """
    z = _check_elevation(elevation)
    dx, dy = _check_cell(dx, "dx"), _check_cell(dy, "dy")
    az, el = _check_sun(sun_azimuth, sun_elevation)
    G1, G2 = z.shape
    relief = float(z.max() - z.min())
    if relief <= 0.0:
        return np.zeros(z.shape, dtype=bool)
    ue, un = math.sin(math.radians(az)), math.cos(math.radians(az))
    tan_e = math.tan(math.radians(el))
    t_max = min(relief / tan_e, math.hypot(G1 * dx, G2 * dy))
    best = np.full_like(z, -np.inf)
    eps = 1e-12
    # axis 0 = crossings of lines i = const (step dx along east), axis 1 = lines j = const.
    for axis, u_step, u_other, d_step, d_other in ((0, ue, un, dx, dy), (1, un, ue, dy, dx)):
        if abs(u_step) < eps:
            continue
        dt = d_step / abs(u_step)
        sign = 1 if u_step > 0 else -1
        n_max = min(int(t_max / dt), z.shape[axis] - 1)
        for n in range(1, n_max + 1):
            t = n * dt
            sample = _sample_on_line(z, axis, sign * n, t * u_other / d_other)
            np.maximum(best, sample - t * tan_e, out=best)
    return best > z


def shade_map(
    elevation, dx: float, dy: float, sun_azimuth: float, sun_elevation: float, floor: float = 0.05
) -> np.ndarray:
    """Shade objective (paper Sec. IV-B, SPEC 9): 1 where sunlit, ``floor`` in cast shadow.

    The rover is solar powered and prefers sunlit ground. ``floor`` (default 0.05, in ``[0, 1)``)
    keeps shadowed ground slightly attractive so that the map keeps positive mass even when most
    of the window is in shadow; a map that is all shadow is uniform (``floor`` everywhere) when
    ``floor > 0``.

    Args:
        elevation: ``(G1, G2)`` metres; dx, dy: cell sizes (m); angles as in :func:`cast_shadow`.

    Returns:
        ``(G1, G2)`` float64 with values in ``{floor, 1}``.
    """
    floor = _check_floor(floor, "floor")
    return np.where(cast_shadow(elevation, dx, dy, sun_azimuth, sun_elevation), floor, 1.0)


# --------------------------------------------------------------------------------------------
# Slope
# --------------------------------------------------------------------------------------------


def terrain_gradient(elevation, dx: float, dy: float) -> tuple[np.ndarray, np.ndarray]:
    """Sobel estimate of ``(dz/dx1, dz/dx2)`` (paper Sec. IV-B, SPEC 9).

    ``gx = sobel_0(z) / (8 dx)`` and ``gy = sobel_1(z) / (8 dy)``: the Sobel kernel is the central
    difference ``[-1, 0, 1]`` (spanning ``2 dx``) along the derivative axis times the smoothing
    ``[1, 2, 1]`` (sum 4) across it, so it returns ``8 dx dz/dx1`` on a plane. Borders: the grid is
    padded by one cell with linear extrapolation (``np.pad(mode="reflect", reflect_type="odd")``,
    ``z[-1] = 2 z[0] - z[1]``, corners extrapolated along both axes) and trimmed after the filter,
    so a plane gets exactly its gradient at every cell, border cells included (``mode="nearest"``
    would halve it there).

    Args:
        elevation: ``(G1, G2)`` metres; dx, dy: cell sizes in metres along axis 0 and 1.

    Returns:
        ``(gx, gy)``, each ``(G1, G2)`` (metres per metre).
    """
    z = _check_elevation(elevation)
    dx, dy = _check_cell(dx, "dx"), _check_cell(dy, "dy")
    zp = np.pad(z, 1, mode="reflect", reflect_type="odd")
    gx = ndimage.sobel(zp, axis=0)[1:-1, 1:-1] / (8.0 * dx)
    gy = ndimage.sobel(zp, axis=1)[1:-1, 1:-1] / (8.0 * dy)
    return gx, gy


def slope_angle(elevation, dx: float, dy: float) -> np.ndarray:
    """Slope angle ``theta = arctan(hypot(gx, gy))`` in radians, ``(G1, G2)`` (see
    :func:`terrain_gradient`)."""
    gx, gy = terrain_gradient(elevation, dx, dy)
    return np.arctan(np.hypot(gx, gy))


def _slope_objective(theta: np.ndarray, floor: float, critical_slope) -> np.ndarray:
    if critical_slope is None:
        ref = float(theta.max())
    else:
        ref = math.radians(float(critical_slope))
        if not (math.isfinite(ref) and 0.0 < ref <= math.pi / 2):
            raise ValueError(f"critical_slope must be in (0, 90] degrees, got {critical_slope!r}")
    if ref <= 0.0:
        return np.ones_like(theta)
    return floor + (1.0 - floor) * (1.0 - np.minimum(theta / ref, 1.0))


def slope_map(
    elevation, dx: float, dy: float, *, floor: float = 0.05, critical_slope: float | None = None
) -> np.ndarray:
    """Slope objective: high where the slope is low (slope is the rover's risk, paper Sec. IV-B).

    ``phi = floor + (1 - floor) * (1 - min(theta / theta_ref, 1))`` with ``theta`` from
    :func:`slope_angle` and ``theta_ref`` the steepest slope of the grid (default) or a fixed
    ``critical_slope`` in degrees (the rover's limit; steeper ground is clipped to ``floor``).
    So flat ground scores 1 and the steepest ground ``floor`` (default 0.05), which keeps the map's
    mass positive even for a uniformly tilted plane; perfectly flat terrain gives all ones.

    Args:
        elevation: ``(G1, G2)`` metres; dx, dy: cell sizes in metres.
        floor: value at ``theta >= theta_ref``, in ``[0, 1)``.
        critical_slope: ``theta_ref`` in degrees, or ``None`` for the grid's maximum.

    Returns:
        ``(G1, G2)`` float64 in ``[floor, 1]``.
    """
    floor = _check_floor(floor, "floor")
    return _slope_objective(slope_angle(elevation, dx, dy), floor, critical_slope)


# --------------------------------------------------------------------------------------------
# Entropy: Gaussian-process predictive entropy of in-situ samples given remote features
# --------------------------------------------------------------------------------------------


def gp_posterior_variance(
    query, train, *, length_scale, signal_var: float = 1.0, noise_var: float = 1e-2
) -> np.ndarray:
    """Latent posterior variance of a zero-mean GP with an RBF kernel.

    ``k(a, b) = s_f^2 exp(-|(a - b) / l|^2 / 2)``;
    ``var(x) = k(x, x) - k_x^T (K + s_n^2 I)^{-1} k_x`` with ``K = k(X, X)`` over the training
    inputs. It does not depend on the observed values, so no targets are needed.

    Args:
        query: ``(M, F)`` inputs; train: ``(n, F)`` training inputs (``n`` may be 0).
        length_scale: scalar or ``(F,)`` kernel length scales ``l``.
        signal_var: ``s_f^2``; noise_var: observation noise ``s_n^2``.

    Returns:
        ``(M,)`` variances in ``[0, s_f^2]``.
    """
    q = np.atleast_2d(np.asarray(query, dtype=np.float64))
    x = np.asarray(train, dtype=np.float64).reshape(-1, q.shape[1])
    ell = np.broadcast_to(np.asarray(length_scale, dtype=np.float64), (q.shape[1],))
    if np.any(ell <= 0) or signal_var <= 0 or noise_var < 0:
        raise ValueError("length_scale and signal_var must be positive and noise_var >= 0")
    prior = np.full(q.shape[0], float(signal_var))
    if x.shape[0] == 0:
        return prior
    qs, xs = q / ell, x / ell

    def kern(a, b):  # broadcasting, no BLAS (see resample)
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
        return signal_var * np.exp(-0.5 * d2)

    K = kern(xs, xs) + (noise_var + 1e-10 * signal_var) * np.eye(x.shape[0])
    K_inv = cho_solve(cho_factor(K, lower=True), np.eye(x.shape[0]))
    kq = kern(qs, xs)  # (M, n)
    reduction = np.einsum("mi,ij,mj->m", kq, K_inv, kq, optimize=False)
    return np.clip(prior - reduction, 0.0, None)


def predictive_entropy(variance, n_outputs: int = 1) -> np.ndarray:
    """Differential entropy of ``D`` independent Gaussian outputs, clipped at 0 (SPEC 9).

    ``H = max(0, D / 2 * log(2 pi e sigma^2))`` for each entry of ``variance`` (``sigma^2``, the
    predictive variance including observation noise).
    """
    var = np.asarray(variance, dtype=np.float64)
    if np.any(var <= 0):
        raise ValueError("predictive variances must be positive (add observation noise)")
    if isinstance(n_outputs, bool) or int(n_outputs) != n_outputs or n_outputs < 1:
        raise ValueError(f"n_outputs must be an integer >= 1, got {n_outputs!r}")
    return np.maximum(0.5 * int(n_outputs) * np.log(2.0 * math.pi * math.e * var), 0.0)


def threshold_entropy(entropy, threshold: float = 0.75) -> np.ndarray:
    """Scale to ``[0, 1]`` by the maximum and set values ``>= threshold`` to 1 (paper Sec. IV-B).

    ``h = H / max(H)``; ``h[h >= threshold] = 1``. If ``H`` is zero everywhere (no cell is
    uncertain) the map is uniform ones. Shape is preserved.
    """
    H = np.asarray(entropy, dtype=np.float64)
    if not 0.0 < float(threshold) <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold!r}")
    top = float(H.max())
    if top <= 0.0:
        return np.ones_like(H)
    h = H / top
    h[h >= threshold] = 1.0
    return h


def _minmax(a: np.ndarray) -> np.ndarray:
    lo, hi = float(a.min()), float(a.max())
    return np.zeros_like(a) if hi <= lo else (a - lo) / (hi - lo)


def entropy_map(
    features,
    samples,
    *,
    length_scale=(0.15, 0.5),
    signal_var: float = 1.0,
    noise_var: float = 1e-2,
    n_outputs: int = 1,
    threshold: float = 0.75,
) -> np.ndarray:
    """Entropy objective: predictive entropy of what in-situ samples would reveal (SPEC 9).

    An analogue of the paper's entropy map (Candela et al.: a model of in-situ AVIRIS-NG spectra
    given remote ASTER spectra; those data do not ship). Here a Gaussian process over the inputs
    ``[x1 / L1, x2 / L2, f_1, ..., f_F]`` (normalised cell position and remote features, each
    feature min-max scaled to ``[0, 1]`` over the grid) is conditioned on in-situ samples at the
    cells ``samples``. Each cell's predictive variance is ``sigma^2 = var(x) + s_n^2``
    (:func:`gp_posterior_variance`), its entropy for ``D = n_outputs`` independent outputs is
    ``H = max(0, D / 2 log(2 pi e sigma^2))`` (:func:`predictive_entropy`), and the map is
    ``H / max(H)`` with values ``>= threshold`` set to 1 (:func:`threshold_entropy`). Entropy is
    low near sampled cells and near cells with similar remote features, high elsewhere.

    Args:
        features: ``(F, G1, G2)`` remote features (``F`` may be 0).
        samples: ``(n, 2)`` integer cell indices ``[i, j]`` of the in-situ samples.
        length_scale: ``(l_position, l_feature)`` or one scale per input (``2 + F``), in
            normalised units.
        signal_var, noise_var: GP prior and observation-noise variances.
        n_outputs: ``D``, independent output dimensions (e.g. spectral bands).
        threshold: fraction of the maximum above which entropy is set to 1.

    Returns:
        ``(G1, G2)`` float64 map in ``[0, 1]`` with positive mass.
    """
    if not noise_var > 0:
        raise ValueError(f"noise_var must be positive (it bounds the entropy), got {noise_var!r}")
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 3 or min(f.shape[1:]) < 2:
        raise ValueError(f"features must have shape (F, G1, G2), got {f.shape}")
    F, G1, G2 = f.shape
    s = np.asarray(samples).reshape(-1, 2)
    if s.size and (
        not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or np.any(s.max(axis=0) >= (G1, G2))
    ):
        raise ValueError(f"samples must be integer cell indices [i, j] in a {G1} x {G2} grid")
    ell = np.asarray(length_scale, dtype=np.float64).reshape(-1)
    if ell.size == 2:
        ell = np.concatenate([np.full(2, ell[0]), np.full(F, ell[1])])
    if ell.size != 2 + F:
        raise ValueError(f"length_scale must have 2 or {2 + F} entries, got {length_scale!r}")
    i, j = np.meshgrid((np.arange(G1) + 0.5) / G1, (np.arange(G2) + 0.5) / G2, indexing="ij")
    cols = [i, j] + [_minmax(f[k]) for k in range(F)]
    X = np.stack([c.reshape(-1) for c in cols], axis=1)  # (G1 G2, 2 + F)
    train = X[s[:, 0] * G2 + s[:, 1]] if s.size else X[:0]
    var = gp_posterior_variance(
        X, train, length_scale=ell, signal_var=signal_var, noise_var=noise_var
    )
    H = predictive_entropy(var + noise_var, n_outputs)
    return threshold_entropy(H.reshape(G1, G2), threshold)


# --------------------------------------------------------------------------------------------
# Varied setups
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TerrainInfo:
    """What was drawn for one terrain setup.

    Attributes:
        setup: setup id.
        window_offset: ``(i0, j0)`` first DEM cell of the window (ij convention).
        window_cells: ``(W1, W2)`` window size in DEM cells.
        window_size_m: ``(W1 dx, W2 dy)`` in metres (mapped onto the search domain).
        sun_azimuth, sun_elevation: degrees.
        entropy_samples: ``(n, 2)`` grid cells ``[i, j]`` of the in-situ samples.
        shadow_fraction: fraction of window cells in cast shadow (native resolution).
        source: DEM source.
    """

    setup: int
    window_offset: tuple[int, int]
    window_cells: tuple[int, int]
    window_size_m: tuple[float, float]
    sun_azimuth: float
    sun_elevation: float
    entropy_samples: np.ndarray
    shadow_fraction: float
    source: str


def _angle_range(value, name: str) -> tuple[float, float]:
    lo, hi = (value, value) if np.isscalar(value) else tuple(value)
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{name} must be a number or a range (lo, hi), lo <= hi, got {value!r}")
    return lo, hi


def terrain_maps(
    setups,
    grid=64,
    *,
    window=0.5,
    sun_azimuth=(90.0, 270.0),
    sun_elevation=(15.0, 45.0),
    n_entropy_samples: int = 15,
    seed: int = 0,
    shade_floor: float = 0.05,
    slope_floor: float = 0.05,
    critical_slope: float | None = None,
    entropy_outputs: int = 1,
    entropy_threshold: float = 0.75,
    entropy_length_scale=(0.15, 0.5),
    entropy_noise: float = 1e-2,
    elevation=None,
    dx: float | None = None,
    dy: float | None = None,
    return_info: bool = False,
):
    """Real-world map sets ``("entropy", "shade", "slope")`` from random DEM windows (SPEC 9).

    For setup ``s`` (rng ``default_rng([seed, s])``, drawn in this order): a window of
    ``W_d = round(window_d * G_d^DEM)`` cells at a uniform random offset; sun azimuth and elevation
    uniform in their ranges; ``n_entropy_samples`` distinct grid cells for the in-situ samples.
    Then, on the window at the DEM's native resolution: the cast-shadow shade map
    (:func:`shade_map`) and the slope objective (:func:`slope_map`, ``theta_ref`` the window's
    steepest slope unless ``critical_slope``), both resampled to the grid by area averaging
    (:func:`resample`; a coarse cell's shade is ``floor + (1 - floor) * sunlit fraction`` of its
    footprint).
    The entropy map (:func:`entropy_map`) is computed on the grid with the resampled elevation and
    slope angle as remote features. The window (generally a few km, see ``TerrainInfo``) is
    mapped onto the search domain.

    Args:
        setups: a count ``S`` or an iterable of non-negative setup ids.
        grid: ``G`` or ``(G1, G2)``.
        window: window side as a fraction of the DEM extent, in ``(0, 1]`` (or a pair per axis).
        sun_azimuth: degrees clockwise from north, a range ``(lo, hi)`` or a fixed value.
        sun_elevation: degrees above the horizon, a range or a fixed value, within ``(0, 90)``.
        n_entropy_samples: in-situ samples conditioning the entropy GP.
        seed: non-negative base seed.
        shade_floor, slope_floor, critical_slope: see :func:`shade_map` and :func:`slope_map`.
        entropy_outputs, entropy_threshold, entropy_length_scale, entropy_noise: ``n_outputs``,
            ``threshold``, ``length_scale`` and ``noise_var`` of :func:`entropy_map`.
        elevation: a :class:`DEM`, or a ``(G1, G2)`` elevation array in metres in the ij
            convention (then ``dx`` and ``dy`` in metres are required); default :func:`load_dem`.
        return_info: also return one :class:`TerrainInfo` per setup.

    Returns:
        ``(S, 3, G1, G2)`` float64, maps in the order of :data:`TERRAIN_OBJECTIVES`; with
        ``return_info`` the pair ``(maps, infos)``.
    """
    ids = _setup_ids(setups)
    G1, G2 = _grid_shape(grid)
    if elevation is None:
        dem = load_dem()
    elif isinstance(elevation, DEM):
        dem = elevation
    else:
        if dx is None or dy is None:
            raise ValueError("dx and dy (cell sizes in metres) are required with elevation=array")
        dem = DEM(
            _check_elevation(elevation), _check_cell(dx, "dx"), _check_cell(dy, "dy"), "user array"
        )
    z, cdx, cdy = _check_elevation(dem.elevation), float(dem.dx_m), float(dem.dy_m)
    frac = np.broadcast_to(np.asarray(window, dtype=np.float64), (2,))
    if np.any(~np.isfinite(frac)) or np.any(frac <= 0) or np.any(frac > 1):
        raise ValueError(f"window must be a fraction in (0, 1] (or a pair), got {window!r}")
    w1, w2 = (max(2, round(f * n)) for f, n in zip(frac, z.shape, strict=True))
    az_lo, az_hi = _angle_range(sun_azimuth, "sun_azimuth")
    el_lo, el_hi = _angle_range(sun_elevation, "sun_elevation")
    _check_sun(az_lo, el_lo)
    _check_sun(az_hi, el_hi)
    shade_floor = _check_floor(shade_floor, "shade_floor")
    slope_floor = _check_floor(slope_floor, "slope_floor")
    n_samp = int(n_entropy_samples)
    if n_samp != n_entropy_samples or not 0 <= n_samp <= G1 * G2:
        raise ValueError(
            f"n_entropy_samples must be an integer in [0, {G1 * G2}], got {n_entropy_samples!r}"
        )
    out = np.empty((len(ids), len(TERRAIN_OBJECTIVES), G1, G2))
    infos = []
    for k, s in enumerate(ids):
        rng = setup_rng(seed, s)
        i0 = int(rng.integers(0, z.shape[0] - w1 + 1))
        j0 = int(rng.integers(0, z.shape[1] - w2 + 1))
        az = float(rng.uniform(az_lo, az_hi))
        el = float(rng.uniform(el_lo, el_hi))
        cells = rng.choice(G1 * G2, size=n_samp, replace=False)
        samples = np.stack(np.divmod(cells, G2), axis=1).astype(np.int64)
        zw = dem_window(z, (i0, j0), (w1, w2))
        shadow = cast_shadow(zw, cdx, cdy, az, el)
        shade = np.where(shadow, shade_floor, 1.0)
        theta = slope_angle(zw, cdx, cdy)
        slope = _slope_objective(theta, slope_floor, critical_slope)
        coarse = resample(np.stack([shade, slope, zw, theta]), (G1, G2))
        # averages of values in [floor, 1]; clip the last-bit rounding of the matrix products
        out[k, 1] = np.clip(coarse[0], shade_floor, 1.0)
        out[k, 2] = np.clip(coarse[1], slope_floor, 1.0)
        out[k, 0] = entropy_map(
            coarse[2:],
            samples,
            length_scale=entropy_length_scale,
            noise_var=entropy_noise,
            n_outputs=entropy_outputs,
            threshold=entropy_threshold,
        )
        infos.append(
            TerrainInfo(
                setup=s,
                window_offset=(i0, j0),
                window_cells=(w1, w2),
                window_size_m=(w1 * cdx, w2 * cdy),
                sun_azimuth=az,
                sun_elevation=el,
                entropy_samples=samples,
                shadow_fraction=float(shadow.mean()),
                source=dem.source,
            )
        )
    check_maps(out, name="terrain maps", ndim=4)
    return (out, infos) if return_info else out
