"""Fitting the strands to the input: the visible strands follow the picture's hair.

Runs after the network decode and before §3.4 refinement (`refine.reconstruct` takes the
change it computes). Given the SPEC §5 input (direction field φ and hair/body label) and
the view it was seen from:

1. **Guides.** Grids up to 48×48 cells fit every strand; denser grids fit one guide per
   cell of a 32×32 grid over the scalp's (u, v) (the strand nearest the cell's centre)
   and pass the change on to the others by the bilinear map that upsamples the features.
   The guides are smoothed along their length first, as refinement will smooth them
   (the raw network steps are noisy; their summed 2D lengths would overshoot).
2. **The top layer.** The guides are projected with the SPEC camera and rasterised into
   a depth buffer (segments, nearest wins); a point is traced while it lies in the image,
   in front of the bust and no more than `top_layer` (1 cm) behind the front-most hair:
   the input's field is the top layer's flow, not that of the hair beneath it.
3. **Tracing.** From each guide's first top-layer point on the hair region, its path is
   traced again in 2D (midpoint rule), one step per predicted segment with that
   segment's own 2D length. Each step keeps the predicted direction where it lies within
   `max_deviation_deg` of the field and is turned to that angle from the field where it
   lies further off (the network already follows the field about as closely as the true
   strands do; a prediction across the flow is turned into it); of the field's two
   directions the one agreeing with the prediction is taken, which resolves the 180°
   ambiguity. Each traced point is back-projected at the network's depth of the point it
   replaces, so the depth along the strand is the network's, re-parametrised by arc
   length. Tracing stops (a) where the region ends: the strand is shortened there; (b)
   where the prediction leaves the top layer: the rest keeps the network's shape, moved
   by the last point's change faded out (smoothstep) over `fade` metres; (c) where the
   prediction ends with the field still inside the region: the strand goes on along the
   field at its last depth until the region's edge, by at most `extend_fraction` of its
   length and `extend_max` metres, and only over hair no predicted strand covers (a layer
   that ends on other hair keeps its length). A guide seen only off the hair region is cut
   where it comes into view. Shortened strands keep at least `min_length`. The path is
   resampled to 100 points by arc length.
4. **Blending.** The change (fitted − smoothed prediction, point by point) of a traced
   guide is its own; a guide cell that was not traced takes the Gaussian-weighted (σ =
   `blend_sigma` cells, `blend_radius` cells around) mean of its traced neighbours'
   changes, the weights summed to at least 1 so that the change fades out away from
   the seen hair; a strand with no traced guide near keeps the network's shape exactly.

5. **Pulled in** (before the blending, on every guide, traced or not): points drawn more
   than `pull_slack` px outside the region on any layer, not hidden by the bust, go to
   `pull_margin` px inside the nearest hair pixel at their depth; outline points more
   than `pull_slack` px inside the region's edge go out to it (`to_outline`).

Roots never move; push-out (refine step 4) then keeps every point out of the bust.
Its cost is in docs/BENCHMARKS.md (bench/fit.py).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix
from hairnet.strands import smooth

from . import fit_kernels as k
from .density import cell_uv, nearest_per_cell

GUIDE_SIDE = 32  # guide cells per side on dense grids (the network's own resolution)


@dataclass(frozen=True)
class FitParams:
    """Lengths in metres; blend_* in guide cells; direct_side: grids up to this side fit
    every strand."""

    tolerance: float = 0.05  # SPEC §4 visibility: what is shortened, extended, faded
    top_layer: float = 0.01  # behind the front-most hair: what follows the field
    fade: float = 0.03
    extend_fraction: float = 0.5
    extend_max: float = 0.10
    min_length: float = 0.01
    max_extra_steps: int = 200
    max_deviation_deg: float = 25.0
    smooth_sigma: float = 1.5  # points, as refinement smooths (raw steps are noisy)
    pull_sigma: float = 5.0  # points; < 0: no step 5 (outline)
    pull_margin: float = 1.5  # pixels
    pull_slack: float = 2.0  # pixels
    push_max: float = 10.0  # pixels; 0: the outline is not pushed out
    pull_bust_margin: float = 0.005
    extend_over_strands: bool = False  # True: extensions run on over covered hair too
    smooth_traced: bool = False
    blend_sigma: float = 1.0
    blend_radius: int = 2
    direct_side: int = 48


@dataclass(frozen=True)
class Guides:
    """Which strands are fitted and how their change reaches the rest.

    strands : (m,) int64 indices of the guide strands among the n
    table : (Hg, Wg) int64 guide of each guide cell, −1 where none
    own : (n,) int64 flat guide cell of each guide strand, −1 for the others
    gx, gy : (n,) float64 every strand's guide-grid coordinates
    """

    strands: np.ndarray
    table: np.ndarray
    own: np.ndarray
    gx: np.ndarray
    gy: np.ndarray


@dataclass
class Change:
    """The fitting's answer for n strands: strand i moves by rows[index[i]] (index −1: not
    at all). rows : (k, p, 3) float32 metres; traced : guides re-traced."""

    index: np.ndarray
    rows: np.ndarray
    traced: int

    @property
    def moved(self) -> int:
        return int((self.index >= 0).sum())


def plan_guides(height: int, width: int, cells: np.ndarray, params: FitParams) -> Guides:
    """The guides of the strands at `cells` of an H×W scalp grid (see the module)."""
    cells = np.asarray(cells, np.int64)
    n = len(cells)
    if max(height, width) <= params.direct_side:
        row, col = np.divmod(cells, width)
        table = np.full((height, width), -1, np.int64)
        table.flat[cells] = np.arange(n)
        return Guides(np.arange(n), table, cells.copy(), col.astype(float), row.astype(float))
    g = GUIDE_SIDE
    first, flat, gx, gy = nearest_per_cell(*cell_uv(cells, height, width), g)
    table = np.full((g, g), -1, np.int64)
    table.flat[flat[first]] = np.arange(len(first))
    own = np.full(n, -1, np.int64)
    own[first] = flat[first]
    return Guides(first, table, own, gx, gy)


class GuideCache:
    """`plan_guides` once per grid (the grids themselves are cached by `GridCache`)."""

    def __init__(self, size: int = 16):
        self.size = size
        self._cache: OrderedDict[tuple, Guides] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, height: int, width: int, cells: np.ndarray, params: FitParams) -> Guides:
        key = (height, width, len(cells), int(cells[0]) if len(cells) else -1, params)
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
                return hit
        guides = plan_guides(height, width, cells, params)
        with self._lock:
            self._cache[key] = guides
            while len(self._cache) > self.size:
                self._cache.popitem(last=False)
        return guides


guide_cache = GuideCache()


def hair_field(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(3, 256, 256) SPEC §5 input → cos φ, sin φ (256, 256) float32 (straight from the
    channels, no angle needed), hair (256, 256) bool."""
    image = np.asarray(image, np.float32)
    cos_phi = np.ascontiguousarray(2.0 * image[0] - 1.0)
    return cos_phi, np.ascontiguousarray(image[1]), image[2] == orientation.LABEL_HAIR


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
    hair_hides: bool = True,
) -> Seen:
    """Project and z-buffer (m, p, 3) float32 strands through the camera matrix `cam`;
    hair_hides False: only the bust hides (zbuf stays inf)."""
    m, p = strands.shape[:2]
    px = np.empty((m, p, 2))
    depth = np.empty((m, p))
    k.project_points(strands, cam, FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    if hair_hides:
        scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
        k.rasterise(px, depth, 1.0, zbuf, scratch, scratch.copy())
    visible, top = np.empty((m, p), np.bool_), np.empty((m, p), np.bool_)
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    k.visible_points(strands, px, depth, zbuf, cam, ell, tolerance, top_layer, visible, top)
    return Seen(px, depth, zbuf, visible, top)


def trace(
    guides: np.ndarray, image: np.ndarray, view: View, bust: Bust, params: FitParams
) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2–3 on the guide strands.

    guides : (m, p, 3) float32 metres, absolute
    returns : fitted (m, p, 3) float32 (rows of untraced guides 0); traced (m,) bool
    """
    guides = np.ascontiguousarray(guides, np.float32)
    m, p = guides.shape[:2]
    dev = math.radians(params.max_deviation_deg)
    cos_phi, sin_phi, hair = hair_field(image)
    cam = camera_matrix(view)
    v = seen_in(guides, cam, bust, params.tolerance, params.top_layer)
    fitted = np.zeros_like(guides)
    traced = np.empty(m, np.bool_)
    if params.extend_over_strands:
        covered = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.bool_)
    else:  # what the predicted strands cover, gaps between neighbours closed
        drawn = np.isfinite(v.zbuf).astype(np.uint8)
        covered = cv2.morphologyEx(drawn, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)) > 0
    k.trace_strands(
        guides, v.px, v.depth, v.visible, v.top, cos_phi, sin_phi, hair, cam,
        FOCAL_PX, IMAGE_SIZE / 2, params.fade, params.extend_fraction, params.extend_max,
        params.min_length, params.max_extra_steps, math.cos(dev), math.sin(dev), covered,
        fitted, traced,
    )  # fmt: skip
    return fitted, traced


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
    v: Seen,
    cam: np.ndarray,
    bust: Bust,
    move: np.ndarray,
    to_col: np.ndarray,
    to_row: np.ndarray,
    params: FitParams,
) -> np.ndarray:
    """The points where `move` (m, p) moved to pixel (to_col, to_row) at their own camera
    depth, forward along their ray where that would put them inside the bust; their
    neighbours along the strand follow by the move smoothed (σ = `pull_sigma` points)."""
    half = IMAGE_SIZE / 2
    d = v.depth
    c = np.where(move, to_col, v.px[..., 0])
    r = np.where(move, to_row, v.px[..., 1])
    xc = (c - half) * d / FOCAL_PX - cam[0, 3]  # fit_kernels._back_project, vectorised
    yc = -(r - half) * d / FOCAL_PX - cam[1, 3]
    zc = -d - cam[2, 3]
    moved = np.ascontiguousarray(np.stack([xc, yc, zc], -1) @ cam[:3, :3], np.float32)
    # a point moved over the head at its depth would be inside it (and push-out would
    # throw it back): it comes forward along its ray to lie on the bust instead
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    k.before_bust(moved, move, cam, ell, params.pull_bust_margin)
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
    cam = camera_matrix(view)
    v = seen_in(strands, cam, bust, params.tolerance, params.tolerance, hair_hides=False)
    col = np.clip(v.px[..., 0].astype(np.int64), 0, IMAGE_SIZE - 1)
    row = np.clip(v.px[..., 1].astype(np.int64), 0, IMAGE_SIZE - 1)
    hc, hr, out_dist = nearest_pixel(hair)
    pull = v.visible & (out_dist[row, col] > params.pull_slack)
    to_c, to_r = _toward(v.px, hc[row, col], hr[row, col], params.pull_margin)
    push = np.zeros_like(pull)
    if params.push_max > 0:
        zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)  # v's stays empty: bust-only
        scratch = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
        k.rasterise(v.px, v.depth, 1.0, zbuf, scratch, scratch.copy())
        drawn = cv2.morphologyEx(
            np.isfinite(zbuf).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        rim = (drawn > 0) & (cv2.erode(drawn, np.ones((3, 3), np.uint8)) == 0)
        ec, er, in_dist = nearest_pixel(~hair)
        depth_in = in_dist[row, col]
        push = v.visible & rim[row, col] & (depth_in > params.pull_slack)
        push &= depth_in <= params.push_max
        pc, pr = _toward(v.px, ec[row, col], er[row, col], -params.pull_margin)
        to_c, to_r = np.where(push, pc, to_c), np.where(push, pr, to_r)
    move = pull | push
    move[:, 0] = False
    if not move.any():
        return strands
    return _move_at_depth(strands, v, cam, bust, move, to_c, to_r, params)


def change(
    plan: Guides,
    predicted: np.ndarray,
    image: np.ndarray,
    view: View,
    bust: Bust,
    params: FitParams,
) -> Change:
    """The fitting of n strands, from their guides' predicted strands.

    predicted : (m, p, 3) float32 metres, absolute, the guides' strands (plan.strands)
    """
    n, p = len(plan.own), predicted.shape[1]
    none = Change(np.full(n, -1, np.int64), np.zeros((0, p, 3), np.float32), 0)
    if not (image[2] == orientation.LABEL_HAIR).any():
        return none
    base = smooth(predicted, params.smooth_sigma)  # the shape refinement will keep
    fitted, traced = trace(base, image, view, bust, params)
    if params.pull_sigma >= 0:  # every guide, traced or not (a hidden layer shows too)
        fitted = np.where(traced[:, None, None], fitted, base)
        fitted = to_outline(fitted, image[2] == orientation.LABEL_HAIR, view, bust, params)
        traced |= (fitted != base).any(axis=(1, 2))
    if not traced.any():
        return none
    delta = np.where(traced[:, None, None], fitted - base, np.float32(0))
    h, w = plan.table.shape
    grid = np.empty((h, w, p, 3), np.float32)
    has = np.empty((h, w), np.bool_)
    k.blend_grid(
        delta, traced, plan.table, params.blend_sigma, params.blend_radius,
        params.smooth_traced, grid, has,
    )  # fmt: skip
    index = np.empty(n, np.int64)
    rows = np.empty((n, p, 3), np.float32)
    used = k.sample_grid(plan.gx, plan.gy, plan.own, grid, has, plan.table >= 0, index, rows)
    return Change(index, rows[:used], int(traced.sum()))


def fit_strands(
    strands: np.ndarray,
    height: int,
    width: int,
    cells: np.ndarray,
    image: np.ndarray,
    view: View,
    bust: Bust,
    params: FitParams | None = None,
) -> np.ndarray:
    """Fit absolute strands to the input (the whole stage on (n, p, 3) arrays).

    strands : (n, p, 3) float32 metres, root first, grown at `cells` (row-major flat
        indices) of an H×W scalp grid; image : (3, 256, 256) SPEC §5 input
    returns : (n, p, 3) float32; strands with no change are bitwise the input's
    """
    params = params or FitParams()
    strands = np.ascontiguousarray(strands, np.float32)
    plan = guide_cache(height, width, np.asarray(cells, np.int64), params)
    c = change(plan, strands[plan.strands], image, view, bust, params)
    out = strands.copy()
    moved = c.index >= 0
    out[moved] += c.rows[c.index[moved]]
    return out


# ------------------------------------------------------------------------------ renders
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
    n, p = strands.shape[:2]
    px = np.empty((n, p, 2))
    depth = np.empty((n, p))
    k.project_points(strands, camera_matrix(view), FOCAL_PX, IMAGE_SIZE / 2, px, depth)
    zbuf = np.full((IMAGE_SIZE, IMAGE_SIZE), np.inf)
    dcol = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
    drow = np.zeros_like(dcol)
    k.rasterise(px, depth, 0.7, zbuf, dcol, drow)  # as training renders sample them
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


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels: the first call takes seconds."""
    strands = np.zeros((4, 100, 3), np.float32)
    strands[:, :, 1] = 1.85 - np.linspace(0, 0.2, 100)
    strands[:, :, 2] = 0.12
    strands[:, :, 0] = np.float32([-0.02, -0.01, 0.01, 0.02])[:, None]
    image = np.zeros((3, IMAGE_SIZE, IMAGE_SIZE), np.float32)
    image[:, 40:200, 60:200] = np.float32([0.5, 1.0, 1.0])[:, None, None]  # vertical hair
    fit_strands(strands, 2, 2, np.arange(4), image, View(), Bust())
    fit_strands(strands, 64, 64, np.arange(4) * 700, image, View(), Bust())
