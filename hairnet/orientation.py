"""The network input of SPEC §5: a 3×256×256 orientation image, float32 in [0, 1].

    channel 0 = 0.5 + 0.5·cos φ      (0 off hair)
    channel 1 = sin φ                (0 off hair)
    channel 2 = label: 1.0 hair, 0.5 body, 0.0 background

φ ∈ [0, π) is the undirected 2D hair direction, counter-clockwise from image +x with image
y pointing *up*. The synthetic renderer and the photo preprocessing both call these
functions, so the two inputs cannot drift apart.
"""

from __future__ import annotations

import cv2
import numpy as np

LABEL_BACKGROUND = 0.0
LABEL_BODY = 0.5
LABEL_HAIR = 1.0


def label_shares(label: np.ndarray, value: float, side: int) -> np.ndarray:
    """(side, side) float32: the share of each cell's pixels whose label is `value`, on a
    side×side grid over a (256, 256) label channel (area-averaged)."""
    mask = (np.asarray(label) == value).astype(np.float32)
    return cv2.resize(mask, (side, side), interpolation=cv2.INTER_AREA)


def direction_angle(dcol: np.ndarray, drow: np.ndarray) -> np.ndarray:
    """Undirected angle φ ∈ [0, π) of image-space vectors.

    dcol, drow : (...,) float, pixels (row grows downward, as in array indexing)
    returns : (...,) float32, radians
    """
    return np.mod(np.arctan2(-np.asarray(drow), np.asarray(dcol)), np.pi).astype(np.float32)


def encode(phi: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Pack a direction field and a label map into the network input.

    phi : (H, W) float, radians (any value; taken modulo π)
    label : (H, W) float, one of 0.0, 0.5, 1.0
    returns : (3, H, W) float32 in [0, 1]
    """
    phi = np.mod(np.asarray(phi, np.float32), np.pi)
    label = np.asarray(label, np.float32)
    hair = label == LABEL_HAIR
    out = np.empty((3, *label.shape), np.float32)
    out[0] = np.where(hair, 0.5 + 0.5 * np.cos(phi), 0.0)
    out[1] = np.where(hair, np.sin(phi), 0.0)
    out[2] = label
    return out


def decode(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode`.

    image : (3, H, W) float in [0, 1]
    returns : phi (H, W) float32 radians in [0, π) (0 off hair); label (H, W) float32
    """
    cos_phi = 2.0 * image[0] - 1.0
    phi = np.mod(np.arctan2(image[1], cos_phi), np.pi).astype(np.float32)
    label = image[2].astype(np.float32)
    return np.where(label == LABEL_HAIR, phi, 0.0).astype(np.float32), label


def mirror(image: np.ndarray) -> np.ndarray:
    """The input seen in the mirror x → −x: columns reversed, φ → π − φ.

    The SPEC camera sits on the x = 0 plane and the bust is symmetric, so this is the
    input of the mirrored hairstyle in the mirrored view: φ → π − φ turns cos φ's sign
    (channel 0 becomes 1 − channel 0 on hair) and keeps sin φ.

    image : (3, H, W) float in [0, 1], or uint8 × 255 (the training shards' storage)
    returns : a new array, same shape and dtype
    """
    full = 255 if image.dtype == np.uint8 else 1.0  # LABEL_HAIR in the array's scale
    out = image[:, :, ::-1].copy()
    hair = out[2] == full
    out[0] = np.where(hair, full - out[0], out[0])
    return out


def to_bgr8(image: np.ndarray) -> np.ndarray:
    """The official HairNet tools' storage: (H, W, 3) uint8 with B = ch0, G = ch1, R = label."""
    return np.round(np.clip(image, 0, 1).transpose(1, 2, 0) * 255).astype(np.uint8)


def _label_of_red() -> np.ndarray:
    """(256,) float32: the label each stored red value snaps to (> 0.75 hair, > 0.25 body)."""
    red = np.arange(256, dtype=np.float32) / 255.0
    return np.select([red > 0.75, red > 0.25], [LABEL_HAIR, LABEL_BODY], LABEL_BACKGROUND).astype(
        np.float32
    )


_UNIT = np.arange(256, dtype=np.float32) / 255.0  # uint8 → [0, 1], by table
_LABEL_OF_RED = _label_of_red()


def from_bgr8(bgr: np.ndarray) -> np.ndarray:
    """Inverse of `to_bgr8`; the label is snapped to {0, 0.5, 1} and ch0–1 zeroed off hair.

    Table lookups on the uint8 values, not float arithmetic per pixel: it is on the
    request path.
    bgr : (H, W, 3) uint8
    returns : (3, H, W) float32
    """
    red = bgr[..., 2]
    label = _LABEL_OF_RED[red]
    hair = label == LABEL_HAIR
    img = np.empty((3, *bgr.shape[:2]), np.float32)
    np.multiply(_UNIT[bgr[..., 0]], hair, out=img[0])
    np.multiply(_UNIT[bgr[..., 1]], hair, out=img[1])
    img[2] = label
    return img


def smooth_directions(
    phi: np.ndarray, weight: np.ndarray, sigma_px: float, fill: np.ndarray | None = None
) -> np.ndarray:
    """Smooth an undirected field by blurring its doubled-angle vectors.

    Undirected angles cannot be averaged directly (0 and π are the same direction), so
    (w·cos 2φ, w·sin 2φ) is blurred and halved back. Pixels with weight 0 receive the
    weighted average of their neighbourhood, which fills gaps (diffusion into
    low-confidence pixels, or holes between rendered strands).

    phi : (H, W) float, radians
    weight : (H, W) float ≥ 0, e.g. coverage or confidence
    sigma_px : Gaussian sigma in pixels
    fill : (H, W) bool, optional; where True and no weight nearby, φ stays as given
    returns : (H, W) float32, radians in [0, π)
    """
    w = np.asarray(weight, np.float32)
    c = cv2.GaussianBlur(w * np.cos(2 * phi).astype(np.float32), (0, 0), sigma_px)
    s = cv2.GaussianBlur(w * np.sin(2 * phi).astype(np.float32), (0, 0), sigma_px)
    out = np.mod(0.5 * np.arctan2(s, c), np.pi).astype(np.float32)
    if fill is not None:
        weak = np.hypot(c, s) < 1e-6
        out = np.where(weak & fill, np.mod(phi, np.pi), out).astype(np.float32)
    return out


def angle_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest difference between undirected angles, radians in [0, π/2]."""
    d = np.mod(np.asarray(a) - np.asarray(b), np.pi)
    return np.minimum(d, np.pi - d)
