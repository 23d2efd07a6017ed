"""A catalogue of hostile uploads and parameters, each with its specific 4xx answer.

Used by tests/service/test_api_bad_input.py (TestClient) and by the load suite against a
real uvicorn (tests/load). Every case is (name, path, request kwargs for httpx, status,
error code, a fragment of the message).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from functools import cache

import numpy as np

from tests.service.svc_helpers import orientation_image, png_bytes

Z = [0.0] * 512
BODY_LIMIT = 20 * 1024 * 1024  # the default HAIRNET_MAX_BODY_BYTES


@dataclass(frozen=True)
class Case:
    name: str
    path: str
    kwargs: dict
    status: int
    code: str
    fragment: str


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bomb(side: int = 9000) -> bytes:
    """A real greyscale PNG of side² black pixels (81 MP at 9000), about 80 kB compressed."""
    comp = zlib.compressobj(9)
    row = b"\x00" * (side + 1)
    idat = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )


def png_rgba16(side: int) -> bytes:
    """A real 16-bit RGBA PNG of side² pixels (8 bytes each), tiny when compressed."""
    comp = zlib.compressobj(9)
    row = b"\x00" * (side * 8 + 1)
    idat = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", side, side, 16, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )


def _png(array: np.ndarray) -> bytes:
    import cv2

    return cv2.imencode(".png", array)[1].tobytes()


def _jpeg(array: np.ndarray) -> bytes:
    import cv2

    return cv2.imencode(".jpg", array)[1].tobytes()


def _photo() -> bytes:
    """A 64×64 JPEG (enough for intake; no face in it)."""
    return _jpeg(np.full((64, 64, 3), 120, np.uint8))


def multipart(
    image: bytes | None, filename: str = "image.png", ctype: str = "image/png", **fields
) -> dict:
    files = {} if image is None else {"image": (filename, image, ctype)}
    data = {k: str(v) for k, v in fields.items()}
    if not files:  # force multipart even without a file (a known field: unknown ones are 422)
        files = {"debug": (None, "false")}
    return {"files": files, "data": data}


@cache
def cases() -> list[Case]:
    good = png_bytes(orientation_image(0))
    no_hair = orientation_image(0)
    no_hair[2][no_hair[2] == 1.0] = 0.5
    no_hair[:2] = 0
    small = np.zeros((128, 128, 3), np.uint8)
    grey = np.zeros((256, 256), np.uint8)
    photo = _photo()
    o = {"input": "orientation"}
    rec = "/reconstruct"
    inter = "/interpolate"
    return _issue14_cases(good) + [
        Case(
            "strands not a number",
            rec,
            multipart(good, strands="many", **o),
            422,
            "invalid_parameter",
            "strands: Input should be a valid integer",
        ),
        Case(
            "strands a fraction",
            rec,
            multipart(good, strands="1.5", **o),
            422,
            "invalid_parameter",
            "strands: Input should be a valid integer",
        ),
        Case(
            "strands negative",
            rec,
            multipart(good, strands=-5, **o),
            422,
            "invalid_parameter",
            "strands must be between 1 and 30000, got -5",
        ),
        Case(
            "strands zero",
            rec,
            multipart(good, strands=0, **o),
            422,
            "invalid_parameter",
            "strands must be between 1 and 30000, got 0",
        ),
        Case(
            "strands huge",
            rec,
            multipart(good, strands=10**12, **o),
            422,
            "invalid_parameter",
            "strands must be between 1 and 30000, got 1000000000000",
        ),
        Case(
            "unknown format",
            rec,
            multipart(good, format="obj", **o),
            422,
            "invalid_parameter",
            "format: Input should be 'json', 'npz', 'glb', 'data', ",
        ),
        Case(
            "unknown input kind",
            rec,
            multipart(good, input="sketch"),
            422,
            "invalid_parameter",
            "input: Input should be 'photo' or 'orientation'",
        ),
        Case(
            "refine not a boolean",
            rec,
            multipart(good, refine="maybe", **o),
            422,
            "invalid_parameter",
            "refine: Input should be a valid boolean",
        ),
        Case(
            "no image",
            rec,
            multipart(None, strands=10),
            422,
            "invalid_parameter",
            "image is required",
        ),
        Case(
            "image as a text field",
            rec,
            {"files": {"image": (None, "not a file")}},
            422,
            "invalid_parameter",
            "image must be an uploaded file (multipart file field)",
        ),
        Case("empty image", rec, multipart(b""), 400, "empty_image", "image is empty (0 bytes)"),
        Case(
            "text instead of an image",
            rec,
            multipart(b"hello, this is text", "a.txt", "text/plain"),
            415,
            "not_an_image",
            "the upload is not an image",
        ),
        Case(
            "path-like file name",
            rec,
            multipart(b"#!/bin/sh\nrm -rf /", "../../etc/passwd", "image/png"),
            415,
            "not_an_image",
            "the upload is not an image",
        ),
        Case(
            "truncated PNG",
            rec,
            multipart(good[:20], **o),
            400,
            "truncated_image",
            "the PNG data ends before its header is complete",
        ),
        Case(
            "truncated JPEG",
            rec,
            multipart(photo[:10], "a.jpg", "image/jpeg"),
            400,
            "truncated_image",
            "the JPEG data ends before its header is complete",
        ),
        Case(
            "corrupt PNG body",
            rec,
            multipart(good[:60] + b"\x00" * 200, **o),
            400,
            "corrupt_image",
            "the PNG data cannot be decoded",
        ),
        Case(
            "decompression bomb",
            rec,
            multipart(png_bomb()),
            413,
            "too_many_pixels",
            "the image is 9000×9000 = 81000000 pixels, the limit is 40000000",
        ),
        Case(
            "GIF",
            rec,
            multipart(b"GIF89a" + b"\x00" * 64, "a.gif", "image/gif"),
            415,
            "unsupported_format",
            "GIF images are not supported; send JPEG, PNG or WebP",
        ),
        Case(
            "tiny photo",
            rec,
            multipart(_jpeg(np.zeros((8, 8, 3), np.uint8)), "a.jpg", "image/jpeg"),
            422,
            "image_too_small",
            "both sides must be at least 32",
        ),
        Case(
            "orientation of the wrong size",
            rec,
            multipart(_png(small), **o),
            422,
            "invalid_orientation_image",
            "must be 256×256 pixels, not 128×128",
        ),
        Case(
            "orientation as JPEG",
            rec,
            multipart(_jpeg(np.zeros((256, 256, 3), np.uint8)), "o.jpg", "image/jpeg", **o),
            422,
            "invalid_orientation_image",
            "must be a PNG (lossless), not JPEG",
        ),
        Case(
            "orientation in grey",
            rec,
            multipart(_png(grey), **o),
            422,
            "invalid_orientation_image",
            "must have 3 colour channels",
        ),
        Case(
            "orientation without hair",
            rec,
            multipart(png_bytes(no_hair), **o),
            422,
            "invalid_orientation_image",
            "has no hair pixel",
        ),
        Case(
            "mask with orientation input",
            rec,
            {
                "files": {
                    "image": ("o.png", good, "image/png"),
                    "mask": ("m.png", good, "image/png"),
                },
                "data": o,
            },
            422,
            "invalid_parameter",
            "mask cannot be combined with input=orientation",
        ),
        Case(
            "mask of the wrong size",
            rec,
            {
                "files": {
                    "image": ("p.jpg", photo, "image/jpeg"),
                    "mask": ("m.png", _png(np.full((40, 40), 255, np.uint8)), "image/png"),
                }
            },
            422,
            "mask_size_mismatch",
            "the hair mask is 40×40 pixels, the photo 64×64",
        ),
        Case(
            "mask not an image",
            rec,
            {
                "files": {
                    "image": ("p.jpg", photo, "image/jpeg"),
                    "mask": ("m.png", b"garbage!", "image/png"),
                }
            },
            400,
            "invalid_mask",
            "the hair mask is unusable",
        ),
        Case(
            "JSON to /reconstruct",
            rec,
            {"json": {"strands": 10}},
            415,
            "unsupported_media_type",
            "POST /reconstruct takes multipart/form-data, got application/json",
        ),
        Case(
            "no content type",
            rec,
            {"content": b"\x00\x01"},
            415,
            "unsupported_media_type",
            "POST /reconstruct takes multipart/form-data (no Content-Type given)",
        ),
        Case(
            "broken multipart",
            rec,
            {
                "content": b'--xyz\r\nContent-Disposition: form-data; name="image"\r\n\r\n',
                "headers": {"content-type": "multipart/form-data; boundary=xyz"},
            },
            422,
            "invalid_parameter",
            "image is required",
        ),
        Case(
            "oversized body",
            rec,
            {
                "content": b"\x00" * (BODY_LIMIT + 1),
                "headers": {"content-type": "multipart/form-data; boundary=xyz"},
            },
            413,
            "too_large",
            f"the request body is larger than the {BODY_LIMIT}-byte limit",
        ),
        Case(
            "NaN in a latent code",
            inter,
            {
                "content": '{"latents": [[NaN' + ", 0" * 511 + "], " + str(Z) + "]}",
                "headers": {"content-type": "application/json"},
            },
            422,
            "invalid_parameter",
            "latents.0.0: Input should be a finite number",
        ),
        Case(
            "latent code too short",
            inter,
            {"json": {"latents": [Z, Z[:100]]}},
            422,
            "invalid_parameter",
            "latents[1] has 100 values; this model's codes have 512",
        ),
        Case(
            "latent out of range",
            inter,
            {"json": {"latents": [Z, [1e30] * 512]}},
            422,
            "invalid_parameter",
            "lies outside [-1, 1]",
        ),
        Case(
            "latents of the wrong type",
            inter,
            {"json": {"latents": "zzz"}},
            422,
            "invalid_parameter",
            "latents: Input should be a valid array",
        ),
        Case(
            "steps huge",
            inter,
            {"json": {"latents": [Z, Z], "steps": 10**6}},
            422,
            "invalid_parameter",
            "steps must be between 2 and 16, got 1000000",
        ),
        Case(
            "weights NaN",
            inter,
            {
                "content": '{"latents": [' + str(Z) + ", " + str(Z) + '], "weights": [NaN, 1]}',
                "headers": {"content-type": "application/json"},
            },
            422,
            "invalid_parameter",
            "weights.0: Input should be a finite number",
        ),
        Case(
            "interpolate as text",
            inter,
            {"content": b"hi", "headers": {"content-type": "text/plain"}},
            415,
            "unsupported_media_type",
            "POST /interpolate takes application/json or",
        ),
        Case(
            "interpolate not JSON",
            inter,
            {"content": b'{"latents": [', "headers": {"content-type": "application/json"}},
            422,
            "invalid_parameter",
            "the request body is not valid JSON",
        ),
        Case(
            "interpolate images that are not images",
            inter,
            {
                "files": [
                    ("images", ("a.png", b"nope", "image/png")),
                    ("images", ("b.png", b"nope", "image/png")),
                ],
                "data": {"input": "orientation"},
            },
            415,
            "not_an_image",
            "images[0]: the upload is not an image",
        ),
    ]


def _issue14_cases(good: bytes) -> list[Case]:
    """Issue 14: strict inputs, the decode budget, the JSON body limit."""
    import json

    o = {"input": "orientation"}
    rec, inter = "/reconstruct", "/interpolate"
    image = ("image", ("o.png", good, "image/png"))
    two = json.dumps([Z, Z])
    return [
        Case(
            "unknown form field",
            rec,
            multipart(good, strand=100, **o),
            422,
            "invalid_parameter",
            "unknown form field 'strand'; the fields are",
        ),
        Case(
            "form field twice",
            rec,
            {"files": [image, ("strands", (None, "10")), ("strands", (None, "20"))], "data": o},
            422,
            "invalid_parameter",
            "form field 'strands' given more than once",
        ),
        Case(
            "image twice",
            rec,
            {"files": [image, image], "data": o},
            422,
            "invalid_parameter",
            "form field 'image' given more than once",
        ),
        Case(
            "empty form value",
            rec,
            multipart(good, strands="", **o),
            422,
            "invalid_parameter",
            "form field 'strands' is empty",
        ),
        Case(
            "interpolate form field twice",
            inter,
            {"files": [("latents", (None, two)), ("latents", (None, two))]},
            422,
            "invalid_parameter",
            "form field 'latents' given more than once",
        ),
        Case(
            "interpolate empty form value",
            inter,
            {"files": [("latents", (None, two)), ("steps", (None, ""))]},
            422,
            "invalid_parameter",
            "form field 'steps' is empty",
        ),
        Case(
            "latents as strings",
            inter,
            {"json": {"latents": [["0.5"] * 512, Z]}},
            422,
            "invalid_parameter",
            "latents.0.0: Input should be a valid number",
        ),
        Case(
            "latents as booleans",
            inter,
            {"json": {"latents": [[True] * 512, Z]}},
            422,
            "invalid_parameter",
            "latents.0.0: Input should be a valid number",
        ),
        Case(
            "form latents as strings",
            inter,
            {"files": [("latents", (None, json.dumps([["0.5"] * 512, Z])))]},
            422,
            "invalid_parameter",
            "latents.0.0: Input should be a valid number",
        ),
        Case(
            "strands as a JSON string",
            inter,
            {"json": {"latents": [Z, Z], "strands": "100"}},
            422,
            "invalid_parameter",
            "strands: Input should be a valid integer",
        ),
        Case(
            "refine as a JSON number",
            inter,
            {"json": {"latents": [Z, Z], "refine": 1}},
            422,
            "invalid_parameter",
            "refine: Input should be a valid boolean",
        ),
        Case(
            "weights that overflow",
            inter,
            {"json": {"latents": [Z, Z], "weights": [1e308, 1e308]}},
            422,
            "invalid_parameter",
            "the sum of the weights overflows",
        ),
        Case(
            "JSON body over its limit",
            inter,
            {
                "content": b'{"latents": [[' + b"0," * 600_000 + b"0]]}",
                "headers": {"content-type": "application/json"},
            },
            413,
            "too_large",
            "the JSON body is larger than the 1048576-byte limit",
        ),
        Case(
            "16-bit RGBA over the decode budget",
            rec,
            multipart(png_rgba16(4500), "big.png", "image/png"),
            413,
            "decode_too_costly",
            "4500×4500 pixels × 4 channels × 2 bytes = 162000000 bytes, the decode budget is "
            "160000000",
        ),
    ]
