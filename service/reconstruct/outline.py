"""Step 5 of the fitting: the answer's outline made the input region's."""

from __future__ import annotations

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix
from hairnet.strands import smooth

from . import camera_kernels as ck
from .fit_params import FitParams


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


def _move_at_depth(
    strands: np.ndarray,
    at: tuple[np.ndarray, np.ndarray],
    depth: np.ndarray,
    to_col: np.ndarray,
    to_row: np.ndarray,
    cam: np.ndarray,
    bust: Bust,
    params: FitParams,
    is_push: np.ndarray,
) -> np.ndarray:
    """The points `at` (strand, point indices, K each; camera depth (K,)) moved to pixel
    (to_col, to_row) (K,) at their own depth, forward along their ray where that would put
    them inside the bust; the strand bends to follow (`_bend_pulled`, and `_bend_pushed`
    for the points `is_push` (K,) bool). Only the strands with a moved point are touched."""
    half = IMAGE_SIZE / 2
    xc = (to_col - half) * depth / FOCAL_PX - cam[0, 3]  # trace_kernels._back_project
    yc = -(to_row - half) * depth / FOCAL_PX - cam[1, 3]
    zc = -depth - cam[2, 3]
    moved = np.ascontiguousarray((np.stack([xc, yc, zc], -1) @ cam[:3, :3])[None], np.float32)
    # a point moved over the head at its depth would be inside it (and push-out would
    # throw it back): it comes forward along its ray to lie on the bust instead
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    ck.before_bust(moved, np.ones(moved.shape[:2], np.bool_), cam, ell, params.pull_bust_margin)
    rows, local = np.unique(at[0], return_inverse=True)
    total = np.zeros((len(rows), strands.shape[1], 3), np.float32)
    for group, bend in ((~is_push, _bend_pulled), (is_push, _bend_pushed)):
        if group.any():
            k = (local[group], at[1][group])
            move = np.zeros_like(total)
            move[k] = moved[0][group] - strands[at[0][group], at[1][group]]
            hit = np.zeros(move.shape[:2], np.float32)
            hit[k] = 1.0
            total += bend(move, hit, params)
    total[:, 0] = 0.0
    out = strands.copy()
    out[rows] += total
    return out


def _bend_pulled(move: np.ndarray, hit: np.ndarray, params: FitParams) -> np.ndarray:
    """Each hit point (hit (r, p) 1.0) by its own move (r, p, 3), its neighbours by the
    moves smoothed along the strand (σ = `pull_sigma` points): every pulled point lands."""
    return np.where(hit[..., None] > 0, move, smooth(move, params.pull_sigma))


def _bend_pushed(move: np.ndarray, hit: np.ndarray, params: FitParams) -> np.ndarray:
    """The hit points' moves averaged along the strand (σ = `push_sigma` points, a
    normalised Gaussian), faded beyond the last hit as a lone point's Gaussian falls off:
    a strand that touches the outline at a few points bends out as one arc instead of a
    spike at each (measured: docs/BENCHMARKS.md)."""
    sigma = params.push_sigma
    weight = _blur(hit, sigma)
    fade = np.minimum(weight / _kernel(sigma).max(), 1.0)  # 1 at a lone hit
    mean = _blur(move, sigma) / np.maximum(weight, 1e-12)[..., None]
    return mean * fade[..., None]


def _kernel(sigma: float) -> np.ndarray:
    """The Gaussian `_blur` applies, (2r + 1, 1) float64 summing to 1."""
    r = max(1, int(np.ceil(3 * sigma)))
    return cv2.getGaussianKernel(2 * r + 1, sigma)


def _blur(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur along the rows of (n, p) or (n, p, 3) float32 (the channels at once),
    nothing beyond the ends (a normalised average must not see mirrored hits)."""
    k = _kernel(sigma)
    return cv2.sepFilter2D(a, -1, k, np.ones(1), borderType=cv2.BORDER_CONSTANT)


def _toward(px: np.ndarray, col: np.ndarray, row: np.ndarray, extra: float):
    """Pixel targets `extra` px past (col, row) on the line from the points px (..., 2)."""
    gc, gr = col - px[..., 0], row - px[..., 1]
    on = 1.0 + extra / np.maximum(np.hypot(gc, gr), 1e-9)
    return px[..., 0] + on * gc, px[..., 1] + on * gr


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
    col = np.clip(px[..., 0].astype(np.int64), 0, IMAGE_SIZE - 1)
    row = np.clip(px[..., 1].astype(np.int64), 0, IMAGE_SIZE - 1)
    hc, hr, out_dist = nearest_pixel(hair)
    pull = out_dist[row, col] > params.pull_slack
    push = np.zeros_like(pull)
    if params.push_max > 0:
        zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
        scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
        ck.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
        drawn = cv2.morphologyEx(
            np.isfinite(zbuf).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        rim = (drawn > 0) & (cv2.erode(drawn, np.ones((3, 3), np.uint8)) == 0)
        ec, er, in_dist = nearest_pixel(~hair)
        inside = in_dist[row, col]
        # pushed only when that takes it out by more than the slack (its target lies
        # `pull_margin` px short of the edge)
        reach = inside - params.pull_margin
        push = rim[row, col] & (reach > params.pull_slack) & (inside <= params.push_max)
    move = pull | push
    move[:, 0] = False
    at = np.nonzero(move)
    if not len(at[0]):
        return strands
    # of those, the ones the bust does not hide (every layer of hair counts), tested alone
    seen, top = np.empty((1, len(at[0])), np.bool_), np.empty((1, len(at[0])), np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    ck.visible_points(
        np.ascontiguousarray(strands[at][None]), np.ascontiguousarray(px[at][None]),
        np.ascontiguousarray(depth[at][None]), np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf),
        cam, ell, params.tolerance, params.tolerance, seen, top,
    )  # fmt: skip
    at = (at[0][seen[0]], at[1][seen[0]])
    if not len(at[0]):
        return strands
    c, r, pts = col[at], row[at], px[at]
    is_push = push[at]
    to_c, to_r = _toward(pts, hc[r, c], hr[r, c], params.pull_margin)
    if is_push.any():
        pc, pr = _toward(pts, ec[r, c], er[r, c], -params.pull_margin)
        to_c, to_r = np.where(is_push, pc, to_c), np.where(is_push, pr, to_r)
    return _move_at_depth(strands, at, depth[at], to_c, to_r, cam, bust, params, is_push)
