"""Step 3 of the fitting: the guides' visible parts re-traced along the input's field."""

from __future__ import annotations

import math
from concurrent.futures import Executor

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import trace_kernels as tk
from .fit_params import FitParams
from .parts import UNEVEN, in_parts
from .region import Region
from .visibility import drawn


def trace(
    guides: np.ndarray,
    region: Region,
    view: View,
    bust: Bust,
    params: FitParams,
    parts: int = 1,
    pool: Executor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2–3 on the guide strands, the per-strand loops in `parts` slices on `pool`.

    guides : (m, p, 3) float32 metres, absolute
    returns : fitted (m, p, 3) float32 (rows of untraced guides 0); traced (m,) bool
    """
    guides = np.ascontiguousarray(guides, np.float32)
    m = len(guides)
    dev = math.radians(params.max_deviation_deg)
    cam = camera_matrix(view)
    v = drawn(guides, cam, parts, pool)
    fitted = np.zeros_like(guides)
    traced = np.empty(m, np.bool_)
    if params.extend_over_strands:
        covered = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.bool_)
    else:  # what the predicted strands cover, gaps between neighbours closed
        covered = np.isfinite(v.zbuf).astype(np.uint8)
        covered = cv2.morphologyEx(covered, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)) > 0

    def run(lo: int, hi: int) -> None:  # a strand's tracing reads only its own visibility
        v.classify(guides, cam, bust, params.tolerance, params.top_layer, lo, hi)
        tk.trace_strands(
            guides[lo:hi], v.px[lo:hi], v.depth[lo:hi], v.visible[lo:hi], v.top[lo:hi],
            region.cos_phi, region.sin_phi, region.hair, cam, FOCAL_PX, IMAGE_SIZE / 2,
            params.fade, params.extend_fraction, params.extend_max, params.min_length,
            params.max_extra_steps, math.cos(dev), math.sin(dev), covered, params.shorten,
            params.screen, params.screen_passes, fitted[lo:hi], traced[lo:hi],
        )  # fmt: skip

    in_parts(m, parts, run, pool, pieces=UNEVEN * parts)
    return fitted, traced
