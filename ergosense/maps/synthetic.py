"""Synthetic objective maps: sums of Gaussian peaks at random places (SPEC 8, paper Sec. IV-A).

Grid convention (whole project, SPEC 1): a map is a float64 array of shape ``(G1, G2)`` and
``map[i, j]`` is the value at the cell centred at

    x1 = (i + 0.5) * L1 / G1,    x2 = (j + 0.5) * L2 / G2      ("ij" indexing),

so axis 0 is ``x1`` (east) and axis 1 is ``x2`` (north). A set of objective maps for one setup is
``(N, G1, G2)``; a batch of setups is ``(S, N, G1, G2)``. Maps are non-negative and need not be
normalised (the engine normalises them to densities). Plot with
``imshow(map.T, origin="lower", extent=(0, L1, 0, L2))``.

Seeding: setup id ``s`` draws only from ``np.random.default_rng([seed, s])``, so a setup is the same
map set whether it is built alone or inside any batch.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ergosense.core.validation import check_maps

__all__ = ["SyntheticInfo", "cell_centres", "gaussian_peaks", "setup_rng", "synthetic_maps"]


def grid_shape(grid) -> tuple[int, int]:
    """``grid`` as ``(G1, G2)``: an int ``G`` means ``(G, G)``."""
    if isinstance(grid, (int, np.integer)) and not isinstance(grid, bool):
        shape = (int(grid), int(grid))
    else:
        try:
            shape = tuple(int(g) for g in grid)
        except (TypeError, ValueError):
            raise TypeError(f"grid must be an int or a pair (G1, G2), got {grid!r}") from None
        if len(shape) != 2 or any(float(g) != int(g) for g in grid):
            raise ValueError(f"grid must be an int or a pair of ints (G1, G2), got {grid!r}")
    if min(shape) < 2:
        raise ValueError(f"grid must have at least 2 cells per axis, got {grid!r}")
    return shape


def _domain(domain) -> tuple[float, float]:
    """``domain`` as ``(L1, L2)`` with positive finite sides."""
    try:
        L1, L2 = (float(v) for v in domain)
    except (TypeError, ValueError):
        msg = f"domain must be a pair (L1, L2) of positive numbers, got {domain!r}"
        raise ValueError(msg) from None
    if not (np.isfinite(L1) and np.isfinite(L2) and L1 > 0 and L2 > 0):
        raise ValueError(f"domain must be a pair (L1, L2) of positive numbers, got {domain!r}")
    return L1, L2


def setup_id_list(setups) -> list[int]:
    """Setup ids from a count ``S`` (ids ``0 .. S-1``) or an iterable of non-negative ints."""
    if isinstance(setups, bool):
        raise TypeError(f"setups must be a count or an iterable of setup ids, got {setups!r}")
    if isinstance(setups, (int, np.integer)):
        if setups < 1:
            raise ValueError(f"setups must be a count >= 1, got {setups!r}")
        return list(range(int(setups)))
    if not isinstance(setups, Iterable):
        raise TypeError(f"setups must be a count or an iterable of setup ids, got {setups!r}")
    ids = list(setups)
    if not ids:
        raise ValueError("setups is empty; expected at least one setup id")
    for s in ids:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"setup ids must be non-negative integers, got {s!r} in {ids!r}")
    return [int(s) for s in ids]


def range_pair(value, name: str) -> tuple:
    """``(lo, hi)`` of a number ``v`` (``(v, v)``) or a pair ``[lo, hi]``; anything else (a
    list of one or three values, say) is a ``ValueError`` naming ``name`` and the value."""
    if np.isscalar(value):
        return value, value
    try:
        pair = tuple(value)
    except TypeError:
        pair = ()
    if len(pair) != 2 or not all(np.isscalar(v) for v in pair):
        raise ValueError(f"{name} must be a number or a range [lo, hi], got {value!r}")
    return pair


def _int_range(value, *, name: str, minimum: int) -> tuple[int, int]:
    """An inclusive integer range ``(lo, hi)``; an int ``n`` means ``(n, n)``."""
    lo, hi = range_pair(value, name)
    if int(lo) != lo or int(hi) != hi or not minimum <= lo <= hi:
        raise ValueError(f"{name} must be integers lo <= hi with lo >= {minimum}, got {value!r}")
    return int(lo), int(hi)


def _float_range(
    value, *, name: str, low: float = 0.0, low_open: bool = True
) -> tuple[float, float]:
    """A float range ``(lo, hi)`` with ``lo <= hi``; a number ``v`` means ``(v, v)``."""
    lo, hi = range_pair(value, name)
    lo, hi = float(lo), float(hi)
    ok_low = lo > low if low_open else lo >= low
    if not (np.isfinite(lo) and np.isfinite(hi) and ok_low and lo <= hi):
        bound = f"> {low}" if low_open else f">= {low}"
        raise ValueError(f"{name} must be a range lo <= hi with lo {bound}, got {value!r}")
    return lo, hi


def setup_rng(seed: int, setup: int) -> np.random.Generator:
    """The generator of setup ``setup``: ``default_rng([seed, setup])``, whatever the batch."""
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng([int(seed), int(setup)])


def cell_centres(grid=64, domain=(1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre coordinates ``x1`` of shape ``(G1,)`` and ``x2`` of shape ``(G2,)``.

    ``x1[i] = (i + 0.5) L1 / G1`` and ``x2[j] = (j + 0.5) L2 / G2`` (SPEC 1, "ij" indexing).
    """
    G1, G2 = grid_shape(grid)
    L1, L2 = _domain(domain)
    return (np.arange(G1) + 0.5) * (L1 / G1), (np.arange(G2) + 0.5) * (L2 / G2)


