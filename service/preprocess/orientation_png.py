"""An orientation image uploaded as the official HairNet tools store it (`orientation_upload`).

A 256×256 PNG, B = ch0, G = ch1, R = label (`hairnet.orientation.to_bgr8`), read into the
(3, 256, 256) float32 network input a photo also becomes (`photo_input.preprocess`).
"""

from __future__ import annotations

import numpy as np

from hairnet.camera import IMAGE_SIZE
from hairnet.orientation import LABEL_HAIR, from_bgr8

from . import errors, intake


def orientation_upload(png_bytes: bytes, limits: intake.IntakeLimits | None = None) -> np.ndarray:
    """An `input=orientation` upload → the (3, 256, 256) float32 network input.

    The PNG must be 256×256 with three colour channels stored as the official HairNet
    tools store their orientation images: blue = ch0 (0.5 + 0.5 cos φ), green = ch1
    (sin φ), red = label (hairnet.orientation.to_bgr8). An alpha channel is ignored, EXIF
    is not applied (those tools write none).

    raises : intake errors for unreadable bytes; InvalidOrientationImage for another
             format, size or channel count, or no hair pixel
    """
    limits = limits or intake.IntakeLimits(min_side=1)
    fmt, (w, h) = intake.check_bytes(png_bytes, limits)
    if fmt != "PNG":
        raise errors.InvalidOrientationImage(
            f"an orientation image must be a PNG (lossless), not {fmt}"
        )
    if (w, h) != (IMAGE_SIZE, IMAGE_SIZE):
        raise errors.InvalidOrientationImage(
            f"an orientation image must be {IMAGE_SIZE}×{IMAGE_SIZE} pixels, not {w}×{h}"
        )
    im = intake.open_image(png_bytes, fmt, (w, h))
    if im.mode not in ("RGB", "RGBA"):
        raise errors.InvalidOrientationImage(
            f"an orientation image must have 3 colour channels (8-bit RGB), not mode {im.mode}"
        )
    rgb = np.asarray(im.convert("RGB"), np.uint8)
    image = from_bgr8(np.ascontiguousarray(rgb[..., ::-1]))
    if not (image[2] == LABEL_HAIR).any():
        raise errors.InvalidOrientationImage(
            "the orientation image has no hair pixel (red channel ≥ 192 nowhere)"
        )
    return image
