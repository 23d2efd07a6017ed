"""Strand density (paper §3.4, SPEC §6): where n requested strands grow, and the bilinear
upsampling of the 32×32 strand features to the grid they grow on.

For n strands an H×W grid with H = W = ceil(sqrt(n / f)) is chosen, f being the valid
fraction of the scalp (about 0.92), grown by one until it has at least n valid cells
(`hairnet.scalp.roots_at` decides validity); n of its valid cells are then taken evenly
spread in row-major order, so the answer has exactly the count asked for. Features are
upsampled with the half-pixel convention of docs/ARCHITECTURE.md, so that the feature
sampled at cell (i, j) belongs to the root `roots_at` places at
((j + 0.5) / W, (i + 0.5) / H).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.model_folder import GRID
from hairnet.scalp import Scalp, cell_centres, roots_at


@dataclass(frozen=True)
class StrandGrid:
    """The cells that carry the requested strands.

    height, width : grid size H, W (rows are v, back → front; columns are u, −x → +x)
    cells : (n,) int64, row-major flat indices i·W + j of the chosen cells, ascending
    roots : (n, 3) float32, metres, SPEC frame
    """

    height: int
    width: int
    cells: np.ndarray
    roots: np.ndarray

    @property
    def count(self) -> int:
        return len(self.cells)

    def root_uv(self) -> np.ndarray:
        """Scalp (u, v) of every strand's cell centre (SPEC §2). returns : (n, 2) float32"""
        u, v = cell_uv(self.cells, self.height, self.width)
        return np.stack([u, v], 1).astype(np.float32)

    def guides(self) -> np.ndarray:
        """Which strands are guides (the groom's `groom_guide`). returns : (n,) bool

        Grids no finer than the decoder's 32×32 decode every strand from its own feature
        cell: all are guides. On finer grids the guide of a 32×32 cell is the strand
        nearest its centre (`nearest_per_cell`, as the fitting picks its guides); the rest
        are interpolated.
        """
        if max(self.height, self.width) <= GRID:
            return np.ones(self.count, bool)
        guide = np.zeros(self.count, bool)
        guide[nearest_per_cell(*cell_uv(self.cells, self.height, self.width), GRID)[0]] = True
        return guide


def cell_uv(cells: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Scalp (u, v) of the centres of `cells` (row-major flat indices) of an H×W grid.

    returns : u, v (n,) float64, the half-pixel convention of docs/ARCHITECTURE.md
    """
    row, col = np.divmod(np.asarray(cells, np.int64), width)
    return (col + 0.5) / width, (row + 0.5) / height


def nearest_per_cell(
    u: np.ndarray, v: np.ndarray, side: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per cell of a side×side grid over the scalp, the strand nearest its centre.

    u, v : (n,) float scalp coordinates of the strands
    returns : first (k,) int64 indices of the chosen strands, one per occupied cell, in
        cell order; flat (n,) int64 cell of every strand (row-major); gx, gy (n,) float64
        every strand's position in cell units (cell centres at integers)
    """
    gx, gy = u * side - 0.5, v * side - 0.5
    bx = np.clip(np.round(gx), 0, side - 1).astype(np.int64)
    by = np.clip(np.round(gy), 0, side - 1).astype(np.int64)
    dist = (gx - bx) ** 2 + (gy - by) ** 2
    flat = by * side + bx
    order = np.lexsort((dist, flat))  # per cell, nearest first
    first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    return first.astype(np.int64), flat, gx, gy


def grid_side(strands: int, valid_fraction: float) -> int:
    """First guess of H = W for `strands` valid cells."""
    return max(1, math.ceil(math.sqrt(strands / max(valid_fraction, 1e-3))))


def _even_subset(n_valid: int, n: int) -> np.ndarray:
    """(n,) int64 indices into range(n_valid), evenly spread, ascending, distinct."""
    return np.floor((np.arange(n) + 0.5) * n_valid / n).astype(np.int64)


class GridCache:
    """`StrandGrid`s for one bust and scalp, computed once per strand count (LRU).

    The cache keeps the 64 most recent counts.
    """

    def __init__(self, bust: Bust, scalp: Scalp, size: int = 64):
        self.bust, self.scalp, self.size = bust, scalp, size
        self.valid_fraction = float(scalp.mask.mean()) if scalp.mask.size else 0.9
        self._cache: OrderedDict[int, StrandGrid] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, strands: int) -> StrandGrid:
        with self._lock:
            hit = self._cache.get(strands)
            if hit is not None:
                self._cache.move_to_end(strands)
                return hit
        grid = self._build(strands)
        with self._lock:
            self._cache[strands] = grid
            while len(self._cache) > self.size:
                self._cache.popitem(last=False)
        return grid

    def _build(self, strands: int) -> StrandGrid:
        if strands < 1:
            raise ValueError("strands must be at least 1")
        side = grid_side(strands, self.valid_fraction)
        while True:
            roots, valid = self._grid(side)
            flat = np.flatnonzero(valid.ravel())
            if len(flat) >= strands:
                break
            side += 1
        pick = flat[_even_subset(len(flat), strands)]
        return StrandGrid(
            height=side,
            width=side,
            cells=pick,
            roots=roots.reshape(-1, 3)[pick].astype(np.float32),
        )

    def _grid(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        """Roots (side, side, 3) and validity (side, side) of a side × side grid."""
        if side == GRID and self.scalp.shape == (GRID, GRID):  # the shipped root table
            return self.scalp.roots, self.scalp.mask
        uu, vv = cell_centres(side, side)
        roots, _, valid = roots_at(uu, vv, self.bust)
        return roots, valid


def bilinear_matrix(n_out: int, n_in: int) -> np.ndarray:
    """Row-interpolation weights of half-pixel bilinear resizing (align_corners=False).

    returns : (n_out, n_in) float32, each row sums to 1 (two non-zeros at most)
    """
    src = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0, n_in - 1)
    i0 = np.floor(src).astype(np.int64)
    i1 = np.minimum(i0 + 1, n_in - 1)
    w = (src - i0).astype(np.float32)
    a = np.zeros((n_out, n_in), np.float32)
    rows = np.arange(n_out)
    np.add.at(a, (rows, i0), 1 - w)
    np.add.at(a, (rows, i1), w)
    return a


def upsample(features: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bilinear upsampling of strand features onto an H×W scalp grid.

    Separable: the (32, W) product on the columns as one matrix product over all rows of
    all channels, then the (H, 32) one on the rows as a batched product that writes the C
    order directly (several times faster than one einsum).

    features : (N, C, h, w) float32
    returns : (N, C, height, width) float32, C order
    """
    n, c, h, w = features.shape
    if (h, w) == (height, width):
        return features
    a_h = bilinear_matrix(height, h)
    a_w = bilinear_matrix(width, w)
    cols = (features.reshape(-1, w) @ a_w.T).reshape(n, c, h, width)  # (N, C, h, W)
    return np.matmul(a_h, cols)  # (H, h) @ (N, C, h, W) → (N, C, H, W)
