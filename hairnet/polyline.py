"""Compiled polyline maths shared by the generator's growth and the service's fitting
(numba); `hairnet.strands.resample` is the vectorised numpy reference."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, fastmath=True, nogil=True)
def resample_into(path, k, out, i, arc, fractions=None):
    """The polyline path[:k] resampled to out[i]: out.shape[1] points, even arc length
    (or at `fractions` of its length, (p,) from 0 to 1, e.g. another strand's spacing).

    path : (≥ k, 3) float, metres; out : (n, p, 3) float, written at row i
    arc : (≥ k,) float64 scratch (cumulative arc length)
    """
    p = out.shape[1]
    arc[0] = 0.0
    for j in range(1, k):
        dx = path[j, 0] - path[j - 1, 0]
        dy = path[j, 1] - path[j - 1, 1]
        dz = path[j, 2] - path[j - 1, 2]
        arc[j] = arc[j - 1] + math.sqrt(dx * dx + dy * dy + dz * dz)
    total = arc[k - 1]
    seg = 0
    for j in range(p):
        s = total * (j / (p - 1) if fractions is None else fractions[j])
        while seg < k - 2 and arc[seg + 1] < s:
            seg += 1
        span = arc[seg + 1] - arc[seg] if k > 1 else 0.0
        f = (s - arc[seg]) / span if span > 1e-12 else 0.0
        f = min(max(f, 0.0), 1.0)
        nxt = min(seg + 1, k - 1)
        for a in range(3):
            out[i, j, a] = path[seg, a] + f * (path[nxt, a] - path[seg, a])
