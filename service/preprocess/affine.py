"""Affine maps between continuous pixel coordinates, and the warps that apply them.

All coordinates here are *continuous* pixels (x right, y down, pixel centres at
integer + 0.5, as in `hairnet.camera`); a map is a (2, 3) float64 matrix, source → target.
`to_cv_affine` converts a map to the integer-centre convention of `cv2.warpAffine`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def to_cv_affine(m: np.ndarray) -> np.ndarray:
    """A (2, 3) affine map between continuous coordinates (pixel centres at +0.5) as the
    (2, 3) float64 matrix `cv2.warpAffine` wants (pixel centres at integers)."""
    m = np.asarray(m, np.float64)
    out = m.copy()
    out[:, 2] = m[:, 2] + 0.5 * m[:, :2].sum(axis=1) - 0.5
    return out


def invert_affine(m: np.ndarray) -> np.ndarray:
    """(2, 3) → (2, 3) inverse of an affine map."""
    a = np.vstack([np.asarray(m, np.float64), [0.0, 0.0, 1.0]])
    return np.linalg.inv(a)[:2]


def apply_affine(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """pts : (..., 2) → (..., 2) float64."""
    pts = np.asarray(pts, np.float64)
    return pts @ np.asarray(m)[:, :2].T + np.asarray(m)[:, 2]


def warp(
    image: np.ndarray,
    m: np.ndarray,
    size: tuple[int, int],
    interpolation: int = cv2.INTER_LINEAR,
    border_value: float | tuple = 0,
) -> np.ndarray:
    """Resample `image` with the continuous-coordinate affine map `m` (source → target).

    A map that shrinks by more than 1.5× first cuts the source down to the part the target
    sees and area-averages it (cv2.INTER_AREA) to 1.5× the target's scale, so that large
    photos neither alias into the small model inputs nor cost a full-size blur.

    size : (width, height) of the target
    """
    m = np.asarray(m, np.float64)
    scale = math.sqrt(abs(np.linalg.det(m[:, :2])))
    if scale < 1 / 1.5 and interpolation != cv2.INTER_NEAREST:
        h, w = image.shape[:2]
        tw, th = size
        corners = apply_affine(invert_affine(m), [[0, 0], [tw, 0], [0, th], [tw, th]])
        x0, y0 = np.floor(corners.min(0)).astype(int) - 2
        x1, y1 = np.ceil(corners.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 - x0 >= 2 and y1 - y0 >= 2:  # else the target sees nothing of the image
            f = 1.5 * scale
            sw, sh = max(1, round((x1 - x0) * f)), max(1, round((y1 - y0) * f))
            image = cv2.resize(image[y0:y1, x0:x1], (sw, sh), interpolation=cv2.INTER_AREA)
            fx, fy = sw / (x1 - x0), sh / (y1 - y0)
            # target = m(p) with p = q / (fx, fy) + (x0, y0) for q in the reduced image
            m = np.hstack([m[:, :2] / [fx, fy], (m[:, :2] @ [x0, y0] + m[:, 2])[:, None]])
    return cv2.warpAffine(
        image,
        to_cv_affine(m),
        size,
        flags=interpolation,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border_value,
    )


def inside(m: np.ndarray, size: tuple[int, int], source_size: tuple[int, int]) -> np.ndarray:
    """(H, W) bool of a warp target: True where the pixel centre maps inside the source.

    m : (2, 3) continuous map source → target; size : target (width, height);
    source_size : (width, height)
    """
    inv = invert_affine(m)
    tw, th = size
    xs = np.arange(tw, dtype=np.float64) + 0.5
    ys = np.arange(th, dtype=np.float64) + 0.5
    sx = inv[0, 0] * xs[None, :] + inv[0, 1] * ys[:, None] + inv[0, 2]
    sy = inv[1, 0] * xs[None, :] + inv[1, 1] * ys[:, None] + inv[1, 2]
    return (sx >= 0) & (sx < source_size[0]) & (sy >= 0) & (sy < source_size[1])


def roi_affine(centre: np.ndarray, side: float, angle: float, out: int) -> np.ndarray:
    """(2, 3) continuous map photo → crop of `out`×`out` px: a square of `side` photo px
    centred at `centre`, rotated by `angle` (radians, image axes, y down) so that the
    direction (cos angle, sin angle) becomes the crop's +x."""
    c, s = math.cos(angle), math.sin(angle)
    k = out / side
    rot = np.array([[c, s], [-s, c]]) * k
    t = np.array([out / 2, out / 2]) - rot @ np.asarray(centre, np.float64)
    return np.hstack([rot, t[:, None]])


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(2, 3) affine a ∘ b (b first)."""
    a3 = np.vstack([a, [0.0, 0.0, 1.0]])
    b3 = np.vstack([b, [0.0, 0.0, 1.0]])
    return (a3 @ b3)[:2]
