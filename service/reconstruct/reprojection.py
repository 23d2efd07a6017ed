"""The strands drawn in the input's view, as training renders draw them, and how they
match the input (silhouette IoU, orientation error); debug drawings over a picture."""

from __future__ import annotations

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import IMAGE_SIZE, View, camera_matrix

from . import camera_kernels as ck
from .fit_params import FitParams
from .visibility import project, seen_in


def render_hair(
    strands: np.ndarray, view: View, bust: Bust, body: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Strands drawn as training renders draw them: z-buffered segments, only hair in
    front of the body, gaps closed by a 3×3 morphological close.

    strands : (n, p, 3) float metres; body : (256, 256) bust depth (computed if None)
    returns : hair (256, 256) bool; phi (256, 256) float32 radians of the winning
        segment (0 where no segment)
    """
    from hairnet.render import body_depth

    strands = np.ascontiguousarray(strands, np.float32)
    px, depth = project(strands, camera_matrix(view))
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    dcol = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    drow = np.zeros_like(dcol)
    ck.rasterise(px, depth, 0.7, zbuf, dcol, drow)  # as training renders sample them
    if body is None:
        body = body_depth(view, bust)
    splat = np.isfinite(zbuf) & (zbuf < body)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    hair = cv2.morphologyEx(splat.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    phi = np.where(splat, orientation.direction_angle(dcol, drow), np.float32(0))
    return hair, phi.astype(np.float32)


def reprojection(
    strands: np.ndarray, image: np.ndarray, view: View, bust: Bust, body: np.ndarray | None = None
) -> dict[str, float]:
    """How the strands drawn in the view match the input.

    iou : silhouette IoU of the rendered hair and the input's hair region;
    orientation_deg : mean undirected angle difference over pixels both cover, of the
        rendered field (smoothed into the closed silhouette as training renders are) and
        the input's (HairStep's HairSale)
    """
    hair, phi = render_hair(strands, view, bust, body)
    phi_in, label = orientation.decode(image)
    hair_in = label == orientation.LABEL_HAIR
    union = int((hair | hair_in).sum())
    both = hair & hair_in
    iou = float(both.sum() / union) if union else 1.0
    splat = phi != 0
    smooth = orientation.smooth_directions(phi, splat.astype(np.float32), 1.0)
    diff = orientation.angle_difference(smooth[both], phi_in[both])
    err = float(np.degrees(diff.mean())) if both.any() else float("nan")
    return {"iou": iou, "orientation_deg": err}


def draw_over(
    background_bgr: np.ndarray,
    strands: np.ndarray,
    view: View,
    max_strands: int = 3000,
    bust: Bust | None = None,
) -> np.ndarray:
    """The strands drawn as thin lines over a picture of the SPEC frame, as the camera sees
    them: only their SPEC §4-visible runs (hair behind the head or under the shoulders
    is not drawn over the face or the body).

    background_bgr : (N, N, 3) uint8, the 256-px frame at N/256 × resolution
    returns : (N, N, 3) uint8 BGR
    """
    bust = bust or Bust()
    n_px = background_bgr.shape[0]
    scale = n_px / IMAGE_SIZE
    out = background_bgr.copy()
    step = max(1, len(strands) // max_strands)
    drawn = np.ascontiguousarray(strands[::step], np.float32)
    m = len(drawn)
    v = seen_in(drawn, camera_matrix(view), bust, FitParams.tolerance, FitParams.tolerance)
    pts = np.round((v.px * scale - 0.5) * 16).astype(np.int32)
    colours = cv2.applyColorMap(
        np.linspace(0, 255, m).astype(np.uint8)[:, None], cv2.COLORMAP_TURBO
    )[:, 0]
    for i in range(m):
        # runs of consecutive visible points: starts where seen turns on, ends where off
        edges = np.flatnonzero(np.diff(np.r_[0, v.visible[i].astype(np.int8), 0]))
        c = tuple(int(x) for x in colours[i])
        for lo, hi in zip(edges[::2], edges[1::2], strict=True):
            if hi - lo >= 2:
                cv2.polylines(out, [pts[i, lo:hi]], False, c, 1, cv2.LINE_AA, shift=4)
    return out
