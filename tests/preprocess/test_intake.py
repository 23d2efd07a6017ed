"""Photo intake: formats, EXIF, colour modes, and one specific error per bad upload."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from service.preprocess import errors, image_header, intake

from .conftest import encode


def _png_header(width: int, height: int) -> bytes:
    """A PNG signature and IHDR chunk claiming width × height, no pixel data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + chunk + struct.pack(">I", zlib.crc32(chunk[4:]))


def _jpeg_header(width: int, height: int) -> bytes:
    """SOI, an APP0 segment and a baseline SOF0 claiming width × height, then EOI."""
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00"
    comps = b"".join(bytes([i, 0x11, 0]) for i in (1, 2, 3))
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, height, width, 3) + comps
    return b"\xff\xd8" + app0 + sof + b"\xff\xd9"


def _webp_vp8x_header(width: int, height: int) -> bytes:
    body = b"VP8X" + struct.pack("<I", 10) + b"\x00\x00\x00\x00"
    body += (width - 1).to_bytes(3, "little") + (height - 1).to_bytes(3, "little")
    return b"RIFF" + struct.pack("<I", 4 + len(body)) + b"WEBP" + body


@pytest.fixture
def no_decoding(monkeypatch):
    """Fail the test if any pixel decoding is attempted."""

    def refuse(*args, **kwargs):
        raise AssertionError("the image was decoded")

    monkeypatch.setattr(intake, "open_image", refuse)


# ---------------------------------------------------------------- good uploads
@pytest.mark.parametrize("fmt", ["PNG", "JPEG", "WEBP"])
def test_decodes_each_format(astronaut, fmt):
    dec = intake.decode_image(encode(astronaut, fmt))
    assert dec.rgb.shape == (512, 512, 3) and dec.rgb.dtype == np.uint8
    assert dec.format == fmt
    tol = 0 if fmt == "PNG" else 12  # lossy formats: mean abs difference
    assert np.abs(dec.rgb.astype(int) - astronaut).mean() <= tol


def test_lossless_webp_header_size(astronaut):
    data = encode(astronaut[:100, :70], "WEBP", lossless=True)
    assert image_header.header_size(data, "WEBP") == (70, 100)


@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_exif_orientation_is_applied(fmt):
    stored = np.zeros((40, 60, 3), np.uint8)
    stored[:20, :30] = (255, 0, 0)  # red top-left quadrant as stored
    exif = Image.Exif()
    exif[0x0112] = 6  # display = stored rotated 90° clockwise
    buf = io.BytesIO()
    Image.fromarray(stored).save(buf, fmt, exif=exif.tobytes())
    dec = intake.decode_image(buf.getvalue())
    assert dec.exif_orientation == 6
    assert dec.header_size == (60, 40)
    assert dec.rgb.shape == (60, 40, 3)
    expected = np.rot90(stored, k=-1)
    assert np.abs(dec.rgb.astype(int) - expected).mean() < 6


def test_greyscale_and_palette_become_rgb(astronaut):
    grey = astronaut.mean(axis=2).astype(np.uint8)
    dec = intake.decode_image(encode(grey, "PNG"))
    assert dec.rgb.shape == (512, 512, 3)
    assert (dec.rgb[..., 0] == grey).all() and (dec.rgb[..., 2] == grey).all()
    pal = Image.fromarray(astronaut).quantize(64)
    buf = io.BytesIO()
    pal.save(buf, "PNG")
    assert intake.decode_image(buf.getvalue()).rgb.shape == (512, 512, 3)


def test_sixteen_bit_png_is_scaled_to_eight_bits():
    ramp = (np.arange(64 * 64, dtype=np.uint32).reshape(64, 64) * 16).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(ramp).save(buf, "PNG")
    rgb = intake.decode_image(buf.getvalue()).rgb
    assert rgb.dtype == np.uint8
    assert abs(int(rgb[-1, -1, 0]) - round(int(ramp[-1, -1]) * 255 / 65535)) <= 1
    assert abs(int(rgb[20, 10, 0]) - round(int(ramp[20, 10]) * 255 / 65535)) <= 1


def test_alpha_is_composited_over_white(astronaut):
    rgba = np.dstack([astronaut, np.full((512, 512), 255, np.uint8)])
    rgba[:100, :100, 3] = 0  # transparent corner
    dec = intake.decode_image(encode(rgba, "PNG"))
    assert dec.had_alpha
    assert (dec.rgb[:100, :100] == 255).all()
    assert (dec.rgb[200:, 200:] == astronaut[200:, 200:]).all()


