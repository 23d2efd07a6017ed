"""The compiled blending of the guides' changes into a grid, and the grid cells each
strand samples (numba; `service.reconstruct.fit`, step 4)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True, nogil=True)
def blend_grid(delta, traced, table, sigma, radius, smooth, grid, has):
    """The change of every guide cell: its own where it was traced, else the Gaussian-
    weighted mean of its traced neighbours' (weights summed to at least 1, so a cell with
    few or far traced neighbours moves less).

    delta : (m, p, 3) float32 metres, fitted − predicted of the guides; traced : (m,) bool
    table : (H, W) int64, the guide of each cell or −1; sigma, radius : cells
    smooth : a traced cell too takes the mean of its traced neighbourhood (itself in it)
    writes grid : (H, W, p, 3) float32; has : (H, W) bool (False: no change there)
    """
    h, w = table.shape
    p = delta.shape[1]
    weights = np.empty((2 * radius + 1, 2 * radius + 1))
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            weights[dy + radius, dx + radius] = math.exp(-0.5 * (dx * dx + dy * dy) / sigma**2)
    for y in range(h):
        for x in range(w):
            g = table[y, x]
            has[y, x] = False
            if g >= 0 and traced[g] and not smooth:
                has[y, x] = True
                for j in range(p):
                    for d in range(3):
                        grid[y, x, j, d] = delta[g, j, d]
                continue
            total = 0.0
            for yy in range(max(y - radius, 0), min(y + radius + 1, h)):
                for xx in range(max(x - radius, 0), min(x + radius + 1, w)):
                    n = table[yy, xx]
                    if n >= 0 and traced[n]:
                        total += weights[yy - y + radius, xx - x + radius]
            if total <= 0.0:
                continue
            has[y, x] = True
            norm = 1.0 / max(total, 1.0)
            for j in range(p):
                for d in range(3):
                    grid[y, x, j, d] = 0.0
            for yy in range(max(y - radius, 0), min(y + radius + 1, h)):
                for xx in range(max(x - radius, 0), min(x + radius + 1, w)):
                    n = table[yy, xx]
                    if n >= 0 and traced[n]:
                        wt = weights[yy - y + radius, xx - x + radius] * norm
                        for j in range(p):
                            for d in range(3):
                                grid[y, x, j, d] += wt * delta[n, j, d]


@njit(cache=True, fastmath=True, nogil=True)
def strand_weights(gx, gy, own, has, present, cells, weights):
    """Which guide cells every strand's change comes from: its own cell when it is a
    guide, else bilinear over the guide cells around it (weights of cells without a guide
    dropped and the rest renormalised; cells with no change then left out).

    gx, gy : (n,) float64 guide-grid coordinates (cell centres at integers)
    own : (n,) int64 flat guide cell of a guide strand, or −1
    has : `blend_grid`'s; present : (H, W) bool, a guide in the cell
    writes cells : (n, 4) int64 flat cells, −1 where none; weights : (n, 4) float32
    """
    h, w = has.shape
    n = gx.shape[0]
    for i in range(n):
        for k in range(4):
            cells[i, k] = -1
            weights[i, k] = 0.0
        if own[i] >= 0:
            if has[own[i] // w, own[i] % w]:
                cells[i, 0] = own[i]
                weights[i, 0] = 1.0
            continue
        x0 = int(math.floor(gx[i]))
        y0 = int(math.floor(gy[i]))
        fx, fy = gx[i] - x0, gy[i] - y0
        total = 0.0
        for cy in range(2):
            for cx in range(2):
                yy, xx = y0 + cy, x0 + cx
                if 0 <= yy < h and 0 <= xx < w and present[yy, xx]:
                    total += (fx if cx else 1.0 - fx) * (fy if cy else 1.0 - fy)
        if total <= 0.0:
            continue
        k = 0
        for cy in range(2):
            for cx in range(2):
                yy, xx = y0 + cy, x0 + cx
                if 0 <= yy < h and 0 <= xx < w and present[yy, xx] and has[yy, xx]:
                    cells[i, k] = yy * w + xx
                    weights[i, k] = (fx if cx else 1.0 - fx) * (fy if cy else 1.0 - fy) / total
                    k += 1
