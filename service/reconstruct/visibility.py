"""Strands as the camera sees them: projected, z-buffered, and which points are visible
(SPEC §4) or on the top layer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE

from . import camera_kernels as ck


@dataclass
class Seen:
    """Strands as the camera sees them (step 2).

    px : (m, p, 2) float64 pixels; depth : (m, p) float64 camera depth, metres
    zbuf : (S, S) float64 nearest hair depth (inf where none)
    visible : (m, p) bool SPEC §4 visibility (`tolerance`); top : (m, p) bool top layer
    """

    px: np.ndarray
    depth: np.ndarray
    zbuf: np.ndarray
    visible: np.ndarray
    top: np.ndarray


def seen_in(
    strands: np.ndarray,
    cam: np.ndarray,
    bust: Bust,
    tolerance: float,
    top_layer: float,
) -> Seen:
    """Project and z-buffer (m, p, 3) float32 strands through the camera matrix `cam`."""
    m, p = strands.shape[:2]
    px = np.empty((m, p, 2))
    depth = np.empty((m, p))
    ck.project_points(strands, cam, FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    ck.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
    visible, top = np.empty((m, p), np.bool_), np.empty((m, p), np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    ck.visible_points(strands, px, depth, zbuf, cam, ell, tolerance, top_layer, visible, top)
    return Seen(px, depth, zbuf, visible, top)
