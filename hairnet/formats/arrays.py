"""Strands as NumPy `.npz` archives and as JSON-ready nested lists.

NPZ: one member `strands` (n, p, 3) float32 in metres, plus any extra named arrays the
caller adds (for example `roots` (n, 3) float32 metres, `normals` (n, 3), `latent` (512,)
float32, the hairstyle's code z). Saved uncompressed by default: float32 coordinates
barely compress, and compressing costs many times the uncompressed write
(docs/BENCHMARKS.md, "Format writers and readers"). Loading never unpickles
(`allow_pickle=False`), so an archive cannot run code.

JSON: a list of strands, each a list of [x, y, z] in metres rounded to 4 decimals
(0.1 mm, far below the network's error). The HTTP API serialises it itself; these helpers
only convert.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ._strands import Strands, dense, flatten, split

__all__ = ["dumps_npz", "loads_npz", "read_npz", "write_npz", "to_json", "from_json"]

JSON_DECIMALS = 4  # metres → 0.1 mm


def dumps_npz(strands: Strands, /, compress: bool = False, **extra: np.ndarray) -> bytes:
    """Encode strands (and extra arrays) as an `.npz` archive.

    strands : (n, p, 3) float, metres (or a list of n (p, 3) arrays)
    compress : deflate the members (slower, hardly smaller for coordinates)
    extra : more arrays by name, e.g. roots=(n, 3) float32, latent=(512,) float32; names
        must be Python identifiers other than `strands`; object arrays are refused
    returns : bytes of the archive
    """
    arrays: dict[str, np.ndarray] = {"strands": dense(strands)}
    for name, value in extra.items():
        if not name.isidentifier():
            raise ValueError(f"npz member name {name!r} is not an identifier")
        if name in arrays:
            raise ValueError(f"npz member {name!r} given twice")
        arr = np.asarray(value)
        if arr.dtype == object:
            raise ValueError(f"npz member {name!r} is an object array (cannot load unpickled)")
        arrays[name] = arr
    buffer = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buffer, **arrays)
    return buffer.getvalue()


def loads_npz(data: bytes) -> dict[str, np.ndarray]:
    """Decode an `.npz` archive written by `dumps_npz`.

    data : the archive's bytes
    returns : dict of every member; `strands` (n, p, 3) float32, metres, always present
    Raises ValueError when the data is not an npz archive, a member is unreadable or
    pickled, or `strands` is missing or of the wrong shape.
    """
    try:
        with np.load(io.BytesIO(bytes(data)), allow_pickle=False) as archive:
            members = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise ValueError(f"not a readable npz archive: {err}") from None
    if "strands" not in members:
        raise ValueError(f"npz archive has no 'strands' member (has {sorted(members)})")
    strands = members["strands"]
    if strands.ndim != 3 or strands.shape[-1] != 3 or strands.dtype.kind != "f":
        raise ValueError(
            f"npz 'strands' must be (n, p, 3) float, got {strands.shape} {strands.dtype}"
        )
    members["strands"] = dense(strands)
    return members


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Read an `.npz` file; see `loads_npz`."""
    return loads_npz(Path(path).read_bytes())


def write_npz(path: str | Path, strands: Strands, **extra: np.ndarray) -> None:
    """Write strands (and extra arrays) as an `.npz` file; see `dumps_npz`."""
    Path(path).write_bytes(dumps_npz(strands, **extra))


def to_json(strands: Strands, decimals: int = JSON_DECIMALS) -> list[list[list[float]]]:
    """Strands as nested lists for JSON, rounded (default 0.1 mm).

    strands : (n, p, 3) float, or a sequence of n (p_i, 3) float arrays; metres
    returns : n lists of p_i [x, y, z] lists of Python floats, metres
    """
    counts, points = flatten(strands)  # validates shape and finiteness
    rounded = np.round(points.astype(np.float64), decimals) + 0.0  # + 0.0: no "-0.0"
    if isinstance(strands, np.ndarray) and strands.dtype != object:
        return rounded.reshape(strands.shape).tolist()
    return [s.tolist() for s in split(rounded, counts)]


def from_json(data: Sequence[Sequence[Sequence[float]]]) -> list[np.ndarray] | np.ndarray:
    """Nested lists (as `to_json` makes) back to arrays.

    data : n lists of p_i [x, y, z]; metres
    returns : (n, p, 3) float32 when every strand has the same length, else a list of
        n (p_i, 3) float32 arrays
    Raises ValueError on a point that is not three finite numbers.
    """
    if isinstance(data, Mapping) or isinstance(data, str | bytes):
        raise ValueError("strand JSON must be a list of strands")
    arrays = []
    for i, strand in enumerate(data):
        try:
            arr = np.asarray(strand, np.float32)
        except (TypeError, ValueError):
            raise ValueError(f"strand {i} is not a list of [x, y, z] numbers") from None
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"strand {i} must be a list of [x, y, z], got shape {arr.shape}")
        arrays.append(arr)
    counts, points = flatten(arrays)
    if len(counts) and (counts == counts[0]).all():
        return points.reshape(len(counts), int(counts[0]), 3)
    return arrays
