"""What an image's first bytes say, nothing decoded: its format, size and decode cost.

`sniff_format` names the container from the magic bytes; `header_size` reads (width,
height) from the PNG IHDR, the JPEG start-of-frame marker or the WebP VP8/VP8L/VP8X chunk;
`decode_cost` the bytes the decoded samples take (channels and bit depth from the same
header). `intake.check_bytes` checks the upload's limits with them.
"""

from __future__ import annotations

import struct

from . import errors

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
