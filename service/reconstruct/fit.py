"""Fitting the strands to the input: the visible strands follow the picture's hair.

Runs after the network decode and before §3.4 refinement (`refine.reconstruct` takes the
change it computes). Given the SPEC §5 input (direction field φ and hair/body label) and
the view it was seen from (steps 2–3 in `visibility` and `tracing`, step 5 in `outline`;
`reprojection` draws and scores the result):

1. **Guides.** Grids up to `direct_side` (48) cells a side fit every strand; denser grids
   fit one guide per cell of a `guide_side` (32) grid over the scalp's (u, v) (the strand
   nearest the cell's centre) and pass the change on to the others by the bilinear map
   that upsamples the features (fewer guides cost less and follow the field less:
   docs/BENCHMARKS.md).
   The guides are smoothed along their length first, as refinement will smooth them
   (the raw network steps are noisy; their summed 2D lengths would overshoot).
2. **The top layer.** The guides are projected with the SPEC camera and rasterised into
   a depth buffer (segments, nearest wins); a point is traced while it lies in the image,
   in front of the bust and no more than `top_layer` (1 cm) behind the front-most hair:
   the input's field is the top layer's flow, not that of the hair beneath it.
3. **Tracing.** From each guide's first top-layer point on the hair region, its path is
   traced again in 2D, one step per predicted segment with that segment's own 2D length.
   Each step on the top layer takes the field's direction (within `max_deviation_deg` of
   it; 0 by default), of its two directions the one agreeing with the prediction, which
   resolves the 180° ambiguity; steps under the top layer keep the prediction's. The
   field is read at the predicted points (midpoint rule), and the path is the one that
   best balances taking those steps against staying at the predicted points
   (`screen`, a weight on staying: a tridiagonal least-squares solve per strand); the
   field is then read again where the path now lies and the path solved again
   (`screen_passes`). Summing the steps instead (`screen` 0) carries every turn into all
   later points: on the test split that moved the visible points further from the true
   strands than the unfitted answer was. Each traced point is back-projected at the
   network's depth of the point it replaces, so the depth along the strand is the
   network's. Tracing stops (a) where the prediction leaves the region: the rest keeps
   the network's shape (step 5 then pulls it in), or with `shorten` the strand ends there;
   (b) where the prediction leaves the top layer: the rest keeps the network's shape,
   moved by the last point's change faded out (smoothstep) over `fade` metres; (c) where
   the prediction ends with the field still inside the region: the strand goes on along
   the field at its last depth until the region's edge, by at most `extend_fraction` of
   its length and `extend_max` metres, and only over hair no predicted strand covers (a
   layer that ends on other hair keeps its length). Shortened strands keep at least
   `min_length`. The path is resampled to 100 points at the prediction's own spacing
   (fractions of arc length), so a path that did not move keeps every point where it was.
4. **Blending.** The change (fitted − smoothed prediction, point by point) of a traced
   guide is its own; a guide cell that was not traced takes the Gaussian-weighted (σ =
   `blend_sigma` cells, `blend_radius` cells around) mean of its traced neighbours'
   changes, the weights summed to at least 1 so that the change fades out away from
   the seen hair; a strand with no traced guide near keeps the network's shape exactly.

5. **Pulled in** (before the blending, on every guide, traced or not): points drawn more
   than `pull_slack` px outside the region on any layer, not hidden by the bust, go to
   `pull_margin` px inside the nearest hair pixel at their depth; outline points more
   than `pull_margin` + `pull_slack` px inside the region's edge go out to it (`to_outline`).
   With `retrace` steps 3 and 5 run once more on the result, so that the outline's bends
   follow the field again (off by default, it costs most of the stage again; the service
   turns it on for photos: `Settings.fit_retrace`).

Roots never move; push-out (refine step 4) then keeps every point out of the bust.

What depends on the input alone (the region, its field and nearest pixels: `region`) the
service computes beside the network; the loops over guides run in pieces on a thread per
core (`parts`: the seen guides, most of the work, lie together on the scalp grid). Its
cost is in docs/BENCHMARKS.md (bench/fit.py).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.camera import IMAGE_SIZE, View
from hairnet.model_folder import POINTS
from hairnet.strands import smooth

from . import blend_kernels as bk
from .density import cell_uv, nearest_per_cell
from .fit_params import FitParams
from .outline import to_outline
from .region import Region
from .tracing import trace

MIN_GUIDES_PER_THREAD = 256  # below this a second thread costs more than it saves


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
    """The fitting's answer for n strands: strand i moves by the sum over k of
    weights[i, k] · grid[cells[i, k]] (cells −1: no term; a strand with none stays).

    cells : (n, 4) int64 flat guide cells; weights : (n, 4) float32
    grid : (G, p, 3) float32 metres, the change of each guide cell; traced : guides re-traced
    (The guide grid and each strand's weights, not a row per strand: refinement sums
    the terms as it reads each strand, and dense grids write no (n, p, 3) array for it.)
    """

    cells: np.ndarray
    weights: np.ndarray
    grid: np.ndarray
    traced: int

    @property
    def moving(self) -> np.ndarray:
        """(n,) bool: the strands that move."""
        return (self.cells >= 0).any(axis=1)

    @property
    def moved(self) -> int:
        return int(self.moving.sum())

    def offsets(self, which: np.ndarray) -> np.ndarray:
        """(m, p, 3) float32 metres: the change of the strands `which` ((m,) indices)."""
        cells, weights = self.cells[which], self.weights[which]
        terms = self.grid[np.maximum(cells, 0)] * np.where(cells >= 0, weights, 0)[..., None, None]
        return terms.sum(axis=1, dtype=np.float32)

    def as_shift(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cells, weights, grid): `refine.reconstruct`'s `shift`."""
        return self.cells, self.weights, self.grid


