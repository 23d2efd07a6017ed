"""Building answers: JSON (fast path for big strand lists), binary files, common headers."""

from __future__ import annotations

import base64
import json

import numpy as np
from fastapi import Response

from .inference.model import POINTS

BINARY_CONTENT = {
    "application/x-npz": {"schema": {"type": "string", "format": "binary"}},
    "model/gltf-binary": {"schema": {"type": "string", "format": "binary"}},
    "application/octet-stream": {
        "schema": {"type": "string", "format": "binary"},
    },
    "application/zip": {"schema": {"type": "string", "format": "binary"}},
}


def dumps_json(content: object) -> bytes:
    """Compact JSON; orjson when installed (about 10× faster on 3 M coordinates)."""
    try:
        import orjson
    except ImportError:
        return json.dumps(content, separators=(",", ":"), allow_nan=False).encode()
    return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)


ARRAY_PIECE_VALUES = 1 << 16  # floats serialised in one call: ~2 ms holding the GIL
PIECE_BYTES = 1 << 21  # pieces of about this size are sent one after another
_TOKEN = "@@hairnet-array-{}@@"


def dumps_json_pieces(content: object) -> list[bytes]:
    """The compact JSON of `content` (as `dumps_json` writes it) as a list of byte pieces.

    Large numpy arrays (the strands) are written a slice at a time: orjson holds the GIL
    while it runs, so one 30K-strand array in one call would stop the event loop thread
    for 0.3 s even from a worker thread; slices of 64K values let it run every few ms. The
    pieces are sent as they are, never joined into one buffer.
    """
    arrays: list[np.ndarray] = []

    def swap(obj):
        if isinstance(obj, np.ndarray) and obj.size > ARRAY_PIECE_VALUES and obj.ndim >= 1:
            arrays.append(obj)
            return _TOKEN.format(len(arrays) - 1)
        if isinstance(obj, dict):
            return {k: swap(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [swap(v) for v in obj]
        return obj

    text = dumps_json(swap(content))
    if not arrays:
        return [text]
    pieces: list[bytes] = []
    rest = text
    for i, arr in enumerate(arrays):
        token = b'"' + _TOKEN.format(i).encode() + b'"'
        head, _, rest = rest.partition(token)
        pieces.append(head)
        pieces += _array_pieces(arr)
    pieces.append(rest)
    return _coalesce(pieces)


def _array_pieces(arr: np.ndarray) -> list[bytes]:
    rows = max(1, ARRAY_PIECE_VALUES // max(int(np.prod(arr.shape[1:])), 1))
    out = [b"["]
    for r0 in range(0, len(arr), rows):
        if r0:
            out.append(b",")
        out.append(dumps_json(arr[r0 : r0 + rows])[1:-1])
    out.append(b"]")
    return out


def _coalesce(pieces: list[bytes]) -> list[bytes]:
    """Join neighbouring small pieces into ones of about PIECE_BYTES (fewer sends)."""
    out: list[bytes] = []
    group: list[bytes] = []
    size = 0
    for p in pieces:
        group.append(p)
        size += len(p)
        if size >= PIECE_BYTES:
            out.append(b"".join(group))
            group, size = [], 0
    if group:
        out.append(b"".join(group))
    return out


def json_response(content: object, headers: dict[str, str] | None = None) -> Response:
    return Response(dumps_json(content), media_type="application/json", headers=headers)


def latent_list(z: np.ndarray) -> list[float]:
    """(D,) float32 → shortest decimal that reads back as the same float32."""
    return [float(str(v)) for v in np.asarray(z, np.float32)]


def latent_header(z: np.ndarray) -> str:
    """(D,) float32 → base64 of its little-endian bytes (the `X-Latent` header)."""
    return base64.b64encode(np.asarray(z, "<f4").tobytes()).decode("ascii")


def timings_ms(timings: dict[str, float]) -> dict[str, float]:
    """stage → seconds  ⇒  stage → milliseconds, rounded to 0.01 ms."""
    return {k: round(1000.0 * v, 2) for k, v in timings.items()}


def server_timing(timings_in_ms: dict[str, float]) -> str:
    """The `Server-Timing` header (browsers' devtools show it)."""
    return ", ".join(f"{k.replace('.', '-')};dur={v}" for k, v in timings_in_ms.items())


def file_response(data: bytes, media_type: str, filename: str, headers: dict[str, str]) -> Response:
    headers = {"Content-Disposition": f'attachment; filename="{filename}"', **headers}
    return Response(data, media_type=media_type, headers=headers)


def summary(version: str, count: int, height: int, width: int, ms: dict[str, float]) -> dict:
    """The fields every strand answer starts with: model, counts, grid, timings (ms)."""
    return {
        "model_version": version,
        "strand_count": count,
        "points_per_strand": POINTS,
        "point_count": count * POINTS,
        "grid": {"height": height, "width": width},
        "timings": ms,
    }
