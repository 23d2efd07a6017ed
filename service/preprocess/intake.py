"""Photo intake: bytes → (H, W, 3) uint8 RGB, with limits checked before decoding.

Order of checks (each failure its own `errors` class):
1. empty → `EmptyImage`; more than `max_bytes` → `ImageTooLarge`;
2. the magic bytes name the format: JPEG, PNG and WebP are decoded; GIF, BMP, TIFF,
   HEIF/AVIF, JPEG 2000, EXR, PSD, ICO are recognised and refused (`UnsupportedFormat`);
   anything else is `NotAnImage`;
3. width and height are parsed from the header (`image_header`: PNG IHDR, JPEG SOF
   marker, WebP VP8/VP8L/VP8X chunk) — no pixel is decoded before width × height ≤
   `max_pixels` (`TooManyPixels`), both sides ≥ `min_side` (`ImageTooSmall`) and the
   decode cost, width × height × channels × bytes per sample (bit depth, colour type and
   alpha from the same header), ≤ `max_decode_bytes` (`DecodeTooCostly`) are checked;
4. Pillow decodes, at most `max_decodes()` images at once in the process (`set_max_decodes`;
   the others wait), so that peak memory stays bounded; a cut-off stream is
   `TruncatedImage`, other decoder failures `CorruptImage`;
5. the EXIF orientation is applied; greyscale, palette, 16-bit, CMYK become RGB; an alpha
   channel is composited over white (`colour_modes`: in row bands, integer arithmetic).
"""

from __future__ import annotations

import io
import struct
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from . import errors
from .colour_modes import to_rgb
from .image_header import decode_cost, header_size, sniff_format

SUPPORTED = ("JPEG", "PNG", "WEBP")


@dataclass(frozen=True)
class IntakeLimits:
    """max_bytes : bytes; max_pixels : width × height; min_side : pixels;
    max_decode_bytes : width × height × channels × bytes per sample, from the header."""

    max_bytes: int = 20 * 1024 * 1024
    max_pixels: int = 40_000_000
    min_side: int = 32
    max_decode_bytes: int = 160_000_000


@dataclass(frozen=True)
class DecodedImage:
    """rgb : (H, W, 3) uint8, EXIF orientation applied; format : 'JPEG' | 'PNG' | 'WEBP';
    header_size : (width, height) as stored, before the EXIF rotation; exif_orientation : 1–8;
    had_alpha : True when an alpha channel was composited away;
    full_size : (width, height) of the photo as displayed (after EXIF) at full resolution;
    rgb may be smaller than that when decoding was reduced (`max_work_pixels`);
    scale : rgb px per full-resolution px (1.0 unless reduced)."""

    rgb: np.ndarray
    format: str
    header_size: tuple[int, int]
    exif_orientation: int
    had_alpha: bool
    alpha: np.ndarray | None = None  # (H, W) uint8 when had_alpha
    full_size: tuple[int, int] = (0, 0)
    scale: float = 1.0


# ---------------------------------------------------------------- concurrent decodes
_decodes = threading.BoundedSemaphore(2)
_decodes_n = 2


def set_max_decodes(n: int) -> None:
    """At most `n` images decode at once in this process (the service sets
    `HAIRNET_MAX_DECODES`); the others wait their turn."""
    global _decodes, _decodes_n
    if n < 1:
        raise ValueError("max_decodes must be at least 1")
    if n != _decodes_n:
        _decodes, _decodes_n = threading.BoundedSemaphore(n), n


def max_decodes() -> int:
    return _decodes_n


@contextmanager
def decode_slot():
    """Hold one of the `max_decodes()` decode slots."""
    slots = _decodes
    with slots:
        yield


# ---------------------------------------------------------------- decoding
def check_bytes(data: bytes, limits: IntakeLimits) -> tuple[str, tuple[int, int]]:
    """Steps 1–3 of the module docstring: format and (width, height), nothing decoded."""
    if not data:
        raise errors.EmptyImage("the upload is empty (0 bytes)")
    if len(data) > limits.max_bytes:
        raise errors.ImageTooLarge(
            f"the upload has {len(data)} bytes, the limit is {limits.max_bytes}"
        )
    fmt = sniff_format(data)
    if fmt not in SUPPORTED:
        raise errors.UnsupportedFormat(f"{fmt} images are not supported; send JPEG, PNG or WebP")
    w, h = header_size(data, fmt)
    if w * h > limits.max_pixels:
        raise errors.TooManyPixels(
            f"the image is {w}×{h} = {w * h} pixels, the limit is {limits.max_pixels}"
        )
    if min(w, h) < limits.min_side:
        raise errors.ImageTooSmall(
            f"the image is {w}×{h} pixels, both sides must be at least {limits.min_side}"
        )
    cost, channels, depth = decode_cost(data, fmt, (w, h))
    if cost > limits.max_decode_bytes:
        raise errors.DecodeTooCostly(
            f"decoding the image takes {w}×{h} pixels × {channels} channels × {depth} "
            f"byte{'s' if depth > 1 else ''} = {cost} bytes, the decode budget is "
            f"{limits.max_decode_bytes}"
        )
    return fmt, (w, h)


