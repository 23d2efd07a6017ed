"""The compiled reconstruction loop (numba): network output → final strands, one strand at a
time.

In numpy the same steps made about 30 full passes over the (n, 100, 3) arrays. Here each
strand is loaded into a few small coordinate-major buffers ((3, p): x, y, z rows) that
stay in the L1 cache, and gathered from the strand decoder's layout 16 strands at a time
(a strand alone is a column of that layout, 400 reads far apart). Numba's compiler
vectorises little of it (indexing 2-D buffers defeats its loop vectoriser, as checked in
the assembly), so it runs as scalar code. The maths is the one of
`service.reconstruct.refine` (docstrings there); tests compare the result with the numpy
references in `hairnet.strands` and `hairnet.bust`.

Every function releases the GIL (`nogil`), so `refine.reconstruct` can run slices of the
strands in threads without numba's own threading layer, which must not be entered from
several Python threads at once (the service runs requests side by side).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.collide import push_rows

from .helix_kernels import _cos_sin, add_helix, parallel_frames

GOLDEN = 0.6180339887  # per-strand curl phases: frac(seed · φ⁻¹) spreads them evenly
CURL_BLUR_SIGMA = 2.0  # points; the curl radius is blurred along the strand
CURL_BLUR_RADIUS = 6  # = ceil(3 σ)
BLOCK = 16  # strands gathered together from the decoder layout (one 64-byte line a row)


@njit(cache=True, fastmath=True, nogil=True)
def smooth_rows(x, weights, y):
    """Gaussian smoothing with point-reflected ends (`hairnet.strands.smooth`), root pinned.

    x : (3, p + 2r) float64 metres, the strand in x[:, r : r + p] (the padding is written
        here); weights : (2r + 1,) float64; writes y : (3, p) float64 metres
    """
    r = (weights.shape[0] - 1) // 2
    p = y.shape[1]
    for d in range(3):
        for m in range(1, r + 1):  # 2·p_end − p_mirror keeps each end's tangent
            x[d, r - m] = 2.0 * x[d, r] - x[d, r + m]
            x[d, r + p - 1 + m] = 2.0 * x[d, r + p - 1] - x[d, r + p - 1 - m]
        for j in range(p):
            y[d, j] = 0.0
        for k in range(2 * r + 1):
            w = weights[k]
            for j in range(p):
                y[d, j] += w * x[d, j + k]
        y[d, 0] = x[d, r]


@njit(cache=True, fastmath=True, nogil=True)
def curl_radius(
    y, predicted, col_index, threshold, period, max_radius, blur, fade, dtheta, raw, radius
):
    """Helix radius that restores the curvature the strand lacks (see `refine`).

    y : (3, p) float64 metres; predicted : (p, B) float metres, this strand in column
        col_index
    blur : (2·6 + 1,) float64 Gaussian weights; fade : (p,) float64 root fade-in
    writes dtheta : (p,) float64 radians per point; radius : (p,) float64 metres;
        raw : (p + 12,) float64 scratch
    returns : False when no point lacks curvature (radius is then not written)
    """
    p = y.shape[1]
    b = CURL_BLUR_RADIUS
    for j in range(p):
        lo, hi = max(j - 1, 0), min(j + 1, p - 1)
        a0, a1, a2 = y[0, j] - y[0, lo], y[1, j] - y[1, lo], y[2, j] - y[2, lo]
        c0, c1, c2 = y[0, hi] - y[0, j], y[1, hi] - y[1, j], y[2, hi] - y[2, j]
        seg_lo = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        seg_hi = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        ds = (seg_lo + seg_hi) * (0.5 if 0 < j < p - 1 else 1.0)  # one of the two is 0 at the ends
        dth = min(2.0 * math.pi * ds / period, 0.5 * math.pi)
        dtheta[j] = dth
        e0, e1, e2 = c0 - a0, c1 - a1, c2 - a2  # p_{j+1} − 2 p_j + p_{j−1}
        excess = predicted[j, col_index] - math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        cos_d, _ = _cos_sin(dth)
        gain = max(2.0 * (1.0 - cos_d), 1e-9)
        inner = 0 < j < p - 1
        raw[b + j] = min(excess / gain, max_radius) if (inner and excess > threshold) else 0.0
    peak = 0.0
    for j in range(p):
        peak = max(peak, raw[b + j])
    if peak <= 0.0:
        return False
    for m in range(b):  # edges replicated
        raw[m] = raw[b]
        raw[b + p + m] = raw[b + p - 1]
    for j in range(p):
        radius[j] = 0.0
    for k in range(2 * b + 1):
        w = blur[k]
        for j in range(p):
            radius[j] += w * raw[j + k]
    for j in range(p):
        radius[j] *= fade[j]
    return True


@njit(cache=True, fastmath=True, nogil=True)
def refine_strands(
    positions,
    curvatures,
    cells,
    roots,
    seeds,
    col,
    margin,
    smooth_weights,
    blur_weights,
    refine,
    threshold,
    period,
    max_radius,
    out,
    radius_out,
    shift_cells,
    shift_weights,
    shift_grid,
):
    """Network output → final strands, for every strand of the given arrays.

    positions : (3p, M) float32 metres from the root, the strand decoder's layout: row
        3j + axis holds point j; strand i is column cells[i]
    curvatures : (p, M) float32 metres; cells : (n,) int64
    roots : (n, 3) float32 metres; seeds : (n,) int64 ≥ 0 per-strand curl phase seeds
    col : (K, 10) float64 bust colliders (`hairnet.collide.colliders`); margin : metres
    smooth_weights : (2r + 1,) float64, r ≤ p − 1; blur_weights : (13,) float64
    refine : smooth and curl (else only absolute positions and push-out)
    writes out : (n, p, 3) float32 metres; radius_out : (n, p) float32 metres of curl, or
        pass a (0, p) array to skip it (12 MB of writes at 30K strands nobody reads)
    shift_cells, shift_weights : (n, 4) int64 and float32, shift_grid : (G, p, 3) float32
        metres: strand i's absolute points move by the sum over k of shift_weights[i, k] ·
        shift_grid[shift_cells[i, k]] before refinement (the fitting's change; cells −1: no
        term); (0, 4) arrays: no strand moves
    """
    n, p = cells.shape[0], curvatures.shape[0]
    keep_radius = radius_out.shape[0] > 0
    r = (smooth_weights.shape[0] - 1) // 2
    pos_tile = np.empty((3 * p, BLOCK), np.float32)
    curv_tile = np.empty((p, BLOCK), np.float32)
    x = np.empty((3, p + 2 * r))
    y = np.empty((3, p))
    t = np.empty((3, p))
    normal = np.empty((3, p))
    m = np.empty((9, p))
    dtheta = np.empty(p)
    radius = np.empty(p)
    raw = np.empty(p + 2 * CURL_BLUR_RADIUS)
    c = np.empty(p)
    s = np.empty(p)
    fade = np.empty(p)
    fade_len = max(1, p // 10)
    for j in range(p):
        f = min(j / fade_len, 1.0)
        fade[j] = f * f * (3.0 - 2.0 * f)  # smoothstep from the root
    for start in range(0, n, BLOCK):
        # Gather a block of strands row by row: a strand alone is a column of the layout,
        # 400 reads 4·M bytes apart (several times slower than this at 30K strands).
        b = min(BLOCK, n - start)
        for row in range(3 * p):
            for k in range(b):
                pos_tile[row, k] = positions[row, cells[start + k]]
        if refine:
            for row in range(p):
                for k in range(b):
                    curv_tile[row, k] = curvatures[row, cells[start + k]]
        for k in range(b):
            i = start + k
            for d in range(3):
                x[d, r] = roots[i, d]  # the root is where the scalp table says
                for j in range(1, p):
                    x[d, r + j] = roots[i, d] + pos_tile[3 * j + d, k]
            if shift_cells.shape[0] > 0:
                for q in range(4):
                    cell = shift_cells[i, q]
                    if cell >= 0:
                        wt = shift_weights[i, q]
                        for d in range(3):
                            for j in range(1, p):
                                x[d, r + j] += wt * shift_grid[cell, j, d]
            curled = False
            if refine:
                smooth_rows(x, smooth_weights, y)
                curled = curl_radius(
                    y, curv_tile, k, threshold, period, max_radius, blur_weights, fade,
                    dtheta, raw, radius,
                )  # fmt: skip
                if curled:
                    parallel_frames(y, t, normal, m)
                    phase = 2.0 * math.pi * ((seeds[i] * GOLDEN) % 1.0)
                    add_helix(y, t, normal, radius, dtheta, phase, c, s)
            else:
                for d in range(3):
                    for j in range(p):
                        y[d, j] = x[d, r + j]
            push_rows(y, col, margin, 1, dtheta)  # the root stays; dtheta is free scratch
            for j in range(p):
                for d in range(3):
                    out[i, j, d] = y[d, j]
            if keep_radius:
                for j in range(p):
                    radius_out[i, j] = radius[j] if curled else 0.0
