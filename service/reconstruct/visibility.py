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
    (both filled by `classify`)
    """

    px: np.ndarray
    depth: np.ndarray
    zbuf: np.ndarray
    visible: np.ndarray
    top: np.ndarray

    def classify(
        self,
        strands: np.ndarray,
        cam: np.ndarray,
        bust: Bust,
        tolerance: float,
        top_layer: float,
        lo: int = 0,
        hi: int | None = None,
    ) -> None:
        """Fill visible and top for strands lo:hi (each row reads the whole z-buffer only,
        so slices can run side by side)."""
        hi = len(strands) if hi is None else hi
        ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
        ck.visible_points(
            strands[lo:hi], self.px[lo:hi], self.depth[lo:hi], self.zbuf, cam, ell,
            tolerance, top_layer, self.visible[lo:hi], self.top[lo:hi],
        )  # fmt: skip


def drawn(strands: np.ndarray, cam: np.ndarray) -> Seen:
    """(m, p, 3) float32 strands projected through the camera matrix `cam` and
    z-buffered; visible and top are left for `Seen.classify`."""
    m, p = strands.shape[:2]
    px = np.empty((m, p, 2))
    depth = np.empty((m, p))
    ck.project_points(strands, cam, FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    ck.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
    return Seen(px, depth, zbuf, np.empty((m, p), np.bool_), np.empty((m, p), np.bool_))


def seen_in(
    strands: np.ndarray, cam: np.ndarray, bust: Bust, tolerance: float, top_layer: float
) -> Seen:
    """Project, z-buffer and classify (m, p, 3) float32 strands (`drawn`, then
    `Seen.classify`)."""
    seen = drawn(strands, cam)
    seen.classify(strands, cam, bust, tolerance, top_layer)
    return seen
