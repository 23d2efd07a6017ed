"""Compiled collision of single points with the bust's ellipsoids (numba).

`Bust.push_out` is the vectorised numpy reference; compiled loops that walk strands point
by point (the service's reconstruction, service/reconstruct/kernels.py) call `push_point`
instead, so a strand stays in cache and most points cost a few multiplications: the
ellipsoids come pre-digested by `colliders`, and a point is tested by its squared
normalised radius, with no division or square root unless it is inside. Tests check that
the two agree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# columns of a collider row
CX, CY, CZ, IA, IB, IC, A, B, C, SCALE2, SCALE = range(11)


def colliders(ellipsoids: np.ndarray, margin: float) -> np.ndarray:
    """Ellipsoids (K, 6) [x, y, z, a, b, c] metres → (K, 11) float64 rows for `push_point`:
    centre, inverse radii, radii, and the normalised radius of the surface grown by
    `margin` metres (scale = 1 + margin / smallest radius, as `Bust.push_out`) and its
    square."""
    e = np.asarray(ellipsoids, np.float64).reshape(-1, 6)
    scale = 1.0 + margin / e[:, 3:].min(axis=1)
    return np.column_stack([e[:, :3], 1.0 / e[:, 3:], e[:, 3:], scale**2, scale])


@njit(cache=True, fastmath=True, nogil=True)
def push_point(p, col, iterations):
    """Move one point out of every ellipsoid grown by its margin, in place.

    Same rule as `Bust.push_out`: an inside point is scaled radially, in the normalised
    space of the ellipsoid holding it, onto that ellipsoid's grown surface; passes repeat
    until a pass moves nothing (at most `iterations`).

    p : (3,) float64, metres (modified in place)
    col : (K, 11) float64 from `colliders`
    returns : True when the point moved
    """
    moved_any = False
    for _ in range(iterations):
        moved = False
        for k in range(col.shape[0]):
            qx = (p[0] - col[k, CX]) * col[k, IA]
            qy = (p[1] - col[k, CY]) * col[k, IB]
            qz = (p[2] - col[k, CZ]) * col[k, IC]
            n2 = qx * qx + qy * qy + qz * qz
            if n2 < col[k, SCALE2] * (1.0 - 1e-12):  # a point just placed here stays
                f = col[k, SCALE] / max(math.sqrt(n2), 1e-12)
                p[0] = col[k, CX] + qx * f * col[k, A]
                p[1] = col[k, CY] + qy * f * col[k, B]
                p[2] = col[k, CZ] + qz * f * col[k, C]
                moved = True
        if not moved:
            break
        moved_any = True
    return moved_any
