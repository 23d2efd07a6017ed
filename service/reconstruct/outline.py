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
    px: np.ndarray,
    depth: np.ndarray,
    cam: np.ndarray,
    bust: Bust,
    move: np.ndarray,
    to_col: np.ndarray,
    to_row: np.ndarray,
    params: FitParams,
) -> np.ndarray:
    """The points (projected at px (m, p, 2), camera depth (m, p)) where `move` (m, p)
    moved to pixel (to_col, to_row) at their own camera depth, forward along their ray
    where that would put them inside the bust; their neighbours along the strand follow
    by the move smoothed (σ = `pull_sigma` points)."""
    half = IMAGE_SIZE / 2
    d = depth
    c = np.where(move, to_col, px[..., 0])
    r = np.where(move, to_row, px[..., 1])
    xc = (c - half) * d / FOCAL_PX - cam[0, 3]  # trace_kernels._back_project, vectorised
    yc = -(r - half) * d / FOCAL_PX - cam[1, 3]
    zc = -d - cam[2, 3]
    moved = np.ascontiguousarray(np.stack([xc, yc, zc], -1) @ cam[:3, :3], np.float32)
    # a point moved over the head at its depth would be inside it (and push-out would
    # throw it back): it comes forward along its ray to lie on the bust instead
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    ck.before_bust(moved, move, cam, ell, params.pull_bust_margin)
    shift = np.where(move[..., None], moved - strands, 0.0).astype(np.float32)
    shift = np.where(move[..., None], shift, smooth(shift, params.pull_sigma))
    shift[:, 0] = 0.0
    return strands + shift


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
    answer's own outline that lies more than `pull_slack` (and at most `push_max`) px
    inside the region's edge goes to `pull_margin` px short of it.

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
    to_c, to_r = _toward(px, hc[row, col], hr[row, col], params.pull_margin)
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
        depth_in = in_dist[row, col]
        push = rim[row, col] & (depth_in > params.pull_slack) & (depth_in <= params.push_max)
        pc, pr = _toward(px, ec[row, col], er[row, col], -params.pull_margin)
        to_c, to_r = np.where(push, pc, to_c), np.where(push, pr, to_r)
    move = pull | push
    move[:, 0] = False
    if not move.any():
        return strands
    # of those, the ones the bust does not hide (every layer of hair counts), tested alone
    at = np.nonzero(move)
    seen, top = np.empty((1, len(at[0])), np.bool_), np.empty((1, len(at[0])), np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    ck.visible_points(
        np.ascontiguousarray(strands[at][None]), np.ascontiguousarray(px[at][None]),
        np.ascontiguousarray(depth[at][None]), np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf),
        cam, ell, params.tolerance, params.tolerance, seen, top,
    )  # fmt: skip
    move[at] = seen[0]
    if not move.any():
        return strands
    return _move_at_depth(strands, px, depth, cam, bust, move, to_c, to_r, params)
