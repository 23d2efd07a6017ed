"""The input's direction field as the compiled tracing reads it (numba), and the
screened path: the traced steps balanced against staying at the predicted points
(`service.reconstruct.fit`, step 3). Pixels (col, row) as in `camera_kernels`."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def field_at(cos_phi, sin_phi, c, r, rc, rr):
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
def within(uc, ur, fc, fr, cos_dev, sin_dev):
    """The unit direction u where it is within the deviation of the field's unit f (both
    (dcol, drow), f·u ≥ 0), else f turned toward u by exactly that deviation."""
    if uc * fc + ur * fr >= cos_dev:
        return uc, ur
    s = sin_dev if fc * ur - fr * uc >= 0.0 else -sin_dev  # which side of f u lies
    return fc * cos_dev - fr * s, fc * s + fr * cos_dev


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def in_hair(hair, c, r):
    """Whether pixel (c, r) lies on the (S, S) bool mask (False outside the image)."""
    size = hair.shape[0]
    if c < 0 or r < 0 or c >= size or r >= size:
        return False
    return hair[int(r), int(c)]


@njit(cache=True, fastmath=True, nogil=True)
def screened_factors(weight, size, cp, inv):
    """Thomas' algorithm's forward factors of the screened system (`screened_solve`) for
    its rows 0 … size − 1 but the last: they depend on the weight and the row alone, not
    on the strand, the axis or the pass, so a call computes them once and every solve
    runs without a division. writes cp, inv : (≥ size,) float64."""
    prev = 0.0
    for k in range(size):
        inv[k] = 1.0 / (2.0 + weight + prev)
        cp[k] = -inv[k]
        prev = cp[k]


@njit(cache=True, fastmath=True, nogil=True)
def screened_solve(c0, r0, steps, target, n, weight, out, cp, inv, dp):
    """The 2D path x_1..x_n from the fixed x_0 = (c0, r0) that minimises
    Σ |x_k+1 − x_k − steps_k|² + weight · Σ |x_k − target_k−1|² (a tridiagonal solve per
    axis, Thomas' algorithm); steps, target : (≥ n, 2); writes out[:n]; cp, inv :
    `screened_factors`' for this weight (≥ n); dp : (≥ n,) float64 scratch."""
    # rows k = 1..n: −x_k−1 + (2 + w) x_k − x_k+1 = d_k−1 − d_k + w t_k, last row 1 + w
    last = 1.0 / (1.0 + weight + (cp[n - 2] if n > 1 else 0.0))
    for axis in range(2):
        prev = c0 if axis == 0 else r0
        for k in range(n):
            rhs = steps[k, axis] + weight * target[k, axis] + prev
            if k < n - 1:
                rhs -= steps[k + 1, axis]
            dp[k] = rhs * (inv[k] if k < n - 1 else last)
            prev = dp[k]
        out[n - 1, axis] = dp[n - 1]
        for k in range(n - 2, -1, -1):
            out[k, axis] = dp[k] - cp[k] * out[k + 1, axis]


@njit(cache=True, fastmath=True, nogil=True)
def screened_path(
    px, top, a, n, steps, units, lengths, cos_phi, sin_phi, cos_dev, sin_dev, weight, passes,
    xy, cp, inv, dp,
):  # fmt: skip
    """The screened path of one strand traced from its point a over n steps.

    px : (p, 2) its predicted pixels; top : (p,) bool its top-layer points; steps : (≥ n,
    2) the first pass's steps (the field read at the predicted points); units, lengths :
    (≥ n, 2) and (≥ n,) the predicted steps' unit directions and lengths (px); the field
    is read again along the solved path `passes` times and the path solved again; writes
    xy[:n], the pixels of points a + 1 … a + n. cp, inv, dp : `screened_solve`'s.
    """
    screened_solve(px[a, 0], px[a, 1], steps, px[a + 1 :], n, weight, xy, cp, inv, dp)
    for _ in range(passes):
        bc, br = float(px[a, 0]), float(px[a, 1])
        for q in range(n):
            step = lengths[q]
            if top[a + 1 + q] and step > 1e-6:
                uc, ur = units[q, 0], units[q, 1]
                tc, tr = field_at(cos_phi, sin_phi, bc, br, uc, ur)  # midpoint rule
                tc, tr = field_at(
                    cos_phi, sin_phi, bc + 0.5 * step * tc, br + 0.5 * step * tr, tc, tr
                )
                tc, tr = within(uc, ur, tc, tr, cos_dev, sin_dev)
                steps[q, 0], steps[q, 1] = step * tc, step * tr
            bc, br = xy[q, 0], xy[q, 1]
        screened_solve(px[a, 0], px[a, 1], steps, px[a + 1 :], n, weight, xy, cp, inv, dp)
