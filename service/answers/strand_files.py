"""Strand files: the format dispatch (`export`), ZIPs of frames, file answers."""

from __future__ import annotations

import io
import zipfile

import numpy as np
from fastapi import Response

from hairnet.formats import FORMATS

from ..admission import Ticket
from ..reconstruct.density import StrandGrid
from ..runtime import Runtime

# the OpenAPI content of a file answer: every format's media type, and ZIPs of frames
BINARY_CONTENT = {
    media_type: {"schema": {"type": "string", "format": "binary"}}
    for media_type in dict.fromkeys([*(f.media_type for f in FORMATS.values()), "application/zip"])
}


def export(
    runtime: Runtime,
    fmt: str,
    strands: np.ndarray,
    latent: np.ndarray,
    grid: StrandGrid,
    bust: bool,
) -> bytes:
    """Strands → file bytes in a binary format (every format but json), with the options
    the format names (`Format.options`; GLB and USD carry the groom attributes of
    `hairnet.formats.groom`: root (u, v) and guide flag of each strand from its grid cell,
    widths tapering to the tip)."""
    f = runtime.formats[fmt]
    return f.dumps(
        strands, **{name: OPTIONS[name](runtime, latent, grid, bust) for name in f.options}
    )


def _groom(runtime: Runtime, latent: np.ndarray, grid: StrandGrid, bust: bool):
    from hairnet.formats.groom import Groom

    return Groom.of(grid.root_uv(), grid.guides())


# a format option's name → its value for one reconstruction (hairnet/formats' table)
OPTIONS = {
    "roots": lambda runtime, latent, grid, bust: grid.roots,
    "latent": lambda runtime, latent, grid, bust: latent.astype(np.float32),
    "bust_mesh": lambda runtime, latent, grid, bust: runtime.bust_mesh() if bust else None,
    "groom": _groom,
}


def zip_frames(files: list[bytes], extension: str) -> bytes:
    """Several files of one format → one ZIP archive (frame-000.ext, …), stored."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for i, data in enumerate(files):
            z.writestr(f"frame-{i:03d}.{extension}", data)
    return buf.getvalue()


def file_response(data: bytes, media_type: str, filename: str, headers: dict[str, str]) -> Response:
    headers = {"Content-Disposition": f'attachment; filename="{filename}"', **headers}
    return Response(data, media_type=media_type, headers=headers)


async def answer_file(
    runtime: Runtime, ticket: Ticket, data: bytes, media_type: str, filename: str, headers: dict
) -> Response:
    ticket.check("serialise")
    return file_response(data, media_type, filename, headers)