def open_image(
    data: bytes, fmt: str, size: tuple[int, int], reduce_to: tuple[int, int] | None = None
):
    """Decode checked bytes with Pillow (all pixels loaded).

    reduce_to : (width, height); a JPEG is then decoded at the smallest of 1/1, 1/2, 1/4,
        1/8 scale that is still at least this large (DCT scaling: a 12-MP photo decodes
        several times faster); other formats ignore it
    returns : PIL.Image.Image
    raises : TruncatedImage, CorruptImage, TooManyPixels (Pillow's own bomb limit)
    """
    from PIL import Image

    with warnings.catch_warnings():
        # our own pixel limit was checked from the header; Pillow's warning adds nothing
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            im = Image.open(io.BytesIO(data), formats=[fmt])
            if im.size != size:
                raise errors.CorruptImage(
                    f"the {fmt} header says {size[0]}×{size[1]}, "
                    f"the decoder {im.size[0]}×{im.size[1]}"
                )
            if reduce_to is not None and fmt == "JPEG":
                im.draft("RGB", reduce_to)
            im.load()
        except Image.DecompressionBombError as exc:  # only when max_pixels is set very high
            raise errors.TooManyPixels(f"the image has too many pixels ({exc})") from exc
        except (OSError, SyntaxError, ValueError, struct.error, EOFError) as exc:
            text = str(exc).lower()
            if "truncated" in text or isinstance(exc, EOFError) or "end of" in text:
                raise errors.TruncatedImage(
                    f"the {fmt} data is cut off before the end of the image"
                ) from exc
            raise errors.CorruptImage(f"the {fmt} data cannot be decoded") from exc
    return im


def decode_image(
    data: bytes, limits: IntakeLimits | None = None, max_work_pixels: int | None = None
) -> DecodedImage:
    """Decode an uploaded photo.

    data : the uploaded bytes
    max_work_pixels : when the photo has more pixels, a JPEG is decoded at a reduced DCT
        scale (≥ this many pixels) — see `DecodedImage.scale`; None decodes in full
    returns : DecodedImage with rgb (H, W, 3) uint8, EXIF orientation applied
    raises : an `errors.InvalidImage` subclass (see the module docstring)
    """
    from PIL import ImageOps

    limits = limits or IntakeLimits()
    fmt, size = check_bytes(data, limits)
    reduce_to = None
    if max_work_pixels and size[0] * size[1] > max_work_pixels:
        r = (max_work_pixels / (size[0] * size[1])) ** 0.5
        reduce_to = (max(1, int(size[0] * r)), max(1, int(size[1] * r)))
    with decode_slot():
        im = open_image(data, fmt, size, reduce_to)
        orientation = int(im.getexif().get(0x0112, 1) or 1)
        if reduce_to is not None and fmt != "JPEG":
            # no DCT scaling outside JPEG: reduce the decoded image (box filter) before any
            # conversion, so the copies below are of the working size
            factor = int((size[0] * size[1] / (reduce_to[0] * reduce_to[1])) ** 0.5)
            if factor >= 2 and im.mode in ("L", "LA", "RGB", "RGBA", "P"):
                if im.mode == "P":
                    im = im.convert("RGBA" if "transparency" in im.info else "RGB")
                im = im.reduce(factor)
        scale = im.size[0] / size[0]
        if orientation != 1:
            im = ImageOps.exif_transpose(im)
        rgb, alpha = to_rgb(im)
        del im
    swap = orientation in (5, 6, 7, 8)
    full = (size[1], size[0]) if swap else size
    return DecodedImage(rgb, fmt, size, orientation, alpha is not None, alpha, full, scale)


def decode_mask(
    data: bytes, shape: tuple[int, int], limits: IntakeLimits | None = None
) -> np.ndarray:
    """Decode a client-uploaded hair mask that must match the photo's size.

    The mask is read after its own EXIF orientation, like the photo. With a (non-opaque)
    alpha channel the alpha is the mask, else the luminance; values > 127 are hair.

    data : PNG/JPEG/WebP bytes
    shape : (H, W) of the decoded photo
    returns : (H, W) bool
    raises : InvalidMask (not decodable), MaskSizeMismatch, EmptyMask (no hair pixel)
    """
    try:
        dec = decode_image(data, limits)
    except errors.InvalidImage as exc:
        raise errors.InvalidMask(f"the hair mask is unusable: {exc.message}") from exc
    h, w = dec.rgb.shape[:2]
    if (h, w) != tuple(shape):
        raise errors.MaskSizeMismatch(
            f"the hair mask is {w}×{h} pixels, the photo {shape[1]}×{shape[0]}; "
            "they must be the same size"
        )
    if dec.alpha is not None:
        values = dec.alpha
    else:
        values = dec.rgb.max(axis=2)  # any bright channel: a red-on-black mask counts too
    mask = values > 127
    if not mask.any():
        raise errors.EmptyMask("the hair mask has no hair pixel (all values ≤ 127)")
    return mask
