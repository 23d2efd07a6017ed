"""Strand containers shared by the format modules: normalisation at the file boundary.

Two in-memory forms of a hairstyle are accepted everywhere:

- a dense array ``(n, p, 3)`` (every strand has ``p`` points, as the network produces), or
- a sequence of ``n`` arrays ``(p_i, 3)`` (strands of varying length, as in `.data` files).

Both are reduced here to the flat form the binary formats store: ``counts (n,) int64`` and
``points (sum p_i, 3) float32``. All coordinates are metres in the SPEC §1 frame (y up,
face toward +z); no module of this package converts units or axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Strands = np.ndarray | Sequence[np.ndarray]
"""(n, p, 3) float array, or a sequence of (p_i, 3) float arrays; metres."""


def flatten(strands: Strands, what: str = "strands") -> tuple[np.ndarray, np.ndarray]:
    """Strands as point counts and one contiguous point array.

    strands : (n, p, 3) float array, or a sequence of n (p_i, 3) float arrays; metres
    returns : counts (n,) int64; points (sum p_i, 3) float32, C order, metres

    Raises ValueError on a wrong shape or a non-finite coordinate.
    """
    if isinstance(strands, np.ndarray) and strands.dtype != object:
        if strands.ndim != 3 or strands.shape[-1] != 3:
            raise ValueError(f"{what} must have shape (n, p, 3), got {strands.shape}")
        n, p = strands.shape[:2]
        counts = np.full(n, p, np.int64)
        points = np.ascontiguousarray(strands, np.float32).reshape(n * p, 3)
    else:
        arrays = [np.asarray(s, np.float32) for s in strands]
        for i, s in enumerate(arrays):
            if s.ndim != 2 or s.shape[1] != 3:
                raise ValueError(f"{what}[{i}] must have shape (p, 3), got {s.shape}")
        counts = np.array([len(s) for s in arrays], np.int64)
        points = np.concatenate(arrays) if arrays else np.zeros((0, 3), np.float32)
        points = np.ascontiguousarray(points, np.float32)
    if not np.isfinite(points).all():
        raise ValueError(f"{what} contain NaN or infinite coordinates")
    return counts, points


def split(points: np.ndarray, counts: np.ndarray) -> list[np.ndarray]:
    """Inverse of `flatten`: cut one point array into strands (views, no copies).

    points : (sum counts, 3) float32, metres
    counts : (n,) int
    returns : n arrays (counts[i], 3) float32
    """
    ends = np.cumsum(counts).tolist()  # plain ints: slicing is several times faster than np.split
    return [points[a:b] for a, b in zip([0, *ends][:-1], ends, strict=True)]


def dense(strands: Strands, what: str = "strands") -> np.ndarray:
    """Strands as one dense array; every strand must have the same number of points.

    strands : (n, p, 3) float array, or a sequence of n (p, 3) float arrays; metres
    returns : (n, p, 3) float32, C order, metres
    """
    counts, points = flatten(strands, what)
    if len(counts) == 0:
        raise ValueError(f"{what}: at least one strand is needed")
    if (counts != counts[0]).any():
        raise ValueError(
            f"{what} must all have the same number of points, got {counts.min()}..{counts.max()}"
        )
    return points.reshape(len(counts), int(counts[0]), 3)


def point_fraction(counts: np.ndarray) -> np.ndarray:
    """Position of every point along its strand: 0 at the root, 1 at the tip.

    counts : (n,) int, points per strand
    returns : (sum counts,) float32; a 1-point strand gets 0
    """
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    index = np.arange(total) - starts  # point index within its strand
    last = np.repeat(np.maximum(counts - 1, 1), counts)
    return (index / last).astype(np.float32)


def bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis minimum and maximum of a point array.

    points : (m, 3) float, m ≥ 1
    returns : lo (3,), hi (3,), same dtype as points

    `points.min(axis=0)` on a (m, 3) array is a strided reduction, many times slower than
    reducing rows of 64 points first, as done here.
    """
    flat = np.ascontiguousarray(points).reshape(-1, 3)
    head = len(flat) // 64 * 64
    blocks = flat[:head].reshape(-1, 192)
    parts_lo = [flat[head:]] if head < len(flat) else []
    parts_hi = list(parts_lo)
    if head:
        parts_lo.append(blocks.min(axis=0).reshape(64, 3))
        parts_hi.append(blocks.max(axis=0).reshape(64, 3))
    return np.concatenate(parts_lo).min(axis=0), np.concatenate(parts_hi).max(axis=0)