def gaussian_peaks(centres, widths, amplitudes, grid=64, domain=(1.0, 1.0)) -> np.ndarray:
    """A sum of axis-aligned Gaussian peaks on the grid.

    ``phi(x) = sum_p a_p exp(-((x1 - c_p1)^2 / (2 s_p1^2) + (x2 - c_p2)^2 / (2 s_p2^2)))``

    Args:
        centres: ``(P, 2)`` peak centres ``(c1, c2)`` in domain units.
        widths: ``(P,)`` isotropic or ``(P, 2)`` per-axis standard deviations in domain units.
        amplitudes: ``(P,)`` peak heights (positive).
        grid: ``G`` or ``(G1, G2)``.
        domain: ``(L1, L2)``.

    Returns:
        ``(G1, G2)`` float64 map (ij indexing).
    """
    c = np.atleast_2d(np.asarray(centres, dtype=np.float64))
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(f"centres must have shape (P, 2), got {np.shape(centres)}")
    P = c.shape[0]
    w = np.asarray(widths, dtype=np.float64)
    w = np.broadcast_to(w.reshape(P, 1) if w.size == P else w, (P, 2))
    a = np.broadcast_to(np.asarray(amplitudes, dtype=np.float64).reshape(-1), (P,))
    if np.any(w <= 0) or np.any(a <= 0):
        raise ValueError("widths and amplitudes must be positive")
    x1, x2 = cell_centres(grid, domain)
    g1 = np.exp(-0.5 * ((x1[None, :] - c[:, 0:1]) / w[:, 0:1]) ** 2)  # (P, G1)
    g2 = np.exp(-0.5 * ((x2[None, :] - c[:, 1:2]) / w[:, 1:2]) ** 2)  # (P, G2)
    return np.einsum("p,pi,pj->ij", a, g1, g2)


@dataclass(frozen=True)
class SyntheticInfo:
    """What was drawn for one synthetic setup (per map, the peaks placed).

    ``centres[n]``: ``(P_n, 2)`` in domain units; ``widths[n]``: ``(P_n,)`` standard deviations as
    fractions of the domain side (``s_p,d = widths * L_d``); ``amplitudes[n]``: ``(P_n,)``.
    """

    setup: int
    centres: tuple[np.ndarray, ...]
    widths: tuple[np.ndarray, ...]
    amplitudes: tuple[np.ndarray, ...]


def synthetic_maps(
    setups,
    n_maps: int = 3,
    grid=64,
    n_peaks=(1, 3),
    width=(0.05, 0.15),
    margin: float = 0.1,
    domain=(1.0, 1.0),
    seed: int = 0,
    *,
    amplitude=(0.5, 1.0),
    return_info: bool = False,
):
    """Per setup, ``n_maps`` maps each a sum of Gaussian peaks at random places (SPEC 8).

    For every setup ``s`` (rng ``default_rng([seed, s])``) and map ``n``, draw in this order:
    ``P ~ U{n_peaks[0], ..., n_peaks[1]}`` peaks; centres ``c_d ~ U(margin L_d, (1 - margin) L_d)``;
    widths ``w ~ U(width)`` (fraction of the domain side, ``s_d = w L_d``); amplitudes
    ``a ~ U(amplitude)``. The map is ``sum_p a_p exp(-|(x - c_p) / s_p|^2 / 2)`` (see
    :func:`gaussian_peaks`); Gaussians never vanish, so every map has positive mass.

    Args:
        setups: a count ``S`` (ids ``0 .. S-1``) or an iterable of non-negative setup ids.
        n_maps: ``N``, objective maps per setup.
        grid: ``G`` or ``(G1, G2)``.
        n_peaks: inclusive range of the number of peaks per map.
        width: range of peak standard deviations as a fraction of the domain side.
        margin: peak centres are at least this fraction of the side from the border.
        domain: ``(L1, L2)``.
        seed: non-negative base seed.
        amplitude: range of peak heights.
        return_info: also return one :class:`SyntheticInfo` per setup.

    Returns:
        ``(S, N, G1, G2)`` float64 array; with ``return_info`` the pair ``(maps, infos)``.
    """
    ids = setup_id_list(setups)
    if isinstance(n_maps, bool) or int(n_maps) != n_maps or n_maps < 1:
        raise ValueError(f"n_maps must be an integer >= 1, got {n_maps!r}")
    G1, G2 = grid_shape(grid)
    L = np.asarray(_domain(domain))
    p_lo, p_hi = _int_range(n_peaks, name="n_peaks", minimum=1)
    w_lo, w_hi = _float_range(width, name="width")
    a_lo, a_hi = _float_range(amplitude, name="amplitude")
    if not 0.0 <= float(margin) < 0.5:
        raise ValueError(f"margin must be a fraction in [0, 0.5), got {margin!r}")
    margin = float(margin)
    out = np.empty((len(ids), int(n_maps), G1, G2))
    infos = []
    for k, s in enumerate(ids):
        rng = setup_rng(seed, s)
        cs, ws, amps = [], [], []
        for n in range(int(n_maps)):
            P = int(rng.integers(p_lo, p_hi + 1))
            c = L * (margin + (1.0 - 2.0 * margin) * rng.random((P, 2)))
            w = rng.uniform(w_lo, w_hi, size=P)
            a = rng.uniform(a_lo, a_hi, size=P)
            out[k, n] = gaussian_peaks(c, w[:, None] * L[None, :], a, (G1, G2), tuple(L))
            cs.append(c)
            ws.append(w)
            amps.append(a)
        infos.append(SyntheticInfo(s, tuple(cs), tuple(ws), tuple(amps)))
    check_maps(out, name="synthetic maps", ndim=4)
    return (out, infos) if return_info else out
