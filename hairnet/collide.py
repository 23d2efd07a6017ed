"""Compiled collision of single points with the bust's ellipsoids (numba).

`Bust.push_out` is the vectorised numpy reference. Compiled loops that walk strands point
by point (the generator's growth, training/synth/kernels.py, and the service's
reconstruction, service/reconstruct/refine_kernels.py) use these instead: the ellipsoids come
pre-digested by `colliders`, and `outside` tests a point with a few multiplications, no
division or square root, so the common case (a point outside the body) costs almost
nothing. Tests check both against `Bust.push_out`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def colliders(ell):
    """Ellipsoids (K, 6) [x, y, z, a, b, c] metres → (K, 10) float64 rows for `outside` and
    `push_inside`: centre, inverse radii, radii, inverse smallest radius (a margin of m
    metres grows an ellipsoid to normalised radius 1 + m / smallest radius, as
    `Bust.push_out`)."""
    k = ell.shape[0]
    col = np.empty((k, 10))
    for i in range(k):
        for a in range(3):
            col[i, a] = ell[i, a]
            col[i, 3 + a] = 1.0 / ell[i, 3 + a]
            col[i, 6 + a] = ell[i, 3 + a]
        col[i, 9] = 1.0 / min(ell[i, 3], min(ell[i, 4], ell[i, 5]))
    return col


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def outside(x, y, z, col, margin):
    """True when (x, y, z) metres lies outside every ellipsoid grown by `margin` metres.

    Branch-free over the K ellipsoids: most points of a strand are outside, and this test
    is all they cost.
    """
    ok = True
    for k in range(col.shape[0]):
        qx = (x - col[k, 0]) * col[k, 3]
        qy = (y - col[k, 1]) * col[k, 4]
        qz = (z - col[k, 2]) * col[k, 5]
        scale = 1.0 + margin * col[k, 9]
        ok &= qx * qx + qy * qy + qz * qz >= scale * scale
    return ok


@njit(cache=True, fastmath=True, nogil=True)
def push_inside(x, y, z, col, margin, iterations):
    """Move a point that `outside` rejected out of every ellipsoid; returns (x, y, z).

    Radial projection in each ellipsoid's normalised space onto its surface grown by
    `margin`, as `Bust.push_out`; passes repeat until none moves (at most `iterations`).
    Kept out of line: callers run it for a few points in a hundred, and their loops stay
    tight without it (a loop ran much slower with this body inlined).
    col : (K, 10) from `colliders`
    """
    for _ in range(iterations):
        moved = False
        for k in range(col.shape[0]):
            qx = (x - col[k, 0]) * col[k, 3]
            qy = (y - col[k, 1]) * col[k, 4]
            qz = (z - col[k, 2]) * col[k, 5]
            n2 = qx * qx + qy * qy + qz * qz
            scale = 1.0 + margin * col[k, 9]
            if n2 < scale * scale:
                f = scale / max(math.sqrt(n2), 1e-9)
                x = col[k, 0] + qx * f * col[k, 6]
                y = col[k, 1] + qy * f * col[k, 7]
                z = col[k, 2] + qz * f * col[k, 8]
                moved = True
        if not moved:
            break
    return x, y, z


@njit(cache=True, fastmath=True, nogil=True)
def push_rows(y, col, margin, first, depth):
    """Push points first … p − 1 of one strand out of every ellipsoid, in place.

    The vectorised form of `outside` + `push_inside` for a strand held as rows: one
    branch-free pass per ellipsoid over all points finds the deepest n² − scale² into
    depth, and only the points it marks (n² < scale², the test of `outside`) go through
    `push_inside` (several times faster than calling `outside` point by point).
    y : (3, p) float64 metres, x, y, z rows; col : (K, 10) from `colliders`;
    depth : (p,) float64 scratch
    """
    p = y.shape[1]
    for j in range(p):
        depth[j] = 1.0
    for k in range(col.shape[0]):
        cx, cy, cz = col[k, 0], col[k, 1], col[k, 2]
        ia, ib, ic = col[k, 3], col[k, 4], col[k, 5]
        scale = 1.0 + margin * col[k, 9]
        s2 = scale * scale
        for j in range(p):
            qx, qy, qz = (y[0, j] - cx) * ia, (y[1, j] - cy) * ib, (y[2, j] - cz) * ic
            depth[j] = min(depth[j], qx * qx + qy * qy + qz * qz - s2)
    for j in range(first, p):
        if depth[j] < 0.0:
            y[0, j], y[1, j], y[2, j] = push_inside(y[0, j], y[1, j], y[2, j], col, margin, 16)


# ------------------------------------------------------------------ rays from a camera
@njit(cache=True, fastmath=True, nogil=True)
def bust_spaces(cam, ell):
    """Ray casting from a camera: its centre o (3,) in the world (R^T (0 − t) of the
    (3, 4) camera matrix [R | t]), and per ellipsoid (K, 6) that centre in the ellipsoid's
    unit space q (K, 3), |q|² − 1 (K,) and the inverse radii (K, 3), for `first_hit`."""
    k_ = ell.shape[0]
    o = np.empty(3)
    q = np.empty((k_, 3))
    inv = np.empty((k_, 3))
    cq = np.empty(k_)
    for a in range(3):
        o[a] = -(cam[0, a] * cam[0, 3] + cam[1, a] * cam[1, 3] + cam[2, a] * cam[2, 3])
    for e in range(k_):
        for a in range(3):
            inv[e, a] = 1.0 / ell[e, 3 + a]
            q[e, a] = (o[a] - ell[e, a]) * inv[e, a]
        cq[e] = q[e, 0] * q[e, 0] + q[e, 1] * q[e, 1] + q[e, 2] * q[e, 2] - 1.0
    return o, q, cq, inv


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def first_hit_among(vx, vy, vz, q, cq, inv, limit, among):
    """The first hit along o + t·v (v a world direction, o the camera centre of
    `bust_spaces`), 0 < t < limit, of the ellipsoids whose bit is set in the int `among`
    (−1: all): (t, ellipsoid index) or (limit, −1)."""
    best, part = limit, -1
    for e in range(q.shape[0]):
        if not (among >> e) & 1:
            continue
        ax, ay, az = vx * inv[e, 0], vy * inv[e, 1], vz * inv[e, 2]
        a2 = ax * ax + ay * ay + az * az
        b = ax * q[e, 0] + ay * q[e, 1] + az * q[e, 2]
        disc = b * b - a2 * cq[e]
        if disc > 0:
            t = (-b - math.sqrt(disc)) / a2
            if 0 < t < best:
                best, part = t, e
    return best, part


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def first_hit(vx, vy, vz, q, cq, inv, limit):
    """The first bust hit along o + t·v, 0 < t < limit: (t, ellipsoid index) or
    (limit, −1) (`first_hit_among` all ellipsoids)."""
    return first_hit_among(vx, vy, vz, q, cq, inv, limit, -1)
