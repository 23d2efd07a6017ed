"""Compiled inner loops of the generator and the renderer (numba, training extra only).

The same maths in plain numpy was slow, mostly interpreter overhead on 100 small steps;
compiled, a hairstyle grows many times faster (docs/BENCHMARKS.md, "Figures moved out of
the code"). Collisions with the bust use the shared compiled tests of `hairnet.collide`;
the service never imports this module.

The renderer's kernels (`splat_strands`, `body_depth`, `visibility`) redo the SPEC camera
of hairnet.camera point by point instead of over (n, 100, 3) float64 temporaries, which
also keeps BLAS (and its threads, which fought the other pool workers) out of the loop.
tests/synth/test_kernels.py checks every kernel against its numpy twin.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.collide import bust_spaces, colliders, first_hit, outside, push_inside
from hairnet.polyline import resample_into


@njit(cache=True, fastmath=True)
def push_out(points, ell, margin, iterations):
    """Push points (n, 3) float64 out of the ellipsoids, in place (see Bust.push_out)."""
    col = colliders(ell)
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if not outside(x, y, z, col, margin):
            points[i, 0], points[i, 1], points[i, 2] = push_inside(x, y, z, col, margin, iterations)


@njit(cache=True, fastmath=True)
def integrate(roots, d0, comb, fall, jitter, h, stiff, rate, margin, ell, steps):
    """Grow strands step by step: bend toward comb/gravity, then leave the bust.

    roots, d0, comb, fall, jitter : (n, 3) float64 (positions m, unit directions, noise)
    h, stiff, rate, margin : (n,) float64: step length m, stiffness m, bend rate per step,
        layer margin m
    ell : (K, 6) float64 ellipsoids; steps : int
    returns : (n, steps + 1, 3) float64 polylines, metres

    Several times faster than its first compiled version: scalars instead of (3,)
    temporaries, the wobble's sine by rotation, and a cheap outside test that spares most
    steps the push-out and the re-step.
    """
    n = roots.shape[0]
    col = colliders(ell)
    path = np.empty((n, steps + 1, 3))
    for i in range(n):
        px, py, pz = roots[i, 0], roots[i, 1], roots[i, 2]
        dx, dy, dz = d0[i, 0], d0[i, 1], d0[i, 2]
        jx, jy, jz = jitter[i, 0], jitter[i, 1], jitter[i, 2]
        hi = h[i]
        # the wobble sin(40·arc + 50·jx) by rotation, since arc grows by h each step
        sw, cw = math.sin(jx * 50.0), math.cos(jx * 50.0)
        sh, ch = math.sin(40.0 * hi), math.cos(40.0 * hi)
        path[i, 0, 0], path[i, 0, 1], path[i, 0, 2] = px, py, pz
        for k in range(steps):
            arc = k * hi
            x = min(max((arc - stiff[i]) / 0.08, 0.0), 1.0)
            g = x * x * (3.0 - 2.0 * x)
            w = sw
            sw, cw = sw * ch + cw * sh, cw * ch - sw * sh
            tx = (1.0 - g) * comb[i, 0] + g * fall[i, 0] + jx * w
            ty = (1.0 - g) * comb[i, 1] + g * fall[i, 1] + jy * w
            tz = (1.0 - g) * comb[i, 2] + g * fall[i, 2] + jz * w
            inv = 1.0 / (math.sqrt(tx * tx + ty * ty + tz * tz) + 1e-12)
            dx += rate[i] * (tx * inv - dx)
            dy += rate[i] * (ty * inv - dy)
            dz += rate[i] * (tz * inv - dz)
            inv = 1.0 / (math.sqrt(dx * dx + dy * dy + dz * dz) + 1e-12)
            dx, dy, dz = dx * inv, dy * inv, dz * inv
            qx, qy, qz = px + hi * dx, py + hi * dy, pz + hi * dz
            m = margin[i] * min(arc / 0.03, 1.0)
            if not outside(qx, qy, qz, col, m):
                qx, qy, qz = push_inside(qx, qy, qz, col, m, 2)
                sx, sy, sz = qx - px, qy - py, qz - pz
                sn = math.sqrt(sx * sx + sy * sy + sz * sz)
                if sn > 1e-9:
                    # the push-out lengthens the step; slide exactly h along the bust instead
                    dx, dy, dz = sx / sn, sy / sn, sz / sn
                    qx, qy, qz = px + hi * dx, py + hi * dy, pz + hi * dz
                    if not outside(qx, qy, qz, col, m):
                        qx, qy, qz = push_inside(qx, qy, qz, col, m, 2)
            px, py, pz = qx, qy, qz
            path[i, k + 1, 0], path[i, k + 1, 1], path[i, k + 1, 2] = px, py, pz
    return path


@njit(cache=True)
def clump(path, c, k, pull):
    """Pull strands toward their clump's mean strand (see grow._clump).

    path : (n, m, 3) float64, metres; c : (n,) int64 clump of each strand, in [0, k)
    pull : (m,) float64 share of the way to the mean at each point (0 root … strength tip)
    returns : (n, m, 3) float64

    One pass to sum, one to pull, over contiguous rows: several times faster than the
    numpy sort, gather and broadcast temporaries.
    """
    n, m, _ = path.shape
    flat = path.reshape(n, m * 3)
    w = np.repeat(pull, 3)  # (m·3,) per coordinate
    mean = np.zeros((k, m * 3))
    count = np.zeros(k, np.int64)
    for i in range(n):
        count[c[i]] += 1
        row = mean[c[i]]
        src = flat[i]
        for q in range(m * 3):
            row[q] += src[q]
    for g in range(k):
        if count[g] > 0:
            mean[g] /= count[g]
    out = np.empty((n, m * 3))
    for i in range(n):
        row = mean[c[i]]
        src = flat[i]
        dst = out[i]
        for q in range(m * 3):
            dst[q] = src[q] + w[q] * (row[q] - src[q])
    return out.reshape(n, m, 3)


@njit(cache=True, fastmath=True)
def resample(strands, points):
    """Arc-length resampling, compiled (see hairnet.strands.resample).

    strands : (n, p, 3) float64; returns (n, points, 3) float64
    """
    n, p, _ = strands.shape
    out = np.empty((n, points, 3))
    arc = np.empty(p)
    for i in range(n):
        resample_into(strands[i], p, out, i, arc)
    return out


@njit(cache=True, fastmath=True)
def curl(path, theta, radius, helix):
    """Offset strands by waves or helical curls in a rotation-minimising frame.

    The frame is carried along each strand by double reflection (Wang et al. 2008), so
    curls do not twist where the strand bends.

    path : (n, m, 3) float64, metres; theta (n, m) phase, radians; radius (n, m) metres
    helix : True for curls (cos·N + sin·B, shifted to start at the root), False for waves
    returns : (n, m, 3) float64
    """
    n, m, _ = path.shape
    out = np.empty_like(path)
    t = np.empty((m, 3))
    for i in range(n):
        for j in range(m):
            lo, hi = max(j - 1, 0), min(j + 1, m - 1)
            for a in range(3):
                t[j, a] = path[i, hi, a] - path[i, lo, a]
            tn = math.sqrt(t[j, 0] ** 2 + t[j, 1] ** 2 + t[j, 2] ** 2) + 1e-12
            for a in range(3):
                t[j, a] /= tn
        # first normal: perpendicular to the root tangent
        hx, hy, hz = (0.0, 1.0, 0.0) if abs(t[0, 1]) < 0.9 else (1.0, 0.0, 0.0)
        rx = t[0, 1] * hz - t[0, 2] * hy
        ry = t[0, 2] * hx - t[0, 0] * hz
        rz = t[0, 0] * hy - t[0, 1] * hx
        rn = math.sqrt(rx * rx + ry * ry + rz * rz) + 1e-12
        rx, ry, rz = rx / rn, ry / rn, rz / rn
        start = radius[i, 0] * math.cos(theta[i, 0]) if helix else 0.0
        for j in range(m):
            if j > 0:
                v1x = path[i, j, 0] - path[i, j - 1, 0]
                v1y = path[i, j, 1] - path[i, j - 1, 1]
                v1z = path[i, j, 2] - path[i, j - 1, 2]
                c1 = v1x * v1x + v1y * v1y + v1z * v1z
                if c1 > 1e-18:
                    f = 2.0 / c1 * (v1x * rx + v1y * ry + v1z * rz)
                    lx, ly, lz = rx - f * v1x, ry - f * v1y, rz - f * v1z
                    f = 2.0 / c1 * (v1x * t[j - 1, 0] + v1y * t[j - 1, 1] + v1z * t[j - 1, 2])
                    tlx = t[j - 1, 0] - f * v1x
                    tly = t[j - 1, 1] - f * v1y
                    tlz = t[j - 1, 2] - f * v1z
                    v2x, v2y, v2z = t[j, 0] - tlx, t[j, 1] - tly, t[j, 2] - tlz
                    c2 = v2x * v2x + v2y * v2y + v2z * v2z
                    if c2 > 1e-18:
                        f = 2.0 / c2 * (v2x * lx + v2y * ly + v2z * lz)
                        lx, ly, lz = lx - f * v2x, ly - f * v2y, lz - f * v2z
                    rx, ry, rz = lx, ly, lz
            bx = t[j, 1] * rz - t[j, 2] * ry
            by = t[j, 2] * rx - t[j, 0] * rz
            bz = t[j, 0] * ry - t[j, 1] * rx
            r = radius[i, j]
            if helix:
                cn = r * math.cos(theta[i, j]) - start * (r / max(radius[i, m - 1], 1e-12))
                sn = r * math.sin(theta[i, j])
            else:
                cn = r * math.sin(theta[i, j])
                sn = 0.0
            out[i, j, 0] = path[i, j, 0] + cn * rx + sn * bx
            out[i, j, 1] = path[i, j, 1] + cn * ry + sn * by
            out[i, j, 2] = path[i, j, 2] + cn * rz + sn * bz
    return out


@njit(cache=True)
def _to_pixel(x, y, z, cam, focal, half):
    """One world point through the SPEC camera, as hairnet.camera.project computes it.

    cam : (3, 4) float64 [R | t]: camera point = R · p + t (hairnet.camera.camera_matrix)
    returns : col, row (pixels, row 0 at the top), depth (metres in front of the camera)

    Compiled without fastmath, so that the products and quotients round as numpy's do.
    """
    cx = cam[0, 0] * x + cam[0, 1] * y + cam[0, 2] * z + cam[0, 3]
    cy = cam[1, 0] * x + cam[1, 1] * y + cam[1, 2] * z + cam[1, 3]
    depth = -(cam[2, 0] * x + cam[2, 1] * y + cam[2, 2] * z + cam[2, 3])
    safe = depth if depth > 1e-6 else 1e-6
    return half + focal * cx / safe, half - focal * cy / safe, depth


@njit(cache=True, fastmath=True)
def splat_strands(strands, cam, focal, zbuf, dcol, drow):
    """Project polylines and z-buffer their segments, sampled at ≤ 0.7 px, nearest wins.

    Replaces project → per-segment direction → splat over (n, p) float64 temporaries
    (several times faster, and no BLAS threads fighting the other workers): each point
    is projected once, in registers, and a pixel keeps its winning segment's pixel
    vector; its angle is taken afterwards, per pixel, by
    hairnet.orientation.direction_angle. Buffers are updated in place, so calls for
    several strand sets in turn equal one call on their concatenation.

    strands : (n, p, 3) float, metres, world frame
    cam : (3, 4) float64 camera matrix; focal : pixels
    zbuf : (size, size) float64 metres (inf where empty), updated
    dcol, drow : (size, size) float32, the winning segment's (Δcol, Δrow) in pixels, from
        float32 pixel positions as before; updated
    """
    size = zbuf.shape[0]
    half = size / 2
    n, p, _ = strands.shape
    for i in range(n):
        x0, y0, z0 = _to_pixel(
            strands[i, 0, 0], strands[i, 0, 1], strands[i, 0, 2], cam, focal, half
        )
        for j in range(p - 1):
            x1, y1, z1 = _to_pixel(
                strands[i, j + 1, 0], strands[i, j + 1, 1], strands[i, j + 1, 2], cam, focal, half
            )
            if z0 > 0 or z1 > 0:  # a segment wholly behind the camera draws nothing
                dc = np.float32(x1) - np.float32(x0)
                dr = np.float32(y1) - np.float32(y0)
                steps = int(math.ceil(max(abs(x1 - x0), abs(y1 - y0)) / 0.7))
                steps = min(max(steps, 1), 64)
                for s in range(steps):
                    t = (s + 0.5) / steps
                    z = z0 + (z1 - z0) * t
                    c = int(math.floor(x0 + (x1 - x0) * t))
                    r = int(math.floor(y0 + (y1 - y0) * t))
                    # `&`, not `and`: one branch instead of five (measurably faster)
                    if (z > 0) & (c >= 0) & (c < size) & (r >= 0) & (r < size):
                        if z < zbuf[r, c]:
                            zbuf[r, c] = z
                            dcol[r, c] = dc
                            drow[r, c] = dr
            x0, y0, z0 = x1, y1, z1


@njit(cache=True)
def visibility(points, cam, focal, zbuf, tol):
    """SPEC §4 visibility, compiled (see hairnet.render.visibility).

    points : (m, 3) float, metres, world frame; zbuf : (size, size) float64 nearest depth
    returns : (m,) bool; points outside the image are invisible
    """
    size = zbuf.shape[0]
    out = np.zeros(points.shape[0], np.bool_)
    for i in range(points.shape[0]):
        x, y, depth = _to_pixel(points[i, 0], points[i, 1], points[i, 2], cam, focal, size / 2)
        c = math.floor(x)
        r = math.floor(y)
        if 0 <= c < size and 0 <= r < size and depth > 0:
            out[i] = depth <= zbuf[int(r), int(c)] + tol
    return out


@njit(cache=True)
def body_depth(cam, focal, ell, size, image_size):
    """Depth of the bust at every pixel centre by exact ray casting (see
    hairnet.render.body_depth, whose arithmetic this follows ray by ray, to rounding).

    cam : (3, 4) float64 camera matrix; focal : pixels; ell : (K, 6) float64 ellipsoids
    size : rays per side over the image_size-px image
    returns : (size, size) float64 metres, inf where the ray misses

    Several times faster than the numpy (size, size, 3) temporaries.
    """
    out = np.full((size, size), np.inf)
    _, q, cq, inv = bust_spaces(cam, ell)
    scale = image_size / size
    half = image_size / 2
    for r in range(size):
        for c in range(size):
            ux = ((c + 0.5) * scale - half) / focal
            uy = -((r + 0.5) * scale - half) / focal
            norm = math.sqrt(ux * ux + uy * uy + 1.0)
            ux, uy, uz = ux / norm, uy / norm, -1.0 / norm
            # world direction R^T · u
            wx = ux * cam[0, 0] + uy * cam[1, 0] + uz * cam[2, 0]
            wy = ux * cam[0, 1] + uy * cam[1, 1] + uz * cam[2, 1]
            wz = ux * cam[0, 2] + uy * cam[1, 2] + uz * cam[2, 2]
            best, _ = first_hit(wx, wy, wz, q, cq, inv, np.inf)
            out[r, c] = best * -uz
    return out
