"""Training renders (SPEC §4–5): the orientation image of a hairstyle from one view, and
the visibility of its 1,024 grid strands.

Strands are sampled along their projected segments at sub-pixel spacing and z-buffered
against the exactly ray-cast bust. Holes between strands are closed and the field is
smoothed through its doubled angle (as the photo preprocessing's filter bank smooths
real hair), then Gaussian noise is added to the 2D direction (paper §3.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import kernels
from .grow import Hairstyle


@dataclass
class Render:
    """image : (3, 256, 256) float32 network input; visible : (32, 32, 100) bool."""

    image: np.ndarray
    visible: np.ndarray
    hair_depth: np.ndarray  # (256, 256) float64 metres, inf where no hair


def hair_zbuffer(strand_sets: list[np.ndarray], view: View) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffer the strands' segments, carrying each segment's 2D direction.

    strand_sets : list of (n, p, 3) float arrays, metres, drawn in turn (as if
        concatenated, without the copy)
    returns : depth (256, 256) float64 (inf where empty); phi (256, 256) float32 radians
        (0 where empty)
    """
    cam = camera_matrix(view)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    dcol = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    drow = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    for strands in strand_sets:
        kernels.splat_strands(strands, cam, FOCAL_PX, zbuf, dcol, drow)
    # one angle per pixel instead of one per segment; float32 atan2 as before
    phi = np.where(np.isfinite(zbuf), orientation.direction_angle(dcol, drow), np.float32(0))
    return zbuf, phi


def render(
    hair: Hairstyle,
    view: View,
    bust: Bust,
    rng: np.random.Generator | None = None,
    noise_deg: float | None = None,
) -> Render:
    """Render the network input of one hairstyle from one view.

    noise_deg : std of the per-pixel direction noise in degrees; None draws it from
        U(0, 12°) with `rng`; 0 renders clean directions (tests, previews)
    """
    hair_z, phi = hair_zbuffer([hair.strands, hair.grid[hair.mask]], view)
    cam = camera_matrix(view)
    # compiled twins of hairnet.render.body_depth and .visibility (tests/synth/test_kernels)
    body_z = kernels.body_depth(cam, FOCAL_PX, bust.ellipsoids, IMAGE_SIZE, IMAGE_SIZE)
    splat = np.isfinite(hair_z) & (hair_z < body_z)
    # close the gaps between rendered strands, as a photo's hair mask is solid
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    closed = cv2.morphologyEx(splat.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    closed &= ~(np.isfinite(body_z) & ~splat & (body_z < _dilate_min(hair_z)))
    phi = orientation.smooth_directions(phi, splat.astype(np.float32), 1.0)

    if noise_deg is None:
        rng = rng or np.random.default_rng()
        noise_deg = float(rng.uniform(0.0, 12.0))
    if noise_deg > 0:
        rng = rng or np.random.default_rng()
        smooth = cv2.GaussianBlur(rng.normal(0, 1, phi.shape).astype(np.float32), (0, 0), 6.0)
        smooth *= np.radians(noise_deg) / max(float(smooth.std()), 1e-6)
        pixel = rng.normal(0, np.radians(noise_deg), phi.shape).astype(np.float32)
        phi = phi + smooth + pixel

    label = np.where(
        closed,
        orientation.LABEL_HAIR,
        np.where(np.isfinite(body_z), orientation.LABEL_BODY, orientation.LABEL_BACKGROUND),
    )
    image = orientation.encode(phi, label)
    nearest = np.minimum(hair_z, body_z)
    visible = kernels.visibility(hair.grid.reshape(-1, 3), cam, FOCAL_PX, nearest, 0.05)
    visible = visible.reshape(hair.grid.shape[:-1]) & hair.mask[:, :, None]  # SPEC §4 tol
    return Render(image=image, visible=visible, hair_depth=np.where(closed, hair_z, np.inf))


def _dilate_min(z: np.ndarray) -> np.ndarray:
    """Nearest depth within one pixel (finite values only), for gap-closing decisions."""
    zz = np.where(np.isfinite(z), z, 1e6).astype(np.float32)
    return cv2.erode(zz, np.ones((3, 3), np.uint8)).astype(np.float64)
