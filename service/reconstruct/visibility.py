"""Strands as the camera sees them: projected, z-buffered, and which points are visible
(SPEC §4) or on the top layer."""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE

from . import camera_kernels as ck
from .parts import in_parts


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
    parts: int = 1,
    pool: Executor | None = None,
) -> Seen:
    """Project and z-buffer (m, p, 3) float32 strands through the camera matrix `cam`;
    the per-point loops in `parts` slices on `pool` (`parts.in_parts`), the z-buffer,
    which every strand writes, in one."""
    m, p = strands.shape[:2]
    px = np.empty((m, p, 2))
    depth = np.empty((m, p))

    def project(lo: int, hi: int) -> None:
        ck.project_points(strands[lo:hi], cam, FOCAL_PX, IMAGE_SIZE / 2, px[lo:hi], depth[lo:hi])

    in_parts(m, parts, project, pool)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    ck.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
    visible, top = np.empty((m, p), np.bool_), np.empty((m, p), np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)

    def classify(lo: int, hi: int) -> None:
        ck.visible_points(
            strands[lo:hi], px[lo:hi], depth[lo:hi], zbuf, cam, ell, tolerance, top_layer,
            visible[lo:hi], top[lo:hi],
        )  # fmt: skip

    in_parts(m, parts, classify, pool)
    return Seen(px, depth, zbuf, visible, top)
