"""Compiled loops (numba) for strands seen through the SPEC camera: projection, the
strands' depth buffer, occlusion by the bust, moving points in front of it, and the bust's
own silhouette.

Images are 256×256 SPEC frames, pixels (col, row) with row 0 at the top and pixel centres
at integer + 0.5 (`hairnet.camera`). Every function releases the GIL.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.collide import bust_spaces, first_hit, first_hit_among

MAX_SUBSTEPS = 64  # samples of one segment in the depth buffer (a segment ≤ 45 px)


@njit(cache=True, fastmath=True, nogil=True)
def project_points(points, cam, focal, half, px, depth):
    """World points through the SPEC camera (`hairnet.camera.project`).

    points : (m, p, 3) float32 metres; cam : (3, 4) float64 [R | t]
    writes px : (m, p, 2) float64 (col, row); depth : (m, p) float64 metres in front
    """
    m, p = points.shape[0], points.shape[1]
    for i in range(m):
        for j in range(p):
            x, y, z = points[i, j, 0], points[i, j, 1], points[i, j, 2]
            cx = cam[0, 0] * x + cam[0, 1] * y + cam[0, 2] * z + cam[0, 3]
            cy = cam[1, 0] * x + cam[1, 1] * y + cam[1, 2] * z + cam[1, 3]
            d = -(cam[2, 0] * x + cam[2, 1] * y + cam[2, 2] * z + cam[2, 3])
            depth[i, j] = d
            inv = focal / max(d, 1e-6)
            px[i, j, 0] = half + cx * inv
            px[i, j, 1] = half - cy * inv


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def back_project(cam, focal, half, c, r, d, out, k):
    """The world point at pixel (c, r) and camera depth d (`project_points` undone) into
    out[k] (out : (K, 3))."""
    xc = (c - half) * d / focal - cam[0, 3]
    yc = -(r - half) * d / focal - cam[1, 3]
    zc = -d - cam[2, 3]
    for a in range(3):
        out[k, a] = cam[0, a] * xc + cam[1, a] * yc + cam[2, a] * zc


@njit(cache=True, fastmath=True, nogil=True)
def rasterise(px, depth, spacing, zbuf, dcol, drow):
    """Depth buffer of polylines: each segment sampled at ≤ `spacing` px, the nearest
    sample wins its pixel and leaves there its segment's 2D vector.

    px : (m, p, 2) float64; depth : (m, p) float64 metres; spacing : pixels
    zbuf : (S, S) float64, inf where empty, updated; dcol, drow : (S, S) float32, updated
    """
    size = zbuf.shape[0]
    m, p = depth.shape
    for i in range(m):
        for j in range(p - 1):
            c0, r0, d0 = px[i, j, 0], px[i, j, 1], depth[i, j]
            ec, er, ed = px[i, j + 1, 0] - c0, px[i, j + 1, 1] - r0, depth[i, j + 1] - d0
            if d0 <= 0 and d0 + ed <= 0:
                continue
            n = min(max(int(math.ceil(max(abs(ec), abs(er)) / spacing)), 1), MAX_SUBSTEPS)
            for s in range(n):
                f = (s + 0.5) / n
                d = d0 + ed * f
                col = int(math.floor(c0 + ec * f))
                row = int(math.floor(r0 + er * f))
                if (d > 0) & (col >= 0) & (col < size) & (row >= 0) & (row < size):
                    if d < zbuf[row, col]:
                        zbuf[row, col] = d
                        dcol[row, col] = ec
                        drow[row, col] = er


@njit(cache=True, fastmath=True, nogil=True)
def visible_points(points, px, depth, zbuf, cam, ell, tol, top_tol, out, top):
    """SPEC §4 visibility: in the image, and no deeper than `tol` behind the nearest of
    the hair (`zbuf` at the point's pixel) and the bust along the point's own ray; the
    top layer: visible and no deeper than `top_tol` behind the nearest hair.

    points : (m, p, 3) float32 metres; px, depth : their projection; zbuf : (S, S)
    ell : (K, 6) float64 bust ellipsoids; writes out, top : (m, p) bool
    """
    size = zbuf.shape[0]
    o, q, cq, inv = bust_spaces(cam, ell)
    m, p = depth.shape
    for i in range(m):
        for j in range(p):
            col = int(math.floor(px[i, j, 0]))
            row = int(math.floor(px[i, j, 1]))
            d = depth[i, j]
            top[i, j] = False
            if not ((d > 0) & (col >= 0) & (col < size) & (row >= 0) & (row < size)):
                out[i, j] = False
                continue
            if d > zbuf[row, col] + tol:  # behind other hair: the bust cannot change that
                out[i, j] = False
                continue
            # the first bust hit on the segment camera → point, as a fraction of it
            vx, vy, vz = points[i, j, 0] - o[0], points[i, j, 1] - o[1], points[i, j, 2] - o[2]
            first, _ = first_hit(vx, vy, vz, q, cq, inv, 1.0)
            # depth grows linearly along that segment, from 0 at the camera to d
            out[i, j] = first >= 1.0 or d <= first * d + tol
            top[i, j] = out[i, j] and d <= zbuf[row, col] + top_tol


@njit(cache=True, fastmath=True, nogil=True)
def before_bust(points, moved, cam, ell, margin):
    """Every moved point the bust hides (inside it or behind it) brought along its own ray
    to `margin` metres in front of the bust's first surface: it keeps its pixel.

    points : (m, p, 3) float32 metres, updated; moved : (m, p) bool
    """
    o, q, cq, inv = bust_spaces(cam, ell)
    m, p = moved.shape
    for i in range(m):
        for j in range(p):
            if not moved[i, j]:
                continue
            vx, vy, vz = points[i, j, 0] - o[0], points[i, j, 1] - o[1], points[i, j, 2] - o[2]
            first, _ = first_hit(vx, vy, vz, q, cq, inv, 1.0)
            if first < 1.0:
                length = math.sqrt(vx * vx + vy * vy + vz * vz)
                f = max(first - margin / max(length, 1e-9), 0.0)
                points[i, j, 0] = o[0] + f * vx
                points[i, j, 1] = o[1] + f * vy
                points[i, j, 2] = o[2] + f * vz


@njit(cache=True, fastmath=True, nogil=True)
def _bust_boxes(cam, ell, focal, size):
    """Per ellipsoid the grid cells its silhouette can touch: (K, 4) int64 row and column
    ranges [r0, r1) × [c0, c1) of a size×size grid over the 256-px image, from the 8
    corners of its axis-aligned box projected (the projection of a convex body in front of
    the camera lies in that of its box's corners), widened by a cell; the whole grid when a
    corner is not in front of the camera."""
    k_ = ell.shape[0]
    box = np.empty((k_, 4), np.int64)
    scale = 256.0 / size
    for e in range(k_):
        c_lo, c_hi, r_lo, r_hi = np.inf, -np.inf, np.inf, -np.inf
        behind = False
        for corner in range(8):
            x = ell[e, 0] + (ell[e, 3] if corner & 1 else -ell[e, 3])
            y = ell[e, 1] + (ell[e, 4] if corner & 2 else -ell[e, 4])
            z = ell[e, 2] + (ell[e, 5] if corner & 4 else -ell[e, 5])
            d = -(cam[2, 0] * x + cam[2, 1] * y + cam[2, 2] * z + cam[2, 3])
            if d <= 1e-6:
                behind = True
                break
            col = 128.0 + (cam[0, 0] * x + cam[0, 1] * y + cam[0, 2] * z + cam[0, 3]) * focal / d
            row = 128.0 - (cam[1, 0] * x + cam[1, 1] * y + cam[1, 2] * z + cam[1, 3]) * focal / d
            c_lo, c_hi = min(c_lo, col), max(c_hi, col)
            r_lo, r_hi = min(r_lo, row), max(r_hi, row)
        if behind:
            box[e, 0], box[e, 1], box[e, 2], box[e, 3] = 0, size, 0, size
            continue
        # cell c is sampled at (c + 0.5)·scale: the cells whose centres lie in the range
        box[e, 0] = max(int(math.floor(r_lo / scale - 0.5)) - 1, 0)
        box[e, 1] = min(max(int(math.ceil(r_hi / scale - 0.5)) + 2, 0), size)
        box[e, 2] = max(int(math.floor(c_lo / scale - 0.5)) - 1, 0)
        box[e, 3] = min(max(int(math.ceil(c_hi / scale - 0.5)) + 2, 0), size)
    return box


@njit(cache=True, fastmath=True, nogil=True)
def silhouette(cam, ell, face, focal, weights, out):
    """Where the bust covers the 256-px image, sampled on a size×size grid of pixel
    centres, and where the front of its face ellipsoid is what is seen, scored by
    `weights` (a view search scores without drawing).

    cam : (3, 4) float64; ell : (K ≤ 63, 6) float64 (a cell's ellipsoids are a bit mask);
    face : index of the face ellipsoid
    weights : (2, size, size) float32 per cell: [0] if the bust covers it, [1] if the
        face's front half does
    writes out : (2, size, size) float32 0 / 1, [0] bust, [1] front half of the face;
        nothing when out is empty (0, 0, 0)
    returns : the sum of the weights of the covered cells, float64
    """
    size = weights.shape[1]
    draw = out.size > 0
    if draw:
        out[:] = 0.0
    o, q, cq, inv = bust_spaces(cam, ell)
    box = _bust_boxes(cam, ell, focal, size)
    scale = 256.0 / size
    total = 0.0
    for r in range(box[:, 0].min(), box[:, 1].max()):  # no cell outside every box is hit
        for c in range(box[:, 2].min(), box[:, 3].max()):
            ux = ((c + 0.5) * scale - 128.0) / focal
            uy = -((r + 0.5) * scale - 128.0) / focal
            wx = ux * cam[0, 0] + uy * cam[1, 0] - cam[2, 0]  # R^T (ux, uy, −1)
            wy = ux * cam[0, 1] + uy * cam[1, 1] - cam[2, 1]
            wz = ux * cam[0, 2] + uy * cam[1, 2] - cam[2, 2]
            among = 0  # the ellipsoids whose box holds the cell
            for e in range(q.shape[0]):
                if box[e, 0] <= r < box[e, 1] and box[e, 2] <= c < box[e, 3]:
                    among |= 1 << e
            best, part = first_hit_among(wx, wy, wz, q, cq, inv, np.inf, among)
            if part < 0:
                continue
            total += weights[0, r, c]
            front = part == face and o[2] + best * wz > ell[face, 2] + 0.3 * ell[face, 5]
            if front:
                total += weights[1, r, c]
            if draw:
                out[0, r, c] = 1.0
                out[1, r, c] = 1.0 if front else 0.0
    return total