# ---------------------------------------------------------------- bad uploads
def test_empty():
    with pytest.raises(errors.EmptyImage, match=r"^the upload is empty \(0 bytes\)$") as e:
        intake.decode_image(b"")
    assert e.value.code == "empty_image" and e.value.status == 400


def test_not_an_image():
    with pytest.raises(errors.NotAnImage, match="no JPEG, PNG or WebP signature") as e:
        intake.decode_image(b"%PDF-1.7 this is a document, not a photo" * 10)
    assert e.value.code == "not_an_image" and e.value.status == 415


def test_unsupported_format(astronaut):
    with pytest.raises(errors.UnsupportedFormat, match=r"^GIF images are not supported") as e:
        intake.decode_image(encode(astronaut, "GIF"))
    assert e.value.code == "unsupported_format"
    with pytest.raises(errors.UnsupportedFormat, match="^BMP"):
        intake.decode_image(encode(astronaut, "BMP"))


@pytest.mark.parametrize("fmt", ["PNG", "JPEG", "WEBP"])
def test_truncated(astronaut, fmt):
    data = encode(astronaut, fmt)
    with pytest.raises(errors.TruncatedImage, match="cut off|ends before") as e:
        intake.decode_image(data[: len(data) // 2])
    assert e.value.code == "truncated_image"
    with pytest.raises(errors.TruncatedImage):
        intake.decode_image(data[:20])


def test_too_many_bytes(astronaut_png):
    limits = intake.IntakeLimits(max_bytes=1000)
    msg = rf"^the upload has {len(astronaut_png)} bytes, the limit is 1000$"
    with pytest.raises(errors.ImageTooLarge, match=msg) as e:
        intake.decode_image(astronaut_png, limits)
    assert e.value.status == 413


@pytest.mark.parametrize("header", [_png_header, _jpeg_header, _webp_vp8x_header])
def test_huge_header_refused_without_decoding(header, no_decoding):
    data = header(30000, 30000)
    assert len(data) < 100
    msg = r"^the image is 30000×30000 = 900000000 pixels, the limit is 40000000$"
    with pytest.raises(errors.TooManyPixels, match=msg) as e:
        intake.decode_image(data)
    assert e.value.code == "too_many_pixels" and e.value.status == 413


def test_header_parsers_match_pillow(astronaut):
    for fmt in ("PNG", "JPEG", "WEBP"):
        img = astronaut[:301, :457]
        assert image_header.header_size(encode(img, fmt), fmt) == (457, 301)
    prog = encode(astronaut[:123, :77], "JPEG", progressive=True)
    assert image_header.header_size(prog, "JPEG") == (77, 123)


def test_too_small(astronaut):
    with pytest.raises(errors.ImageTooSmall, match="both sides must be at least 32"):
        intake.decode_image(encode(astronaut[:20, :300], "PNG"))


def test_garbage_after_png_signature():
    data = b"\x89PNG\r\n\x1a\n" + b"\x00" * 100
    with pytest.raises(errors.CorruptImage, match="no IHDR"):
        intake.decode_image(data)


# ---------------------------------------------------------------- client masks
def test_mask_from_luminance_and_alpha():
    m = np.zeros((64, 48), np.uint8)
    m[10:30, 5:20] = 255
    got = intake.decode_mask(encode(m, "PNG"), (64, 48))
    assert got.dtype == bool and (got == (m > 127)).all()
    rgba = np.zeros((64, 48, 4), np.uint8)
    rgba[..., :3] = 255  # white everywhere: only the alpha says where hair is
    rgba[..., 3] = m
    assert (intake.decode_mask(encode(rgba, "PNG"), (64, 48)) == (m > 127)).all()


def test_mask_of_the_wrong_size():
    m = np.full((50, 40), 255, np.uint8)
    msg = r"^the hair mask is 40×50 pixels, the photo 48×64; they must be the same size$"
    with pytest.raises(errors.MaskSizeMismatch, match=msg) as e:
        intake.decode_mask(encode(m, "PNG"), (64, 48))
    assert e.value.code == "mask_size_mismatch" and e.value.status == 422


def test_mask_not_an_image_and_empty_mask():
    with pytest.raises(errors.InvalidMask, match="^the hair mask is unusable: the upload is not"):
        intake.decode_mask(b"not a mask at all, just some text", (64, 48))
    with pytest.raises(errors.EmptyMask, match="no hair pixel"):
        intake.decode_mask(encode(np.zeros((64, 48), np.uint8), "PNG"), (64, 48))
