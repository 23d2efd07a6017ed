"""The compiled 2D re-tracing of strands along the input's direction field (numba; the
method is `service.reconstruct.fit`'s, step 3). Pixels as in `camera_kernels`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.polyline import resample_into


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
def _screened(c0, r0, steps, target, n, weight, out):
    """The 2D path x_1..x_n from the fixed x_0 = (c0, r0) that minimises
    Σ |x_k+1 − x_k − steps_k|² + weight · Σ |x_k − target_k−1|² (a tridiagonal solve per
    axis, Thomas' algorithm); steps, target : (≥ n, 2); writes out[:n]."""
    for axis in range(2):
        x0 = c0 if axis == 0 else r0
        # rows k = 1..n: −x_k−1 + (2 + w) x_k − x_k+1 = d_k−1 − d_k + w t_k, last row 1 + w
        cp = np.empty(n)
        dp = np.empty(n)
        for k in range(n):
            diag = (1.0 if k == n - 1 else 2.0) + weight
            rhs = steps[k, axis] + weight * target[k, axis]
            if k < n - 1:
                rhs -= steps[k + 1, axis]
            if k == 0:
                rhs += x0
                cp[k] = -1.0 / diag
                dp[k] = rhs / diag
            else:
                m = diag + cp[k - 1]
                cp[k] = -1.0 / m
                dp[k] = (rhs + dp[k - 1]) / m
        out[n - 1, axis] = dp[n - 1]
        for k in range(n - 2, -1, -1):
            out[k, axis] = dp[k] - cp[k] * out[k + 1, axis]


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
    shorten,
    screen,
    passes,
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
    screen : 0: the traced path is the sum of its steps; > 0: the field is read at the
        predicted points and the path balances its steps against staying at them
        (`_screened`, this weight on staying), so turning a step does not carry every
        later point sideways; passes : how often the field is read again along the
        solved path and the path solved again
    shorten : a strand that leaves the region ends there; False: its rest keeps the
        network's shape, moved by the change and faded out as a hidden rest is
    writes out : (m, p, 3) float32 fitted strands (only where traced); traced : (m,) bool
    """
    m, p = depth.shape
    path = np.empty((p + max_extra + 1, 3))
    steps = np.empty((p, 2))
    xy = np.empty((p, 2))
    arc = np.empty(p + max_extra + 1)
    seg3 = np.empty(p)
    spacing = np.empty(p)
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
        spacing[0] = 0.0  # the prediction's own point spacing, which the fitted path keeps
        for j in range(p - 1):
            spacing[j + 1] = spacing[j] + seg3[j] / length if length > 0.0 else (j + 1) / (p - 1)
        stop = max(v, 1)  # seen, but nowhere on the hair: cut where it comes into view
        k = 0
        for j in range(stop + 1 if a < 0 else a + 1):
            for d in range(3):
                path[k, d] = strands[i, j, d]
            k += 1
        hidden_from = stop + 1 if a < 0 and not shorten and stop + 1 < p else -1
        if a >= 0:
            c, r = float(px[i, a, 0]), float(px[i, a, 1])
            pc, pr = 0.0, 0.0  # the previous traced direction
            j = a
            steps2d = 0.0
            n = 0  # steps taken, kept for the screened solve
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
                # where the field is read: the traced point, or the predicted one when
                # screened (the solve below then keeps the path near the prediction)
                bc, br = c, r
                if screen > 0.0:
                    bc, br = float(px[i, j, 0]), float(px[i, j, 1])
                if top[i, j + 1] or step <= 1e-6:
                    tc, tr = _field(cos_phi, sin_phi, bc, br, rc, rr)  # midpoint rule
                    tc, tr = _field(
                        cos_phi, sin_phi, bc + 0.5 * step * tc, br + 0.5 * step * tr, tc, tr
                    )
                    if step > 1e-6:
                        tc, tr = _within(sc / step, sr / step, tc, tr, cos_dev, sin_dev)
                else:  # under the top layer: the picture shows another strand's flow
                    tc, tr = sc / step, sr / step
                nc, nr = c + step * tc, r + step * tr
                if screen > 0.0:
                    nc, nr = float(px[i, j + 1, 0]), float(px[i, j + 1, 1])
                if not _in_hair(hair, nc, nr):
                    if not shorten:
                        hidden_from = j + 1
                    break  # the region ends: so does the strand (or its traced part)
                c, r, pc, pr = nc, nr, tc, tr
                steps[n, 0], steps[n, 1] = step * tc, step * tr
                n += 1
                if screen <= 0.0:
                    _back_project(cam, focal, half, c, r, depth[i, j + 1], path, k)
                    k += 1
                steps2d += step
                j += 1
            if screen > 0.0 and n > 0:
                _screened(px[i, a, 0], px[i, a, 1], steps, px[i, a + 1 :, :], n, screen, xy)
                for _ in range(passes):  # the field read again where the path now is
                    bc, br = float(px[i, a, 0]), float(px[i, a, 1])
                    for q in range(n):
                        j1 = a + 1 + q
                        sc, sr = px[i, j1, 0] - px[i, j1 - 1, 0], px[i, j1, 1] - px[i, j1 - 1, 1]
                        step = math.sqrt(sc * sc + sr * sr)
                        if top[i, j1] and step > 1e-6:
                            uc, ur = sc / step, sr / step
                            tc, tr = _field(cos_phi, sin_phi, bc, br, uc, ur)
                            tc, tr = _field(
                                cos_phi, sin_phi, bc + 0.5 * step * tc, br + 0.5 * step * tr,
                                tc, tr,
                            )  # fmt: skip
                            tc, tr = _within(uc, ur, tc, tr, cos_dev, sin_dev)
                            steps[q, 0], steps[q, 1] = step * tc, step * tr
                        bc, br = xy[q, 0], xy[q, 1]
                    _screened(px[i, a, 0], px[i, a, 1], steps, px[i, a + 1 :, :], n, screen, xy)
                for q in range(n):
                    _back_project(
                        cam, focal, half, xy[q, 0], xy[q, 1], depth[i, a + 1 + q], path, k
                    )
                    k += 1
                c, r = xy[n - 1, 0], xy[n - 1, 1]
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
        resample_into(path, k, out, i, arc, spacing)
