"""The compiled 2D re-tracing of strands along the input's direction field (numba; the
method is `service.reconstruct.fit`'s, step 3). Pixels as in `camera_kernels`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hairnet.polyline import resample_into

from . import field_kernels as fk
from .camera_kernels import back_project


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
        (`field_kernels.screened_path`, this weight on staying), so turning a step does
        not carry every later point sideways; passes : how often the field is read again
        along the solved path and the path solved again
    shorten : a strand that leaves the region ends there; False: its rest keeps the
        network's shape, moved by the change and faded out as a hidden rest is
    writes out : (m, p, 3) float32 fitted strands (only where traced); traced : (m,) bool
    """
    m, p = depth.shape
    path = np.empty((p + max_extra + 1, 3))
    steps = np.empty((p, 2))
    units = np.empty((p, 2))  # the predicted steps' unit 2D directions and lengths
    lengths = np.empty(p)
    xy = np.empty((p, 2))
    arc = np.empty(p + max_extra + 1)
    seg3 = np.empty(p)
    spacing = np.empty(p)
    cp, inv, dp = np.empty(p), np.empty(p), np.empty(p)  # the screened solves'
    fk.screened_factors(screen, p, cp, inv)
    for i in range(m):
        traced[i] = False
        a, v = -1, -1
        for j in range(p):
            if visible[i, j]:
                if v < 0:
                    v = j
                if fk.in_hair(hair, px[i, j, 0], px[i, j, 1]):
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
                uc, ur = (sc / step, sr / step) if step > 1e-6 else (0.0, 0.0)
                rc, rr = pc * 0.5 + uc, pr * 0.5 + ur
                # where the field is read: the traced point, or the predicted one when
                # screened (the solve below then keeps the path near the prediction)
                bc, br = c, r
                if screen > 0.0:
                    bc, br = float(px[i, j, 0]), float(px[i, j, 1])
                if top[i, j + 1] or step <= 1e-6:
                    tc, tr = fk.field_at(cos_phi, sin_phi, bc, br, rc, rr)  # midpoint rule
                    tc, tr = fk.field_at(
                        cos_phi, sin_phi, bc + 0.5 * step * tc, br + 0.5 * step * tr, tc, tr
                    )
                    if step > 1e-6:
                        tc, tr = fk.within(uc, ur, tc, tr, cos_dev, sin_dev)
                else:  # under the top layer: the picture shows another strand's flow
                    tc, tr = uc, ur
                nc, nr = c + step * tc, r + step * tr
                if screen > 0.0:
                    nc, nr = float(px[i, j + 1, 0]), float(px[i, j + 1, 1])
                if not fk.in_hair(hair, nc, nr):
                    if not shorten:
                        hidden_from = j + 1
                    break  # the region ends: so does the strand (or its traced part)
                c, r, pc, pr = nc, nr, tc, tr
                steps[n, 0], steps[n, 1] = step * tc, step * tr
                units[n, 0], units[n, 1], lengths[n] = uc, ur, step
                n += 1
                if screen <= 0.0:
                    back_project(cam, focal, half, c, r, depth[i, j + 1], path, k)
                    k += 1
                steps2d += step
                j += 1
            if screen > 0.0 and n > 0:
                fk.screened_path(
                    px[i], top[i], a, n, steps, units, lengths, cos_phi, sin_phi, cos_dev,
                    sin_dev, screen, passes, xy, cp, inv, dp,
                )  # fmt: skip
                for q in range(n):
                    back_project(cam, focal, half, xy[q, 0], xy[q, 1], depth[i, a + 1 + q], path, k)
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
                    tc, tr = fk.field_at(cos_phi, sin_phi, c, r, pc, pr)
                    tc, tr = fk.field_at(
                        cos_phi, sin_phi, c + 0.5 * step * tc, r + 0.5 * step * tr, tc, tr
                    )
                    nc, nr = c + step * tc, r + step * tr
                    if not fk.in_hair(hair, nc, nr):
                        break
                    if fk.in_hair(covered, nc + 2.0 * tc, nr + 2.0 * tr):  # 2 px ahead
                        break  # other strands cover it: this one ends where it ends
                    back_project(cam, focal, half, nc, nr, d_end, path, k)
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
