"""Step 5 of the fitting: the answer's outline made the input region's."""

from __future__ import annotations

from concurrent.futures import Executor

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import camera_kernels as ck
from . import outline_kernels as ok
from .fit_params import FitParams
from .parts import UNEVEN, in_parts
from .refine import gaussian_weights
from .region import Region
from .visibility import project, zbuffer


def _push_kernel(sigma: float) -> np.ndarray:
    """The normalised Gaussian a pushed strand's moves are averaged with, (2r + 1,) float64
    (measured against a bend per point: docs/BENCHMARKS.md)."""
    r = max(1, int(np.ceil(3 * sigma)))
    return cv2.getGaussianKernel(2 * r + 1, sigma)[:, 0]


def to_outline(
    strands: np.ndarray,
    region: Region,
    view: View,
    bust: Bust,
    params: FitParams,
    parts: int = 1,
    pool: Executor | None = None,
) -> np.ndarray:
    """Step 5: the answer's outline onto the region's (see the module), the per-strand
    loops in `parts` slices on `pool`.

    Pulled in: every point but the root drawn more than `pull_slack` px outside the hair
    region, on any layer (the outline is all layers'), not hidden by the bust, goes to
    `pull_margin` px inside the nearest hair pixel. Pushed out: a visible point on the
    answer's own outline that lies more than `pull_margin` + `pull_slack` (and at most
    `push_max`) px inside the region's edge goes to `pull_margin` px short of it.

    strands : (m, p, 3) float32 metres
    returns : (m, p, 3) float32
    """
    m, p = strands.shape[:2]
    cam = camera_matrix(view)
    px, depth = project(strands, cam)
    hc, hr, out_dist = region.to_hair
    ec, er, in_dist = region.to_edge
    rim = np.zeros(region.hair.shape, np.bool_)
    if params.push_max > 0:  # the answer's own outline: where its drawn strands end
        zbuf = zbuffer(px, depth, parts, pool)
        drawn = cv2.morphologyEx(
            np.isfinite(zbuf).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        rim = (drawn > 0) & (cv2.erode(drawn, np.ones((3, 3), np.uint8)) == 0)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    pull_k = gaussian_weights(params.pull_sigma, p).astype(np.float32)  # as `smooth`'s
    push_k = _push_kernel(params.push_sigma)
    out = strands.copy()

    def run(lo: int, hi: int) -> None:
        k = (hi - lo) * p
        strand, point = np.empty(k, np.int64), np.empty(k, np.int64)
        target, pushed = np.empty((k, 3), np.float32), np.empty(k, np.bool_)
        count = ok.outline_moves(
            strands[lo:hi], px[lo:hi], depth[lo:hi], out_dist, hc, hr, in_dist, ec, er, rim,
            cam, ell, FOCAL_PX, IMAGE_SIZE / 2, params.pull_slack, params.pull_margin,
            params.push_max, params.tolerance, strand, point, target, pushed,
        )  # fmt: skip
        if count == 0:
            return
        # a point moved over the head at its depth would be inside it (and push-out would
        # throw it back): it comes forward along its ray to lie on the bust instead
        moved = np.ones((1, count), np.bool_)
        ck.before_bust(target[None, :count], moved, cam, ell, params.pull_bust_margin)
        ok.bend_strands(
            strands[lo:hi], strand, point, target, pushed, count, pull_k, push_k, out[lo:hi]
        )

    in_parts(m, parts, run, pool, pieces=UNEVEN * parts)
    return out
