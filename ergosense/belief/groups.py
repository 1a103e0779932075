"""Batch elements grouped by how many observations they hold, so padding costs little.

A mission's (element, sensor) pairs hold from none to hundreds of observations, padded to the
largest count. An exact GP costs ``O(n^3)`` per element in the padded ``n``, so one batch padded to
the largest count spends most of its time on padding (at a 10-50 % budget sweep's mix of counts,
about 95 % of the factorisation). Grouping the elements by their own count, each group padded to
a size of the fixed ladder

    8, 12, 16, 24, 32, 48, 64, 96, ...     (2^k and 3 * 2^(k-1); from 8 on at most 1.5x the count),

keeps the padding small, and since an element's padded size depends on its own count only, its
numbers do not depend on the other elements of the batch. Elements without observations form no
group (their posterior is the prior).
"""

from __future__ import annotations

import torch

__all__ = ["compact", "count_groups", "padded_count"]

SMALLEST = 8


def padded_count(count: int) -> int:
    """The smallest ladder size ``>= count`` (module docstring); 0 for ``count = 0``."""
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if count == 0:
        return 0
    size = SMALLEST
    while size < count:
        size = size * 3 // 2 if size & (size - 1) == 0 else size * 4 // 3
    return size


def compact(mask: torch.Tensor, *values: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """``(mask, *values)`` with each row's real points (``mask`` ``(B, n)`` True) first, in their
    order, and ``n`` set to the ladder size of the largest count (cutting padding or adding it:
    mask False, values 0), so every group of :func:`count_groups` fits.
    ``values``: ``(B, n, ...)`` each."""
    B, n = mask.shape
    width = padded_count(int(mask.sum(dim=1).max())) if B and n else 0
    key = (~mask).to(torch.int64) * n + torch.arange(n, device=mask.device)
    order = torch.argsort(key, dim=1)[:, :width]  # (B, min(n, width))
    real = mask.gather(1, order)

    def place(v: torch.Tensor) -> torch.Tensor:
        trail = (1,) * (v.ndim - 2)
        got = v.gather(1, order.reshape(B, -1, *trail).expand(B, -1, *v.shape[2:]))
        got = torch.where(real.reshape(B, -1, *trail), got, torch.zeros((), dtype=v.dtype))
        pad = torch.zeros(B, width - got.shape[1], *v.shape[2:], dtype=v.dtype, device=v.device)
        return torch.cat([got, pad], dim=1)

    widened = torch.zeros(B, width, dtype=torch.bool, device=mask.device)
    widened[:, :real.shape[1]] = real
    return (widened, *(place(v) for v in values))


def count_groups(mask: torch.Tensor) -> list[tuple[torch.Tensor, int]]:
    """``[(elements (b,), size)]``: the batch elements of a mask ``(B, n)`` from :func:`compact`
    grouped by :func:`padded_count` of their real points, smallest size first; a group's points
    are ``[:, :size]``."""
    counts = mask.sum(dim=1).tolist()
    sizes: dict[int, list[int]] = {}
    for b, c in enumerate(counts):
        if c:
            sizes.setdefault(padded_count(int(c)), []).append(b)
    return [(torch.as_tensor(sizes[s], dtype=torch.int64), s) for s in sorted(sizes)]
