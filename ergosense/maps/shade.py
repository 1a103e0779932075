"""Shade: cast shadows by ray marching towards the sun (SPEC 9; conventions in :mod:`.dem`)."""

from __future__ import annotations

import math

import numpy as np

from ergosense.maps.dem import check_cell, check_elevation, check_floor, check_sun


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
    z = check_elevation(elevation)
    dx, dy = check_cell(dx, "dx"), check_cell(dy, "dy")
    az, el = check_sun(sun_azimuth, sun_elevation)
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
    floor = check_floor(floor, "floor")
    return np.where(cast_shadow(elevation, dx, dy, sun_azimuth, sun_elevation), floor, 1.0)
