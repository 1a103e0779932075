"""Slope: Sobel gradients, slope angle and the low-slope objective (SPEC 9)."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ergosense.maps.dem import check_cell, check_elevation, check_floor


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
    z = check_elevation(elevation)
    dx, dy = check_cell(dx, "dx"), check_cell(dy, "dy")
    zp = np.pad(z, 1, mode="reflect", reflect_type="odd")
    gx = ndimage.sobel(zp, axis=0)[1:-1, 1:-1] / (8.0 * dx)
    gy = ndimage.sobel(zp, axis=1)[1:-1, 1:-1] / (8.0 * dy)
    return gx, gy


def slope_angle(elevation, dx: float, dy: float) -> np.ndarray:
    """Slope angle ``theta = arctan(hypot(gx, gy))`` in radians, ``(G1, G2)`` (see
    :func:`terrain_gradient`)."""
    gx, gy = terrain_gradient(elevation, dx, dy)
    return np.arctan(np.hypot(gx, gy))


def slope_objective(theta: np.ndarray, floor: float, critical_slope) -> np.ndarray:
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
    floor = check_floor(floor, "floor")
    return slope_objective(slope_angle(elevation, dx, dy), floor, critical_slope)
