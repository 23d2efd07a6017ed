"""Debug pictures of a preprocessing run, as PNG bytes.

- `mask`: the hair mask at photo resolution (white hair on black);
- `orientation`: the 256×256 network input as colour — hue = hair direction φ (red
  horizontal, through green at 60°/blue at 120° back to red, undirected), grey = body,
  black = background; drawn 2× for viewing;
- `orientation_bgr8`: the same image as the official HairNet tools store it (B = ch0,
  G = ch1, R = label), which the `input=orientation` upload accepts back;
- `overlay`: the photo with the direction colours on the hair, the outline of the bust
  rendered at the estimated view and the face landmarks used by the pose;
- `strands`: the photo's SPEC crop (grey) with a short line along the estimated direction
  every 4 px of the 256 frame on the hair — the easiest picture to judge directions by.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from hairnet.orientation import LABEL_BODY, LABEL_HAIR, decode, to_bgr8

from . import affine, face


def png(image: np.ndarray, level: int = 1) -> bytes:
    """(H, W) or (H, W, 3) uint8 BGR → PNG bytes (fast compression)."""
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, level])
    if not ok:  # pragma: no cover - encoding a uint8 array does not fail
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def orientation_colour(image: np.ndarray) -> np.ndarray:
    """(3, H, W) float32 network input → (H, W, 3) uint8 BGR picture."""
    phi, label = decode(image)
    hue = np.round(np.degrees(phi)).astype(np.uint8) % 180  # OpenCV hue spans [0, 180)
    hsv = np.dstack([hue, np.full_like(hue, 255), np.full_like(hue, 255)])
    bgr = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    out = np.zeros_like(bgr)
    out[label == LABEL_BODY] = 90
    hair = label == LABEL_HAIR
    out[hair] = bgr[hair]
    return out


def overlay(
    rgb: np.ndarray,
    hair_mask: np.ndarray,
    colour_photo: np.ndarray,
    body_photo: np.ndarray,
    landmarks_xy: np.ndarray,
    pnp_indices: tuple[int, ...],
) -> np.ndarray:
    """The photo with hair directions, bust outline and landmarks.

    rgb : (H, W, 3) uint8; hair_mask : (H, W) bool; colour_photo : (H, W, 3) uint8 BGR,
    the orientation colours mapped onto the photo; body_photo : (H, W) bool, the bust
    label mapped onto the photo; landmarks_xy : (468, 2) photo px
    returns : (H, W, 3) uint8 BGR
    """
    out = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    hair = hair_mask.astype(bool)
    out[hair] = (0.35 * out[hair] + 0.65 * colour_photo[hair]).astype(np.uint8)
    thick = max(1, round(max(rgb.shape[:2]) / 400))
    contours, _ = cv2.findContours(
        body_photo.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    cv2.drawContours(out, contours, -1, (255, 255, 0), thick, cv2.LINE_AA)
    for i in face.FACE_OVAL:
        x, y = landmarks_xy[i] - 0.5
        cv2.circle(out, (round(x), round(y)), thick, (0, 200, 255), -1, cv2.LINE_AA)
    for i in pnp_indices:
        x, y = landmarks_xy[i] - 0.5
        cv2.circle(out, (round(x), round(y)), 2 * thick, (0, 0, 255), -1, cv2.LINE_AA)
    return out


def strand_glyphs(crop_rgb: np.ndarray, image: np.ndarray, step: int = 4) -> np.ndarray:
    """Direction glyphs over the SPEC crop.

    crop_rgb : (N, N, 3) uint8, the photo in the SPEC frame at N/256 × resolution
    image : (3, 256, 256) float32 network input
    returns : (N, N, 3) uint8 BGR
    """
    n = crop_rgb.shape[0]
    k = n / image.shape[1]
    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    out = cv2.cvtColor(grey // 2 + 64, cv2.COLOR_GRAY2BGR)
    phi, label = decode(image)
    half = 0.45 * step * k
    for r in range(step // 2, image.shape[1], step):
        for c in range(step // 2, image.shape[2], step):
            if label[r, c] != LABEL_HAIR:
                continue
            x, y = (c + 0.5) * k - 0.5, (r + 0.5) * k - 0.5
            dx, dy = half * math.cos(phi[r, c]), -half * math.sin(phi[r, c])
            p0 = (round((x - dx) * 16), round((y - dy) * 16))
            p1 = (round((x + dx) * 16), round((y + dy) * 16))
            cv2.line(out, p0, p1, (60, 255, 60), 1, cv2.LINE_AA, shift=4)
    return out


def render_all(
    rgb: np.ndarray,
    hair_mask: np.ndarray,
    image: np.ndarray,
    bust: np.ndarray,
    photo_from_spec: np.ndarray,
    landmarks_xy: np.ndarray,
    pnp_indices: tuple[int, ...],
    crop_rgb: np.ndarray,
) -> dict[str, bytes]:
    """All debug PNGs of one run.

    image : (3, 256, 256) float32 network input
    bust : (256, 256) bool, where the bust was rendered (under the hair too)
    photo_from_spec : (2, 3) continuous map SPEC 256-px frame → photo px
    crop_rgb : (N, N, 3) uint8, the analysis crop
    returns : {'mask', 'orientation', 'orientation_bgr8', 'overlay', 'strands'} → PNG bytes
    """
    h, w = rgb.shape[:2]
    colour = orientation_colour(image)
    size = (w, h)
    colour_photo = affine.warp(colour, photo_from_spec, size, cv2.INTER_NEAREST)
    body = bust.astype(np.uint8)
    body_photo = affine.warp(body, photo_from_spec, size, cv2.INTER_NEAREST) > 0
    big = cv2.resize(colour, (512, 512), interpolation=cv2.INTER_NEAREST)
    return {
        "mask": png(hair_mask.astype(np.uint8) * 255),
        "orientation": png(big),
        "orientation_bgr8": png(to_bgr8(image)),
        "overlay": png(
            overlay(rgb, hair_mask, colour_photo, body_photo, landmarks_xy, pnp_indices)
        ),
        "strands": png(strand_glyphs(crop_rgb, image)),
    }