def plan_guides(height: int, width: int, cells: np.ndarray, params: FitParams) -> Guides:
    """The guides of the strands at `cells` of an H×W scalp grid (see the module)."""
    cells = np.asarray(cells, np.int64)
    n = len(cells)
    if max(height, width) <= params.direct_side:
        row, col = np.divmod(cells, width)
        table = np.full((height, width), -1, np.int64)
        table.flat[cells] = np.arange(n)
        return Guides(np.arange(n), table, cells.copy(), col.astype(float), row.astype(float))
    g = params.guide_side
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


def change(
    plan: Guides,
    predicted: np.ndarray,
    image: np.ndarray,
    view: View,
    bust: Bust,
    params: FitParams,
    region: Region | None = None,
    parts: int = 1,
    pool: Executor | None = None,
) -> Change:
    """The fitting of n strands, from their guides' predicted strands.

    predicted : (m, p, 3) float32 metres, absolute, the guides' strands (plan.strands)
    region : `Region.of(image)`, when it was computed ahead (beside the network)
    parts, pool : the per-guide loops cut into up to `parts` slices of at least
        `MIN_GUIDES_PER_THREAD`, run side by side on `pool` (`parts.in_parts`)
    """
    n, p = len(plan.own), predicted.shape[1]
    none = Change(
        np.full((n, 4), -1, np.int64), np.zeros((n, 4), np.float32),
        np.zeros((1, p, 3), np.float32), 0,
    )  # fmt: skip
    region = Region.of(image) if region is None else region
    if region.empty:
        return none
    parts = max(1, min(parts, len(predicted) // MIN_GUIDES_PER_THREAD))
    base = smooth(predicted, params.smooth_sigma)  # the shape refinement will keep
    fitted, traced = trace(base, region, view, bust, params, parts, pool)
    if params.pull_sigma >= 0:  # every guide, traced or not (a hidden layer shows too)
        fitted = np.where(traced[:, None, None], fitted, base)
        fitted = to_outline(fitted, region, view, bust, params, parts, pool)
        if params.retrace:  # the outline's bends follow the field again
            again, seen = trace(fitted, region, view, bust, params, parts, pool)
            fitted = np.where(seen[:, None, None], again, fitted)
            fitted = to_outline(fitted, region, view, bust, params, parts, pool)
        traced |= (fitted != base).any(axis=(1, 2))
    if not traced.any():
        return none
    delta = np.where(traced[:, None, None], fitted - base, np.float32(0))
    h, w = plan.table.shape
    grid = np.zeros((h, w, p, 3), np.float32)  # cells without a change stay 0
    has = np.empty((h, w), np.bool_)
    bk.blend_grid(
        delta, traced, plan.table, params.blend_sigma, params.blend_radius,
        params.smooth_traced, grid, has,
    )  # fmt: skip
    cells = np.empty((n, 4), np.int64)
    weights = np.empty((n, 4), np.float32)
    bk.strand_weights(plan.gx, plan.gy, plan.own, has, plan.table >= 0, cells, weights)
    return Change(cells, weights, grid.reshape(h * w, p, 3), int(traced.sum()))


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
    moving = np.flatnonzero(c.moving)
    out[moving] += c.offsets(moving)
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels: the first call takes seconds."""
    strands = np.zeros((4, POINTS, 3), np.float32)
    strands[:, :, 1] = 1.85 - np.linspace(0, 0.2, POINTS)
    strands[:, :, 2] = 0.12
    strands[:, :, 0] = np.float32([-0.02, -0.01, 0.01, 0.02])[:, None]
    image = np.zeros((3, IMAGE_SIZE, IMAGE_SIZE), np.float32)
    image[:, 40:200, 60:200] = np.float32([0.5, 1.0, 1.0])[:, None, None]  # vertical hair
    fit_strands(strands, 2, 2, np.arange(4), image, View(), Bust())
    fit_strands(strands, 64, 64, np.arange(4) * 700, image, View(), Bust())
