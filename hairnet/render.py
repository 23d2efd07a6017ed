"""Rasterising the bust and the hair with the SPEC camera (§4): depth buffers and labels.

All images are 256×256 (row 0 at the top); depth is metres in front of the camera and
`inf` where nothing is hit.
"""

from __future__ import annotations

import numpy as np

from .bust import Bust
from .camera import IMAGE_SIZE, View, pixel_rays, project


def body_depth(view: View, bust: Bust, size: int = IMAGE_SIZE) -> np.ndarray:
    """Depth of the bust at every pixel, by ray casting its ellipsoids exactly.

    returns : (size, size) float64, metres (inf where the ray misses)
    """
    origin, dirs, depth_per_t = pixel_rays(view, size)
    t, _ = bust.raycast(origin, dirs)
    return t * depth_per_t


def visibility(points: np.ndarray, view: View, zbuf: np.ndarray, tol: float = 0.05) -> np.ndarray:
    """SPEC §4 visibility: depth within `tol` of the nearest surface at the point's pixel.

    points : (..., 3) float, metres, world frame
    zbuf : (256, 256) float, nearest depth of hair or body (inf where empty)
    returns : (...,) bool; points outside the image are invisible
    """
    px, depth = project(points, view)
    col = np.floor(px[..., 0]).astype(np.int64)
    row = np.floor(px[..., 1]).astype(np.int64)
    inside = (col >= 0) & (col < IMAGE_SIZE) & (row >= 0) & (row < IMAGE_SIZE) & (depth > 0)
    nearest = zbuf[np.clip(row, 0, IMAGE_SIZE - 1), np.clip(col, 0, IMAGE_SIZE - 1)]
    return inside & (depth <= nearest + tol)
