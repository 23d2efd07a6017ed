"""Compiled collision of single points with the bust's ellipsoids (numba).

`Bust.push_out` is the vectorised numpy reference. Compiled loops that walk strands point
by point (the generator's growth, training/synth/kernels.py, and the service's
reconstruction, service/reconstruct/kernels.py) use these instead: the ellipsoids come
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
    tight without it (a loop ran 2× slower with this body inlined).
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
