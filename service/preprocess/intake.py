"""Photo intake: bytes → (H, W, 3) uint8 RGB, with limits checked before decoding.

Order of checks (each failure its own `errors` class):
1. empty → `EmptyImage`; more than `max_bytes` → `ImageTooLarge`;
2. the magic bytes name the format: JPEG, PNG and WebP are decoded; GIF, BMP, TIFF,
   HEIF/AVIF, JPEG 2000, EXR, PSD, ICO are recognised and refused (`UnsupportedFormat`);
   anything else is `NotAnImage`;
3. width and height are parsed from the header by this module (PNG IHDR, JPEG SOF marker,
   WebP VP8/VP8L/VP8X chunk) — no pixel is decoded before width × height ≤ `max_pixels`
   (`TooManyPixels`), both sides ≥ `min_side` (`ImageTooSmall`) and the decode cost,
   width × height × channels × bytes per sample (bit depth, colour type and alpha from the
   same header), ≤ `max_decode_bytes` (`DecodeTooCostly`) are checked;
4. Pillow decodes, at most `max_decodes()` images at once in the process (`set_max_decodes`;
   the others wait), so that peak memory stays bounded; a cut-off stream is
   `TruncatedImage`, other decoder failures `CorruptImage`;
5. the EXIF orientation is applied; greyscale, palette, 16-bit, CMYK become RGB; an alpha
   channel is composited over white (a cut-out portrait then shows a plain background).
   16-bit samples and alpha are converted in row bands with integer arithmetic: no
   full-size float copy (a 40 MP RGBA PNG once took gigabytes and seconds that way).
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


# ---------------------------------------------------------------- format sniffing
_OTHER_FORMATS = (
    (b"GIF87a", "GIF"),
    (b"GIF89a", "GIF"),
    (b"BM", "BMP"),
    (b"II*\x00", "TIFF"),
    (b"MM\x00*", "TIFF"),
    (b"\x00\x00\x00\x0cjP  ", "JPEG 2000"),
    (b"\xff\x4f\xff\x51", "JPEG 2000"),
    (b"v/1\x01", "OpenEXR"),
    (b"8BPS", "PSD"),
    (b"\x00\x00\x01\x00", "ICO"),
    (b"qoif", "QOI"),
    (b"\xff\x0a", "JPEG XL"),
    (b"\x00\x00\x00\x0cJXL ", "JPEG XL"),
)


def sniff_format(data: bytes) -> str:
    """The container format named by the first bytes: 'JPEG', 'PNG', 'WEBP' or another name.

    raises : NotAnImage when no known image signature matches
    """
    if data[:3] == b"\xff\xd8\xff":
        return "JPEG"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "PNG"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "WEBP"
    if data[4:8] == b"ftyp":
        brand = data[8:12]
        return "AVIF" if brand in (b"avif", b"avis") else "HEIF"
    for magic, name in _OTHER_FORMATS:
        if data.startswith(magic):
            return name
    raise errors.NotAnImage("the upload is not an image (no JPEG, PNG or WebP signature)")


# ---------------------------------------------------------------- header sizes
def _truncated(fmt: str) -> errors.TruncatedImage:
    return errors.TruncatedImage(f"the {fmt} data ends before its header is complete")


def _png_size(data: bytes) -> tuple[int, int]:
    if len(data) < 33:  # signature, IHDR length, type, 13 data bytes, CRC
        raise _truncated("PNG")
    if data[12:16] != b"IHDR":
        raise errors.CorruptImage("the PNG data has no IHDR header chunk")
    w, h = struct.unpack(">II", data[16:24])
    return w, h


_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """Walk the JPEG markers up to the first start-of-frame and read its size."""
    i, n = 2, len(data)
    while True:
        while i < n and data[i] != 0xFF:  # tolerate junk between segments, as decoders do
            i += 1
        while i < n and data[i] == 0xFF:  # fill bytes
            i += 1
        if i >= n:
            raise _truncated("JPEG")
        marker = data[i]
        i += 1
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:
            continue  # markers without a length
        if marker in (0xD9, 0xDA):
            raise errors.CorruptImage("the JPEG data has no frame header before its image data")
        if i + 2 > n:
            raise _truncated("JPEG")
        (length,) = struct.unpack(">H", data[i : i + 2])
        if length < 2:
            raise errors.CorruptImage("the JPEG data has a malformed segment length")
        if marker in _SOF:
            if i + 7 > n:
                raise _truncated("JPEG")
            h, w = struct.unpack(">HH", data[i + 3 : i + 7])
            return w, h
        i += length


def _webp_size(data: bytes) -> tuple[int, int]:
    if len(data) < 30:
        raise _truncated("WebP")
    (riff_size,) = struct.unpack("<I", data[4:8])
    if len(data) < riff_size + 8:
        raise errors.TruncatedImage(
            f"the WebP data is cut off: {len(data)} bytes of the {riff_size + 8} its header gives"
        )
    chunk = data[12:16]
    if chunk == b"VP8 ":
        if data[23:26] != b"\x9d\x01\x2a":
            raise errors.CorruptImage("the WebP VP8 frame has no start code")
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if chunk == b"VP8L":
        if data[20] != 0x2F:
            raise errors.CorruptImage("the WebP VP8L stream has no signature")
        (bits,) = struct.unpack("<I", data[21:25])
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8X":
        w = int.from_bytes(data[24:27], "little") + 1
        h = int.from_bytes(data[27:30], "little") + 1
        return w, h
    raise errors.CorruptImage("the WebP data has no VP8, VP8L or VP8X chunk")


def header_size(data: bytes, fmt: str) -> tuple[int, int]:
    """(width, height) in pixels, read from the header without decoding."""
    return {"PNG": _png_size, "JPEG": _jpeg_size, "WEBP": _webp_size}[fmt](data)


_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}  # colour type → samples (palette: RGB)


def _png_samples(data: bytes) -> tuple[int, int]:
    depth, colour = data[24], data[25]
    channels = _PNG_CHANNELS.get(colour, 4)
    if colour == 3 and _png_has_chunk(data, b"tRNS"):
        channels = 4  # a palette with transparency decodes to RGBA
    return channels, 2 if depth > 8 else 1


def _png_has_chunk(data: bytes, kind: bytes) -> bool:
    """Whether a chunk of this type comes before the image data (chunk headers only)."""
    i, n = 8, len(data)
    while i + 8 <= n:
        (length,) = struct.unpack(">I", data[i : i + 4])
        name = data[i + 4 : i + 8]
        if name == kind:
            return True
        if name == b"IDAT":
            return False
        i += 12 + length
    return False


def _jpeg_samples(data: bytes) -> tuple[int, int]:
    """(components, bytes per sample) of the first start-of-frame."""
    i, n = 2, len(data)
    while i < n:
        while i < n and data[i] != 0xFF:
            i += 1
        while i < n and data[i] == 0xFF:
            i += 1
        if i >= n:
            break
        marker = data[i]
        i += 1
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:
            continue
        if i + 2 > n:
            break
        (length,) = struct.unpack(">H", data[i : i + 2])
        if marker in _SOF and i + 8 <= n:
            return max(int(data[i + 7]), 1), 2 if data[i + 2] > 8 else 1
        i += max(length, 2)
    return 3, 1


def _webp_samples(data: bytes) -> tuple[int, int]:
    chunk = data[12:16]
    if chunk == b"VP8L":
        (bits,) = struct.unpack("<I", data[21:25])
        return (4 if bits >> 28 & 1 else 3), 1
    if chunk == b"VP8X":
        return (4 if data[20] & 0x10 else 3), 1
    return 3, 1


def decode_cost(data: bytes, fmt: str, size: tuple[int, int]) -> tuple[int, int, int]:
    """(bytes, channels, bytes per sample) the decoded samples take: width × height ×
    channels × bytes per sample, from the header (no pixel decoded)."""
    channels, depth = {"PNG": _png_samples, "JPEG": _jpeg_samples, "WEBP": _webp_samples}[fmt](data)
    return size[0] * size[1] * channels * depth, channels, depth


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


BAND_PIXELS = 1 << 18  # pixels converted at once: temporaries stay a few MB


def _bands(height: int, width: int):
    step = max(1, BAND_PIXELS // max(width, 1))
    for r0 in range(0, height, step):
        yield slice(r0, min(r0 + step, height))


def _grey16_to_rgb(a: np.ndarray, hi: int) -> np.ndarray:
    """(H, W) integer samples of full scale `hi` → (H, W, 3) uint8, round(a × 255 / hi),
    in row bands with integer arithmetic (no full-size float copy)."""
    h, w = a.shape
    out = np.empty((h, w, 3), np.uint8)
    for rows in _bands(h, w):
        band = np.clip(a[rows], 0, hi).astype(np.uint32)  # × 255 < 2³² for hi ≤ 65535
        band *= 255
        band += hi // 2
        band //= hi
        out[rows] = band.astype(np.uint8)[..., None]
    return out


def _over_white(rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(H, W, 4) uint8 → RGB composited over white, round(c·a/255 + 255·(1 − a/255)), and
    the alpha (None when opaque), in row bands with integer arithmetic."""
    h, w = rgba.shape[:2]
    alpha = np.ascontiguousarray(rgba[..., 3])
    if alpha.min() == 255:
        return np.ascontiguousarray(rgba[..., :3]), None
    out = np.empty((h, w, 3), np.uint8)
    for rows in _bands(h, w):  # c·a + 255·(255 − a) + 127 ≤ 65152: uint16 holds it
        a = alpha[rows, :, None].astype(np.uint16)
        c = rgba[rows, :, :3].astype(np.uint16)
        c *= a
        a = 255 - a
        a *= 255
        c += a
        c += 127
        c //= 255
        out[rows] = c
    return out, alpha


def _to_rgb(im) -> tuple[np.ndarray, np.ndarray | None]:
    """A decoded Pillow image → (H, W, 3) uint8 RGB and the (H, W) uint8 alpha, if any."""
    mode = im.mode
    if mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
        mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        a = np.asarray(im)
        if mode == "F":
            a = np.nan_to_num(a, nan=0.0, posinf=65535.0, neginf=0.0)
        hi = 65535 if mode.startswith("I;16") or float(a.max()) > 255 else 255
        return _grey16_to_rgb(a, hi), None
    if mode == "1":
        im = im.convert("L")
        mode = "L"
    if mode == "L":
        grey = np.asarray(im, np.uint8)
        return np.repeat(grey[..., None], 3, axis=2), None
    if mode in ("LA", "La", "RGBA", "RGBa", "PA"):
        if mode != "RGBA":
            im = im.convert("RGBA")
        return _over_white(np.asarray(im, np.uint8))
    if mode != "RGB":
        im = im.convert("RGB")
    return np.asarray(im, np.uint8).copy(), None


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
        rgb, alpha = _to_rgb(im)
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
