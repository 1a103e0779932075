"""Argument checks of the belief functions (:mod:`ergosense.belief.reduced_rank`,
:mod:`ergosense.belief.grid`): shapes, dtypes and values, each a clear error naming the argument."""

from __future__ import annotations

import math

import torch

from .exact import hyperparameter

#: Kernels with a spectral density here (and in :func:`ergosense.belief.exact_posterior`).
KERNELS: tuple[str, ...] = ("se", "matern52")

#: How the prior map is looked up at an observation point.
INTERPOLATIONS: tuple[str, ...] = ("nearest", "bilinear")




def check_margin(margin) -> tuple[float, float]:
    try:
        out = (float(margin),) * 2 if isinstance(margin, int | float) else tuple(
            float(v) for v in margin)
    except (TypeError, ValueError):
        out = ()
    if len(out) != 2 or not all(math.isfinite(v) and v >= 0 for v in out):
        raise ValueError(
            f"margin must be a number >= 0 or a pair of them (domain units), got {margin!r}"
        )
    return out


def check_dtype(dtype) -> torch.dtype:
    if dtype not in (torch.float32, torch.float64):
        raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype!r}")
    return dtype


def per_element(value, B: int, name: str, *, dtype, device, zero_ok: bool = False):
    """A scalar or ``(B,)`` hyperparameter as a ``(B,)`` tensor, checked positive and finite."""
    return hyperparameter(value, B, name, zero_ok=zero_ok).to(dtype=dtype, device=device)


def check_prior_map(prior_map, dtype) -> torch.Tensor:
    m = torch.as_tensor(prior_map)
    if m.ndim != 3 or m.shape[1] < 2 or m.shape[2] < 2:
        raise ValueError(
            f"prior_map must have shape (B, G1, G2) with G1, G2 >= 2, got {tuple(m.shape)}"
        )
    if m.shape[0] < 1:
        raise ValueError("prior_map must hold at least one batch element, got B = 0")
    if m.is_complex() or m.dtype == torch.bool:
        raise ValueError(f"prior_map must be a real tensor, got dtype {m.dtype}")
    m = m.to(dtype)
    if not bool(torch.isfinite(m).all()):
        raise ValueError("prior_map contains NaN/inf; expected finite values")
    return m


def check_points(x, B: int | None, name: str, lengths=None, valid=None) -> torch.Tensor:
    """``(B, P, 2)`` points, finite and inside the box where ``valid`` ``(B, P)``."""
    t = torch.as_tensor(x)
    if t.ndim != 3 or t.shape[2] != 2 or (B is not None and t.shape[0] != B):
        lead = "B" if B is None else str(B)
        raise ValueError(f"{name} must have shape ({lead}, P, 2), got {tuple(t.shape)}")
    if not t.is_floating_point():
        t = t.to(torch.float64)
    live = t.reshape(-1, 2) if valid is None else t[valid]
    if not bool(torch.isfinite(live).all()):
        raise ValueError(f"{name} contains NaN/inf at unmasked points; expected finite points")
    if lengths is not None and live.numel():
        tol = 1e-9 * max(lengths)
        for d, length in enumerate(lengths):
            c = live[:, d]
            lo, hi = float(c.min()), float(c.max())
            if lo < -tol or hi > length + tol:
                bad = lo if lo < -tol else hi
                raise ValueError(
                    f"{name} has x{d + 1} = {bad!r} outside the domain [0, {length}]; "
                    f"expected points in the box [0, L1] x [0, L2]"
                )
    return t


def check_observations(x, y, mask, B: int, lengths, dtype, device):
    """Validated ``x (B, n, 2)``, ``y (B, n)``, ``mask (B, n)``; padded entries set to 0."""
    xt = torch.as_tensor(x)
    if xt.ndim != 3 or xt.shape[0] != B or xt.shape[2] != 2:
        raise ValueError(f"x must have shape ({B}, n, 2), got {tuple(xt.shape)}")
    n = xt.shape[1]
    yt = torch.as_tensor(y)
    if tuple(yt.shape) != (B, n):
        raise ValueError(f"y must have shape ({B}, {n}) to match x, got {tuple(yt.shape)}")
    if mask is None:
        mt = torch.ones(B, n, dtype=torch.bool, device=xt.device)
    else:
        mt = torch.as_tensor(mask)
        if mt.dtype != torch.bool:
            raise ValueError(f"mask must be a bool tensor (True = observed), got dtype {mt.dtype}")
        if tuple(mt.shape) != (B, n):
            raise ValueError(f"mask must have shape ({B}, {n}) to match x, got {tuple(mt.shape)}")
    mt = mt.to(xt.device)
    xt = check_points(xt, B, "x", lengths, mt)
    yt = yt.to(device=xt.device, dtype=xt.dtype if yt.is_floating_point() else torch.float64)
    if not bool(torch.isfinite(yt[mt]).all()):
        raise ValueError("y contains NaN/inf at unmasked observations; expected finite values")
    xt = torch.where(mt[..., None], xt, torch.zeros((), dtype=xt.dtype, device=xt.device))
    yt = torch.where(mt, yt, torch.zeros((), dtype=yt.dtype, device=yt.device))
    return xt.to(device=device, dtype=dtype), yt.to(device=device, dtype=dtype), mt.to(device)


# --------------------------------------------------------------------------------------------
# Basis, spectrum, prior-mean lookup
# --------------------------------------------------------------------------------------------
