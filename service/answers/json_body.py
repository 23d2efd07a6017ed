"""The JSON answer: compact JSON written in pieces off the event loop, sent unjoined."""

from __future__ import annotations

import numpy as np
import orjson
from fastapi import Response

from ..admission import Ticket
from ..flow.offload import in_thread
from ..runtime import Runtime


def dumps_json(content: object) -> bytes:
    """Compact JSON by orjson (many times faster than `json` on 3 M coordinates), numpy
    arrays written natively."""
    return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)


ARRAY_PIECE_VALUES = 1 << 16  # floats serialised in one call, holding the GIL
PIECE_BYTES = 1 << 21  # pieces of about this size are sent one after another
_TOKEN = "@@hairnet-array-{}@@"


def dumps_json_pieces(content: object) -> list[bytes]:
    """The compact JSON of `content` (as `dumps_json` writes it) as a list of byte pieces.

    Large numpy arrays (the strands) are written a slice at a time: orjson holds the GIL
    while it runs, so one 30K-strand array in one call would stop the event loop thread
    for a noticeable time even from a worker thread; slices of 64K values hold the GIL
    briefly each and let the loop run between them. The pieces are sent as they are,
    never joined into one buffer.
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


def strands_json(strands: np.ndarray) -> np.ndarray:
    """(n, p, 3) float32 → what `dumps_json` writes as nested lists, 0.1 mm: the rounded
    float32 array itself (orjson writes numpy arrays natively, several times faster than
    building lists with `hairnet.formats.arrays.to_json` for 30K strands on 2 busy cores;
    docs/BENCHMARKS.md, "Figures moved out of the code")."""
    from hairnet.formats.arrays import JSON_DECIMALS

    return np.round(np.asarray(strands, np.float32), JSON_DECIMALS) + np.float32(0.0)


class BodyPieces(Response):
    """A 200 answer whose body is sent as several pieces (no join into one buffer)."""

    def __init__(self, pieces: list[bytes], media_type: str, headers: dict[str, str]):
        self.pieces = pieces
        super().__init__(b"", media_type=media_type, headers=headers)
        length = str(sum(len(p) for p in pieces)).encode()
        self.raw_headers = [
            (k, length if k == b"content-length" else v) for k, v in self.raw_headers
        ]

    async def __call__(self, scope, receive, send) -> None:
        await send(
            {"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers}
        )
        last = len(self.pieces) - 1
        for i, piece in enumerate(self.pieces):
            await send({"type": "http.response.body", "body": piece, "more_body": i < last})
        if not self.pieces:
            await send({"type": "http.response.body", "body": b""})


async def answer_json(runtime: Runtime, ticket: Ticket, content: object, headers: dict) -> Response:
    """The JSON answer, serialised off the event loop in pieces (stage `serialise`)."""
    pieces = await in_thread(
        ticket, dumps_json_pieces, content, pool=runtime.stages, stage="serialise"
    )
    return BodyPieces(pieces, "application/json", headers)
