"""Step 5 of the fitting: the answer's outline made the input region's."""

from __future__ import annotations

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import camera_kernels as ck
from . import outline_kernels as ok
from .fit_params import FitParams
from .refine import gaussian_weights


def nearest_pixel(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every pixel the nearest pixel of `mask`: its centre col, row and the distance
    to it, (S, S) float64 each (0 on the mask); all NaN / inf when the mask is empty."""
    if not mask.any():
        nan = np.full(mask.shape, np.nan)
        return nan, nan.copy(), np.full(mask.shape, np.inf)
    dist, labels = cv2.distanceTransformWithLabels(
        (~mask).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    rows, cols = np.nonzero(mask)  # labels number the zero (mask) pixels in raster order
    return cols[labels - 1] + 0.5, rows[labels - 1] + 0.5, dist.astype(np.float64)


def _push_kernel(sigma: float) -> np.ndarray:
    """The normalised Gaussian a pushed strand's moves are averaged with, (2r + 1,) float64
    (measured against a bend per point: docs/BENCHMARKS.md)."""
    r = max(1, int(np.ceil(3 * sigma)))
    return cv2.getGaussianKernel(2 * r + 1, sigma)[:, 0]


def to_outline(
    strands: np.ndarray, hair: np.ndarray, view: View, bust: Bust, params: FitParams
) -> np.ndarray:
    """Step 5: the answer's outline onto the region's (see the module).

    Pulled in: every point but the root drawn more than `pull_slack` px outside the hair
    region, on any layer (the outline is all layers'), not hidden by the bust, goes to
    `pull_margin` px inside the nearest hair pixel. Pushed out: a visible point on the
    answer's own outline that lies more than `pull_margin` + `pull_slack` (and at most
    `push_max`) px inside the region's edge goes to `pull_margin` px short of it.

    strands : (m, p, 3) float32 metres; hair : (S, S) bool
    returns : (m, p, 3) float32
    """
    m, p = strands.shape[:2]
    cam = camera_matrix(view)
    px, depth = np.empty((m, p, 2)), np.empty((m, p))
    ck.project_points(strands, cam, FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    hc, hr, out_dist = nearest_pixel(hair)
    ec, er, in_dist = nearest_pixel(~hair)
    rim = np.zeros(hair.shape, np.bool_)
    if params.push_max > 0:  # the answer's own outline: where its drawn strands end
        zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
        scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
        ck.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
        drawn = cv2.morphologyEx(
            np.isfinite(zbuf).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        rim = (drawn > 0) & (cv2.erode(drawn, np.ones((3, 3), np.uint8)) == 0)
    strand, point = np.empty(m * p, np.int64), np.empty(m * p, np.int64)
    target, pushed = np.empty((m * p, 3), np.float32), np.empty(m * p, np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    count = ok.outline_moves(
        strands, px, depth, out_dist, hc, hr, in_dist, ec, er, rim, cam, ell, FOCAL_PX,
        IMAGE_SIZE / 2, params.pull_slack, params.pull_margin, params.push_max,
        params.tolerance, strand, point, target, pushed,
    )  # fmt: skip
    if count == 0:
        return strands
    # a point moved over the head at its depth would be inside it (and push-out would
    # throw it back): it comes forward along its ray to lie on the bust instead
    moved = np.ones((1, count), np.bool_)
    ck.before_bust(target[None, :count], moved, cam, ell, params.pull_bust_margin)
    out = strands.copy()
    pull_k = gaussian_weights(params.pull_sigma, p).astype(np.float32)  # as `smooth`'s
    ok.bend_strands(
        strands, strand, point, target, pushed, count, pull_k,
        _push_kernel(params.push_sigma), out,
    )  # fmt: skip
    return out
