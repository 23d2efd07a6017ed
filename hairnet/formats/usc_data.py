"""USC-HairSalon `.data` strand files (SPEC §7).

Layout, little-endian, no header, every field 4 bytes::

    int32 n                      strand count
    n times:
        int32 p_i                point count of strand i
        float32[p_i][3]          x, y, z of each point, root first

A strand of one point is a bald root (a scalp sample without hair); a strand of zero
points is accepted too. Coordinates are metres in the SPEC §1 frame, which is the frame of
the USC-HairSalon database itself, so its files load without conversion.

Because every field is one 4-byte word, the whole file is read as one word array; only the
walk from one strand header to the next is a Python loop (one step per strand, no work per
point), and files whose strands all have one length skip even that. Its costs:
docs/BENCHMARKS.md, "Format writers and readers".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._strands import Strands, flatten, split

__all__ = ["dumps", "loads", "read", "write"]

_I32 = np.dtype("<i4")
_F32 = np.dtype("<f4")
_I32_MAX = 2**31 - 1


def dumps(strands: Strands) -> bytes:
    """Encode strands as a `.data` file.

    strands : (n, p, 3) float array, or a sequence of n (p_i, 3) float arrays; metres
    returns : bytes, 4 · (1 + n + 3 · sum p_i) long
    """
    counts, points = flatten(strands)
    n = len(counts)
    if int(counts.sum()) * 3 + n + 1 > _I32_MAX:
        raise ValueError("too many points for a .data file (int32 counts)")
    if n and (counts == counts[0]).all():  # uniform length: one row of words per strand
        p = int(counts[0])
        words = np.empty(1 + n * (1 + 3 * p), _F32)  # one buffer: each copy of 36 MB costs
        words.view(_I32)[0] = n  # its fresh-page faults again
        rows = words[1:].reshape(n, 1 + 3 * p)
        rows.view(_I32)[:, 0] = p
        rows[:, 1:] = points.reshape(n, 3 * p)
        return words.tobytes()
    # words: [n, p_0, xyz_0..., p_1, xyz_1..., ...]; headers sit at 1 + i + 3·(p_0..p_{i-1})
    header_at = 1 + np.arange(n) + 3 * (np.cumsum(counts) - counts)
    words = np.empty(1 + n + 3 * len(points), _F32)
    ints = words.view(_I32)
    ints[0] = n
    ints[header_at] = counts
    is_point = np.ones(len(words), bool)
    is_point[0] = False
    is_point[header_at] = False
    words[is_point] = points.reshape(-1)
    return words.tobytes()


def loads(data: bytes) -> list[np.ndarray]:
    """Decode a `.data` file.

    data : the file's bytes
    returns : n arrays (p_i, 3) float32, metres, root first (views into one array)

    Raises ValueError, naming the problem, when the data is truncated, has trailing
    bytes, a negative or impossible count, or non-finite coordinates. Counts are checked
    against the data size before anything is allocated, so a bogus count cannot hang the
    loop or allocate more than the file's own size.
    """
    data = memoryview(data).cast("B")
    size = len(data)
    if size < 4:
        raise ValueError(f".data file too short: {size} bytes, need at least 4 (strand count)")
    if size % 4:
        raise ValueError(f".data file size {size} is not a multiple of 4: truncated or corrupt")
    ints = np.frombuffer(data, _I32)
    total = len(ints)
    n = int(ints[0])
    if n < 0:
        raise ValueError(f".data strand count is negative ({n}): corrupt file")
    if n > total - 1:
        raise ValueError(
            f".data strand count {n} needs at least {4 * (n + 1)} bytes, file has {size}: "
            "truncated or corrupt"
        )

    # Uniform strand length (every network-made file): check every header at once and cut
    # the points out with one reshape.
    if n > 0:
        p = int(ints[1])
        if p >= 0 and 1 + n * (1 + 3 * p) == total and (ints[1 :: 1 + 3 * p] == p).all():
            words = np.frombuffer(data, _F32, offset=4).reshape(n, 1 + 3 * p)
            dense = words[:, 1:].astype(np.float32).reshape(n, p, 3)
            if not np.isfinite(dense).all():
                raise ValueError(".data contains NaN or infinite coordinates: corrupt file")
            return list(dense)

    # General case: walk the headers, one step per strand.
    counts = np.empty(n, np.int64)
    at = 1
    for i in range(n):
        if at >= total:
            raise ValueError(
                f".data truncated: header of strand {i} of {n} is past the end ({size} bytes)"
            )
        p = int(ints[at])
        if p < 0:
            raise ValueError(f".data strand {i} has a negative point count ({p})")
        end = at + 1 + 3 * p
        if end > total:
            raise ValueError(
                f".data truncated: strand {i} of {n} declares {p} points "
                f"({12 * p} bytes) but only {4 * (total - at - 1)} bytes remain"
            )
        counts[i] = p
        at = end
    if at != total:
        raise ValueError(
            f".data has {4 * (total - at)} trailing bytes after strand {n}: corrupt "
            "file or wrong strand count"
        )

    header_at = 1 + np.arange(n) + 3 * (np.cumsum(counts) - counts)
    is_point = np.ones(total, bool)
    is_point[0] = False
    is_point[header_at] = False
    points = np.frombuffer(data, _F32)[is_point].astype(np.float32, copy=False).reshape(-1, 3)
    if not np.isfinite(points).all():
        raise ValueError(".data contains NaN or infinite coordinates: corrupt file")
    return split(points, counts)


def read(path: str | Path) -> list[np.ndarray]:
    """Read a `.data` file. returns : n arrays (p_i, 3) float32, metres."""
    return loads(Path(path).read_bytes())


def write(path: str | Path, strands: Strands) -> None:
    """Write strands ((n, p, 3) or n × (p_i, 3), metres) as a `.data` file."""
    Path(path).write_bytes(dumps(strands))
