"""The compiled blending of the guides' changes into a grid and its sampling per strand
(numba; `service.reconstruct.fit`, step 4)."""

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
def sample_grid(gx, gy, own, grid, has, present, index, rows):
    """Every strand's change from the guide grid: its own cell's when it is a guide, else
    bilinear over the guide cells around it (weights of cells without a guide dropped
    and the rest renormalised).

    gx, gy : (n,) float64 guide-grid coordinates (cell centres at integers)
    own : (n,) int64 flat guide cell of a guide strand, or −1
    grid, has : `blend_grid`'s; present : (H, W) bool, a guide in the cell
    writes index : (n,) int64 row of `rows` holding the strand's change, −1 for none;
        rows : (n, p, 3) float32 (the first rows used)
    returns : rows used
    """
    h, w = has.shape
    n = gx.shape[0]
    p = grid.shape[2]
    used = 0
    for i in range(n):
        index[i] = -1
        if own[i] >= 0:
            y, x = own[i] // w, own[i] % w
            if has[y, x]:
                index[i] = used
                for j in range(p):
                    for d in range(3):
                        rows[used, j, d] = grid[y, x, j, d]
                used += 1
            continue
        x0 = int(math.floor(gx[i]))
        y0 = int(math.floor(gy[i]))
        fx, fy = gx[i] - x0, gy[i] - y0
        total, any_change = 0.0, False
        for cy in range(2):
            for cx in range(2):
                yy, xx = y0 + cy, x0 + cx
                if 0 <= yy < h and 0 <= xx < w and present[yy, xx]:
                    total += (fx if cx else 1.0 - fx) * (fy if cy else 1.0 - fy)
                    any_change |= has[yy, xx]
        if not any_change or total <= 0.0:
            continue
        index[i] = used
        for j in range(p):
            for d in range(3):
                rows[used, j, d] = 0.0
        for cy in range(2):
            for cx in range(2):
                yy, xx = y0 + cy, x0 + cx
                if 0 <= yy < h and 0 <= xx < w and present[yy, xx] and has[yy, xx]:
                    wt = (fx if cx else 1.0 - fx) * (fy if cy else 1.0 - fy) / total
                    for j in range(p):
                        for d in range(3):
                            rows[used, j, d] += wt * grid[yy, xx, j, d]
        used += 1
    return used
