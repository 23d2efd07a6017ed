"""Compiled loops (numba) of the fitting's step 5 (`service.reconstruct.outline`): which
points move to the region's outline and where, and how their strands bend to follow.
Pixels (col, row) as in `camera_kernels`. Every function releases the GIL."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.collide import bust_spaces, first_hit

from .camera_kernels import back_project


@njit(cache=True, fastmath=True, nogil=True)
def outline_moves(
    points, px, depth, out_dist, hc, hr, in_dist, ec, er, rim, cam, ell, focal, half,
    slack, margin, push_max, tol, strand, point, target, pushed,
):  # fmt: skip
    """The points to move and their targets, in strand-then-point order (roots never move).

    Pulled: drawn more than `slack` px outside the hair (`out_dist`), to `margin` px past
    the nearest hair pixel (hc, hr). Pushed: on the answer's own rim (`rim`), more than
    `margin` + `slack` and at most `push_max` px inside (`in_dist`), to `margin` px short
    of the nearest non-hair pixel (ec, er). Only points in the image that the bust does
    not hide (`camera_kernels.visible_points` with no hair in front) move. A target is the
    pixel's point at the point's own depth.

    points : (m, p, 3) float32 metres; px (m, p, 2), depth (m, p): their projection
    out_dist, hc, hr, in_dist, ec, er : (S, S) float32 (`region.nearest_pixel`); rim : (S, S) bool
    writes strand, point (K,) int64, target (K, 3) float32, pushed (K,) bool; returns K
    """
    size = out_dist.shape[0]
    o, q, cq, inv = bust_spaces(cam, ell)
    m, p = depth.shape
    k = 0
    for i in range(m):
        for j in range(1, p):
            pc, pr, d = px[i, j, 0], px[i, j, 1], depth[i, j]
            col, row = int(math.floor(pc)), int(math.floor(pr))
            if not ((d > 0) & (col >= 0) & (col < size) & (row >= 0) & (row < size)):
                continue
            inside = in_dist[row, col]
            push = push_max > 0 and rim[row, col] and inside - margin > slack
            push = push and inside <= push_max
            if not push and not out_dist[row, col] > slack:
                continue
            vx, vy, vz = points[i, j, 0] - o[0], points[i, j, 1] - o[1], points[i, j, 2] - o[2]
            first, _ = first_hit(vx, vy, vz, q, cq, inv, 1.0)
            if not (first >= 1.0 or d <= first * d + tol):
                continue  # hidden by the bust
            if push:
                gc, gr, extra = ec[row, col] - pc, er[row, col] - pr, -margin
            else:
                gc, gr, extra = hc[row, col] - pc, hr[row, col] - pr, margin
            on = 1.0 + extra / max(math.sqrt(gc * gc + gr * gr), 1e-9)
            back_project(cam, focal, half, pc + on * gc, pr + on * gr, d, target, k)
            strand[k], point[k], pushed[k] = i, j, push
            k += 1
    return k


@njit(cache=True, fastmath=True, nogil=True)
def bend_strands(strands, strand, point, target, pushed, count, pull_k, push_k, out):
    """Every strand with moved points bends to follow them; `out` (a copy of `strands`)
    takes the bent strands, the others stay as they are.

    Pulled points land on their targets and their neighbours move by the pulled moves
    smoothed along the strand (`pull_k`, normalised, point-reflected ends as
    `hairnet.strands.smooth`). Pushed points' moves are averaged along the strand with
    `push_k` (a normalised Gaussian, nothing beyond the ends) and faded where the summed
    weight is below a lone point's, so a strand touching the outline at a few points bends
    out as one arc. The root stays.

    strands, out : (m, p, 3) float32; strand, point, target, pushed : `outline_moves`'s
    pull_k (2r + 1,) float32; push_k (2s + 1,) float64
    """
    p = strands.shape[1]
    r, s = (len(pull_k) - 1) // 2, (len(push_k) - 1) // 2
    peak = push_k[s]
    # channel-major buffers: the loops along the strand run over contiguous rows (SIMD)
    pull = np.zeros((3, p + 2 * r), np.float32)  # the pulled moves, padded both ends
    smoothed = np.zeros((3, p), np.float32)
    hit = np.zeros(p, np.bool_)
    mean = np.zeros((3, p), np.float64)
    weight = np.zeros(p, np.float64)
    fade = np.zeros(p, np.float64)
    a = 0
    while a < count:
        i = strand[a]
        b = a
        while b < count and strand[b] == i:
            b += 1
        pull[:] = 0.0
        hit[:] = False
        mean[:] = 0.0
        weight[:] = 0.0
        any_pull, any_push = False, False
        for t in range(a, b):
            j = point[t]
            if pushed[t]:  # sparse: each pushed point spreads its move over its window
                any_push = True
                lo, hi = max(0, j - s), min(p, j + s + 1)
                for c in range(3):
                    move = target[t, c] - strands[i, j, c]
                    for jj in range(lo, hi):
                        mean[c, jj] += push_k[jj - j + s] * move
                for jj in range(lo, hi):
                    weight[jj] += push_k[jj - j + s]
            else:
                any_pull = True
                hit[j] = True
                for c in range(3):
                    pull[c, r + j] = target[t, c] - strands[i, j, c]
        if any_pull:  # point reflection about each end keeps the end's tangent
            for c in range(3):
                for jj in range(1, r + 1):
                    pull[c, r - jj] = 2 * pull[c, r] - pull[c, r + jj]
                    pull[c, r + p - 1 + jj] = 2 * pull[c, r + p - 1] - pull[c, r + p - 1 - jj]
            smoothed[:] = 0.0
            for c in range(3):
                row, acc = pull[c], smoothed[c]
                for t in range(2 * r + 1):
                    k = pull_k[t]
                    for j in range(p):
                        acc[j] += k * row[j + t]
        if any_push:  # faded where the summed weight is below a lone point's
            for j in range(p):
                fade[j] = min(weight[j] / peak, 1.0) / max(weight[j], 1e-12)
        for c in range(3):
            for j in range(1, p):
                move = 0.0
                if any_pull:
                    move = pull[c, r + j] if hit[j] else smoothed[c, j]
                if any_push:
                    move += mean[c, j] * fade[j]
                out[i, j, c] = strands[i, j, c] + move
        a = b
