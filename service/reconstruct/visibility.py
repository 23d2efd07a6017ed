"""Strands as the camera sees them: projected, z-buffered, and which points are visible
(SPEC §4) or on the top layer."""

from __future__ import annotations

import threading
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


def project(strands: np.ndarray, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, p, 3) float32 strands through the camera matrix `cam`: pixels (m, p, 2) and
    camera depth (m, p), float64."""
    m, p = strands.shape[:2]
    px, depth = np.empty((m, p, 2)), np.empty((m, p))
    ck.project_points(strands, cam, FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    return px, depth


def zbuffer(
    px: np.ndarray, depth: np.ndarray, parts: int = 1, pool: Executor | None = None
) -> np.ndarray:
    """(S, S) float64 the nearest depth of the projected polylines (segments sampled every
    pixel; inf where none): `parts` slices of them drawn side by side into buffers of
    their own, merged by the minimum, which is the one buffer's bit for bit."""
    buffers: list[np.ndarray] = []
    lock = threading.Lock()

    def run(lo: int, hi: int) -> None:
        zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
        unused = np.empty((2, IMAGE_SIZE, IMAGE_SIZE), np.float32)  # the segments' vectors
        ck.rasterise(px[lo:hi], depth[lo:hi], 1.0, zbuf, unused[0], unused[1])
        with lock:
            buffers.append(zbuf)

    in_parts(len(px), parts, run, pool)
    return buffers[0] if len(buffers) == 1 else np.minimum.reduce(buffers)


def drawn(
    strands: np.ndarray, cam: np.ndarray, parts: int = 1, pool: Executor | None = None
) -> Seen:
    """(m, p, 3) float32 strands projected through the camera matrix `cam` and
    z-buffered (`zbuffer`); visible and top are left for `Seen.classify`."""
    px, depth = project(strands, cam)
    zbuf = zbuffer(px, depth, parts, pool)
    return Seen(px, depth, zbuf, np.empty(depth.shape, np.bool_), np.empty(depth.shape, np.bool_))


def seen_in(
    strands: np.ndarray, cam: np.ndarray, bust: Bust, tolerance: float, top_layer: float
) -> Seen:
    """Project, z-buffer and classify (m, p, 3) float32 strands (`drawn`, then
    `Seen.classify`)."""
    seen = drawn(strands, cam)
    seen.classify(strands, cam, bust, tolerance, top_layer)
    return seen
