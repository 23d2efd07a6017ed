"""Cem Yuksel's `.hair` strand files (SPEC §7; http://www.cemyuksel.com/research/hairmodels/).

Layout, little-endian::

    offset  size  field
         0     4  "HAIR"
         4     4  uint32 strand count n
         8     4  uint32 point count (sum over strands)
        12     4  uint32 flags: bit0 segments array, bit1 points array, bit2 thickness
                  array, bit3 transparency array, bit4 colour array
        16     4  uint32 default segments per strand (used when there is no segments array)
        20     4  float32 default thickness
        24     4  float32 default transparency
        28    12  float32[3] default colour
        40    88  char[88] info, NUL padded
       128        uint16[n] segments per strand (points = segments + 1)  if bit0
                  float32[points][3] points                              if bit1
                  float32[points] thickness                              if bit2
                  float32[points] transparency                           if bit3
                  float32[points][3] colour                              if bit4

The format has no unit; this project writes and reads metres in the SPEC §1 frame (many
published `.hair` models are in centimetres with z up: convert them yourself). A strand
has at least one point (0 segments: a bald root) and at most 65,536 points. Its costs:
docs/BENCHMARKS.md, "Format writers and readers".
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._strands import Strands, flatten, split

__all__ = ["HairFile", "dumps", "loads", "parse", "read", "write"]

MAGIC = b"HAIR"
HEADER_SIZE = 128
INFO_SIZE = 88

SEGMENTS, POINTS, THICKNESS, TRANSPARENCY, COLORS = (1 << k for k in range(5))
_KNOWN_FLAGS = SEGMENTS | POINTS | THICKNESS | TRANSPARENCY | COLORS

_HEADER = np.dtype(
    [
        ("magic", "S4"),
        ("strands", "<u4"),
        ("points", "<u4"),
        ("flags", "<u4"),
        ("segments", "<u4"),
        ("thickness", "<f4"),
        ("transparency", "<f4"),
        ("color", "<f4", (3,)),
        ("info", "S88"),
    ]
)
assert _HEADER.itemsize == HEADER_SIZE


@dataclass(frozen=True)
class HairFile:
    """Everything a `.hair` file holds, decoded.

    strands : n arrays (p_i, 3) float32, metres, root first
    thickness : (sum p_i,) float32 per point, metres, or None (then `default_thickness`)
    transparency : (sum p_i,) float32 per point in [0, 1], or None
    colors : (sum p_i, 3) float32 per point, linear RGB in [0, 1], or None
    default_thickness, default_transparency : float
    default_color : (3,) float32
    info : the header's info text
    """

    strands: list[np.ndarray]
    thickness: np.ndarray | None
    transparency: np.ndarray | None
    colors: np.ndarray | None
    default_thickness: float
    default_transparency: float
    default_color: np.ndarray
    info: str


def _as_float_array(values) -> np.ndarray | None:
    """values as a float32 array, or None for a ragged list (one array per strand)."""
    if isinstance(values, np.ndarray) and values.dtype != object:
        return values.astype(np.float32, copy=False)
    try:
        return np.asarray(values, np.float32)
    except ValueError:
        return None


def _per_point(values, total: int, width: int, what: str) -> np.ndarray:
    """A per-point attribute as one flat float32 array, (total,) or (total, width)."""
    arr = _as_float_array(values)
    if arr is None:
        arr = np.concatenate([np.asarray(v, np.float32).reshape(-1, width) for v in values])
    arr = arr.reshape(-1, width) if width > 1 else arr.reshape(-1)
    if len(arr) != total:
        raise ValueError(f"{what} has {len(arr)} values, the strands have {total} points")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} contains NaN or infinite values")
    return arr


def _info_bytes(info: str) -> bytes:
    """UTF-8, cut to 87 bytes on a character boundary, so a C reader finds a NUL."""
    raw = info.encode("utf-8")[: INFO_SIZE - 1]
    return raw.decode("utf-8", errors="ignore").encode("utf-8")


def dumps(
    strands: Strands,
    thickness: float | np.ndarray | list | None = None,
    transparency: float | np.ndarray | list | None = None,
    colors: np.ndarray | list | None = None,
    info: str = "HairNet service (SPEC frame: y up, face +z, metres)",
) -> bytes:
    """Encode strands as a `.hair` file.

    strands : (n, p, 3) float array, or a sequence of n (p_i, 3) float arrays; metres;
        every strand needs 1..65,536 points
    thickness : None (header default 0.0001 m), a float (header default only), or one value
        per point, as (sum p_i,) / (n, p) / a list of (p_i,) arrays; metres
    transparency : None (header default 0), a float, or per point like `thickness`
    colors : None (header default dark brown), (3,) RGB for all, or per point
        ((sum p_i, 3) / (n, p, 3) / a list of (p_i, 3)); linear RGB in [0, 1]
    info : text for the header's 88-byte info field (cut to 87 UTF-8 bytes)
    returns : bytes
    """
    counts, points = flatten(strands)
    n, total = len(counts), len(points)
    if n and counts.min() < 1:
        raise ValueError(".hair cannot store a strand of 0 points (use 1 point: a bald root)")
    if n and counts.max() > 65536:
        raise ValueError(f".hair strands hold at most 65,536 points, got {counts.max()}")
    if total >= 2**32:
        raise ValueError(".hair point count exceeds uint32")

    header = np.zeros((), _HEADER)
    header["magic"] = MAGIC
    header["strands"] = n
    header["points"] = total
    header["segments"] = int(counts[0]) - 1 if n else 0
    header["thickness"] = 1e-4
    header["transparency"] = 0.0
    header["color"] = (0.25, 0.15, 0.08)
    header["info"] = _info_bytes(info)
    flags = SEGMENTS | POINTS
    arrays = [(counts - 1).astype("<u2").tobytes(), points.astype("<f4").tobytes()]

    for bit, key, value in (
        (THICKNESS, "thickness", thickness),
        (TRANSPARENCY, "transparency", transparency),
    ):
        if value is None:
            continue
        arr = _as_float_array(value)
        if arr is not None and arr.ndim == 0:  # one value for every point: header only
            if not np.isfinite(arr):
                raise ValueError(f"{key} must be finite, got {value}")
            header[key] = arr
        else:
            flags |= bit
            arrays.append(_per_point(value, total, 1, key).astype("<f4").tobytes())
    if colors is not None:
        arr = _as_float_array(colors)
        if arr is not None and arr.shape == (3,):  # one colour for every point
            if not np.isfinite(arr).all():
                raise ValueError("colors must be finite")
            header["color"] = arr
        else:
            flags |= COLORS
            arrays.append(_per_point(colors, total, 3, "colors").astype("<f4").tobytes())
    header["flags"] = flags
    return header.tobytes() + b"".join(arrays)


def parse(data: bytes) -> HairFile:
    """Decode a `.hair` file with all its optional arrays.

    data : the file's bytes
    returns : HairFile (strands as views into one (sum p_i, 3) float32 array)

    Raises ValueError, naming the problem, on a wrong magic, unknown flags, a size that
    does not match the header's counts (truncated or trailing bytes), segments that do
    not add up to the point count, a file without points, or non-finite values. Sizes are
    checked before anything is allocated.
    """
    data = memoryview(data).cast("B")
    size = len(data)
    if size < HEADER_SIZE:
        raise ValueError(f".hair file too short: {size} bytes, the header alone is 128")
    header = np.frombuffer(data, _HEADER, count=1)[0]
    if bytes(header["magic"]) != MAGIC:
        raise ValueError(f".hair magic must be b'HAIR', got {bytes(data[:4])!r}")
    n, total, flags = int(header["strands"]), int(header["points"]), int(header["flags"])
    if flags & ~_KNOWN_FLAGS:
        raise ValueError(f".hair header has unknown flag bits 0x{flags & ~_KNOWN_FLAGS:x}")
    if not flags & POINTS:
        raise ValueError(".hair file has no points array (flag bit 1 clear)")

    expected = HEADER_SIZE + 12 * total
    expected += 2 * n if flags & SEGMENTS else 0
    expected += 4 * total if flags & THICKNESS else 0
    expected += 4 * total if flags & TRANSPARENCY else 0
    expected += 12 * total if flags & COLORS else 0
    if size < expected:
        raise ValueError(
            f".hair truncated: header declares {n} strands and {total} points "
            f"(flags 0x{flags:x}), which need {expected} bytes; file has {size}"
        )
    if size > expected:
        raise ValueError(
            f".hair has {size - expected} trailing bytes after its arrays "
            f"({n} strands, {total} points, flags 0x{flags:x}): corrupt header or file"
        )

    at = HEADER_SIZE
    if flags & SEGMENTS:
        counts = np.frombuffer(data, "<u2", count=n, offset=at).astype(np.int64) + 1
        at += 2 * n
    else:
        counts = np.full(n, int(header["segments"]) + 1, np.int64)
    if int(counts.sum()) != total:
        source = "the segments array" if flags & SEGMENTS else "default segments × strands"
        raise ValueError(
            f".hair point count mismatch: header says {total} points, {source} gives "
            f"{int(counts.sum())}"
        )

    def take(width: int, what: str) -> np.ndarray:
        nonlocal at
        arr = np.frombuffer(data, "<f4", count=total * width, offset=at).astype(np.float32)
        at += 4 * total * width
        if not np.isfinite(arr).all():
            raise ValueError(f".hair {what} array contains NaN or infinite values")
        return arr.reshape(total, width) if width > 1 else arr

    points = take(3, "points")
    thickness = take(1, "thickness") if flags & THICKNESS else None
    transparency = take(1, "transparency") if flags & TRANSPARENCY else None
    colors = take(3, "colour") if flags & COLORS else None
    info = bytes(header["info"]).split(b"\0", 1)[0].decode("utf-8", errors="replace")
    return HairFile(
        strands=split(points, counts),
        thickness=thickness,
        transparency=transparency,
        colors=colors,
        default_thickness=float(header["thickness"]),
        default_transparency=float(header["transparency"]),
        default_color=np.array(header["color"], np.float32),
        info=info,
    )


def loads(data: bytes) -> list[np.ndarray]:
    """Decode a `.hair` file's strands. returns : n arrays (p_i, 3) float32, metres."""
    return parse(data).strands


def read(path: str | Path) -> list[np.ndarray]:
    """Read a `.hair` file's strands. returns : n arrays (p_i, 3) float32, metres."""
    return loads(Path(path).read_bytes())


def write(path: str | Path, strands: Strands, **options) -> None:
    """Write strands as a `.hair` file; `options` as for `dumps`."""
    Path(path).write_bytes(dumps(strands, **options))
