"""The compiled loops of the fitting stage (numba): projection, the strands' depth buffer,
occlusion by the bust, the 2D re-tracing of each strand and the blending of the change.

The maths is the one of `service.reconstruct.fit` (its docstring states the method).
Images are 256×256 SPEC frames, pixels (col, row) with row 0 at the top and pixel
centres at integer + 0.5 (`hairnet.camera`). Every function releases the GIL.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.collide import bust_spaces, first_hit
from hairnet.polyline import resample_into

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


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _field(cos_phi, sin_phi, c, r, rc, rr):
    """Unit 2D direction (dcol, drow) of the field at pixel (c, r), turned to agree with
    the reference vector (rc, rr)."""
    size = cos_phi.shape[0]
    ci = min(max(int(math.floor(c)), 0), size - 1)
    ri = min(max(int(math.floor(r)), 0), size - 1)
    tc, tr = cos_phi[ri, ci], -sin_phi[ri, ci]  # φ counter-clockwise with image y up
    if tc * rc + tr * rr < 0:
        return -tc, -tr
    return tc, tr


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _within(uc, ur, fc, fr, cos_dev, sin_dev):
    """The unit direction u where it is within the deviation of the field's unit f (both
    (dcol, drow), f·u ≥ 0), else f turned toward u by exactly that deviation."""
    if uc * fc + ur * fr >= cos_dev:
        return uc, ur
    s = sin_dev if fc * ur - fr * uc >= 0.0 else -sin_dev  # which side of f u lies
    return fc * cos_dev - fr * s, fc * s + fr * cos_dev


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _in_hair(hair, c, r):
    size = hair.shape[0]
    if c < 0 or r < 0 or c >= size or r >= size:
        return False
    return hair[int(r), int(c)]


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _back_project(cam, focal, half, c, r, d, path, k):
    """The world point at pixel (c, r) and camera depth d into path[k]."""
    xc = (c - half) * d / focal - cam[0, 3]
    yc = -(r - half) * d / focal - cam[1, 3]
    zc = -d - cam[2, 3]
    for a in range(3):
        path[k, a] = cam[0, a] * xc + cam[1, a] * yc + cam[2, a] * zc


@njit(cache=True, fastmath=True, nogil=True)
def trace_strands(
    strands,
    px,
    depth,
    visible,
    top,
    cos_phi,
    sin_phi,
    hair,
    cam,
    focal,
    half,
    fade,
    extend_fraction,
    extend_max,
    min_length,
    max_extra,
    cos_dev,
    sin_dev,
    covered,
    out,
    traced,
):
    """Re-trace every strand's visible part along the field (method: `fit`).

    strands : (m, p, 3) float32 metres; px, depth, visible : their projection and
        visibility (SPEC §4); top : (m, p) bool points on the top layer, whose direction
        the field shows; cos_phi, sin_phi : (S, S) float32 the field's direction (SPEC §5
        channels: 2·ch0 − 1 and ch1); hair : (S, S) bool hair region
    fade : metres of arc length over which a hidden remainder returns to the prediction
    extend_fraction, extend_max : cap on the length added (fraction of the strand; metres)
    min_length : metres a shortened strand keeps at least; max_extra : extension steps
    cos_dev, sin_dev : cosine and sine of the largest angle a traced step may keep from
        the field: the predicted direction is kept where it is closer than that, else
        turned to that angle (cos_dev 1: the field's own direction)
    covered : (S, S) bool pixels the predicted strands already cover; an extension stops
        where it runs into them (it fills uncovered hair, it does not lengthen layers that
        end under or over other strands); an all-False array extends to the region's edge
    writes out : (m, p, 3) float32 fitted strands (only where traced); traced : (m,) bool
    """
    m, p = depth.shape
    path = np.empty((p + max_extra + 1, 3))
    arc = np.empty(p + max_extra + 1)
    seg3 = np.empty(p)
    for i in range(m):
        traced[i] = False
        a, v = -1, -1
        for j in range(p):
            if visible[i, j]:
                if v < 0:
                    v = j
                if _in_hair(hair, px[i, j, 0], px[i, j, 1]):
                    a = j
                    break
        if v < 0:
            continue  # nothing of it is seen: the network's strand stays
        traced[i] = True
        length = 0.0
        for j in range(p - 1):
            dx = strands[i, j + 1, 0] - strands[i, j, 0]
            dy = strands[i, j + 1, 1] - strands[i, j, 1]
            dz = strands[i, j + 1, 2] - strands[i, j, 2]
            seg3[j] = math.sqrt(dx * dx + dy * dy + dz * dz)
            length += seg3[j]
        stop = max(v, 1)  # seen, but nowhere on the hair: cut where it comes into view
        k = 0
        for j in range(stop + 1 if a < 0 else a + 1):
            for d in range(3):
                path[k, d] = strands[i, j, d]
            k += 1
        hidden_from = -1
        if a >= 0:
            c, r = px[i, a, 0], px[i, a, 1]
            pc, pr = 0.0, 0.0  # the previous traced direction
            j = a
            steps2d = 0.0
            while j < p - 1:
                if not visible[i, j + 1]:
                    hidden_from = j + 1
                    break
                sc, sr = px[i, j + 1, 0] - px[i, j, 0], px[i, j + 1, 1] - px[i, j, 1]
                step = math.sqrt(sc * sc + sr * sr)
                rc, rr = pc * 0.5, pr * 0.5
                if step > 1e-6:
                    rc += sc / step
                    rr += sr / step
                if top[i, j + 1] or step <= 1e-6:
                    tc, tr = _field(cos_phi, sin_phi, c, r, rc, rr)  # midpoint rule
                    tc, tr = _field(
                        cos_phi, sin_phi, c + 0.5 * step * tc, r + 0.5 * step * tr, tc, tr
                    )
                    if step > 1e-6:
                        tc, tr = _within(sc / step, sr / step, tc, tr, cos_dev, sin_dev)
                else:  # under the top layer: the picture shows another strand's flow
                    tc, tr = sc / step, sr / step
                nc, nr = c + step * tc, r + step * tr
                if not _in_hair(hair, nc, nr):
                    break  # the region ends: so does the strand
                c, r, pc, pr = nc, nr, tc, tr
                _back_project(cam, focal, half, c, r, depth[i, j + 1], path, k)
                k += 1
                steps2d += step
                j += 1
            if j == p - 1 and hidden_from < 0:
                # the prediction ends inside the region: go on along the field
                step = max(steps2d / max(p - 1 - a, 1), 0.3)
                cap = min(extend_fraction * length, extend_max)
                d_end = depth[i, p - 1]
                added = 0.0
                for _ in range(max_extra):
                    if pc == 0.0 and pr == 0.0:
                        break
                    tc, tr = _field(cos_phi, sin_phi, c, r, pc, pr)
                    tc, tr = _field(
                        cos_phi, sin_phi, c + 0.5 * step * tc, r + 0.5 * step * tr, tc, tr
                    )
                    nc, nr = c + step * tc, r + step * tr
                    if not _in_hair(hair, nc, nr):
                        break
                    if _in_hair(covered, nc + 2.0 * tc, nr + 2.0 * tr):  # 2 px ahead
                        break  # other strands cover it: this one ends where it ends
                    _back_project(cam, focal, half, nc, nr, d_end, path, k)
                    dx = path[k, 0] - path[k - 1, 0]
                    dy = path[k, 1] - path[k - 1, 1]
                    dz = path[k, 2] - path[k - 1, 2]
                    added += math.sqrt(dx * dx + dy * dy + dz * dz)
                    if added > cap:
                        break
                    c, r, pc, pr = nc, nr, tc, tr
                    k += 1
        if hidden_from > 0:
            # the rest is out of sight: carry the change, fading it out along the strand
            j0 = hidden_from - 1
            dx = path[k - 1, 0] - strands[i, j0, 0]
            dy = path[k - 1, 1] - strands[i, j0, 1]
            dz = path[k - 1, 2] - strands[i, j0, 2]
            s = 0.0
            for j in range(hidden_from, p):
                s += seg3[j - 1]
                f = min(s / fade, 1.0) if fade > 0 else 1.0
                w = 1.0 - f * f * (3.0 - 2.0 * f)
                path[k, 0] = strands[i, j, 0] + w * dx
                path[k, 1] = strands[i, j, 1] + w * dy
                path[k, 2] = strands[i, j, 2] + w * dz
                k += 1
        kept = 0.0
        for j in range(1, k):
            dx = path[j, 0] - path[j - 1, 0]
            dy = path[j, 1] - path[j - 1, 1]
            dz = path[j, 2] - path[j - 1, 2]
            kept += math.sqrt(dx * dx + dy * dy + dz * dz)
        if kept < min(min_length, length):  # too short: keep the prediction's first part
            k, s = 1, 0.0
            for d in range(3):
                path[0, d] = strands[i, 0, d]
            for j in range(1, p):
                for d in range(3):
                    path[k, d] = strands[i, j, d]
                k += 1
                s += seg3[j - 1]
                if s >= min_length:
                    break
        if k < 2:
            for d in range(3):
                path[1, d] = path[0, d]
            k = 2
        resample_into(path, k, out, i, arc)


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


@njit(cache=True, fastmath=True, nogil=True)
def silhouette(cam, ell, face, focal, size, out):
    """Where the bust covers the 256-px image, sampled on a size×size grid of pixel
    centres, and where the front of its face ellipsoid is what is seen.

    cam : (3, 4) float64; ell : (K, 6) float64; face : index of the face ellipsoid
    writes out : (2, size, size) float32 0 / 1: [0] bust, [1] front half of the face
    """
    o, q, cq, inv = bust_spaces(cam, ell)
    scale = 256.0 / size
    for r in range(size):
        for c in range(size):
            ux = ((c + 0.5) * scale - 128.0) / focal
            uy = -((r + 0.5) * scale - 128.0) / focal
            wx = ux * cam[0, 0] + uy * cam[1, 0] - cam[2, 0]  # R^T (ux, uy, −1)
            wy = ux * cam[0, 1] + uy * cam[1, 1] - cam[2, 1]
            wz = ux * cam[0, 2] + uy * cam[1, 2] - cam[2, 2]
            best, part = first_hit(wx, wy, wz, q, cq, inv, np.inf)
            out[0, r, c] = 1.0 if part >= 0 else 0.0
            front = False
            if part == face:
                z = o[2] + best * wz
                front = z > ell[face, 2] + 0.3 * ell[face, 5]
            out[1, r, c] = 1.0 if front else 0.0
