"""The curl detail's geometry, compiled (numba, `nogil`): rotation-minimising frames along
a strand and the helix added around them (`service.reconstruct.refine_kernels` calls them
once per strand that lacks curvature)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _cos_sin(x):
    """cos x, sin x for 0 ≤ x ≤ π/2 by Taylor polynomials (error < 1e-7), so that loops
    over points vectorise (numba's math.cos does not without Intel's SVML)."""
    x2 = x * x
    c = 1.0 + x2 * (-1 / 2 + x2 * (1 / 24 + x2 * (-1 / 720 + x2 * (1 / 40320 + x2 * (
        -1 / 3628800 + x2 / 479001600)))))  # fmt: skip
    s = x * (1.0 + x2 * (-1 / 6 + x2 * (1 / 120 + x2 * (-1 / 5040 + x2 * (1 / 362880 + x2 * (
        -1 / 39916800 + x2 / 6227020800))))))  # fmt: skip
    return c, s


@njit(cache=True, fastmath=True, nogil=True)
def parallel_frames(y, t, normal, m):
    """Rotation-minimising frames by double reflection (`hairnet.strands.parallel_frames`).

    y : (3, p) float64 metres; writes t, normal : (3, p) float64 unit vectors (the
    binormal is t × normal); m : (9, p) float64 scratch
    """
    p = y.shape[1]
    for j in range(p):  # central differences, one-sided at the ends (np.gradient)
        lo, hi = max(j - 1, 0), min(j + 1, p - 1)
        t0, t1, t2 = y[0, hi] - y[0, lo], y[1, hi] - y[1, lo], y[2, hi] - y[2, lo]
        norm = 1.0 / max(math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-12)  # (hi − lo) cancels
        t[0, j], t[1, j], t[2, j] = t0 * norm, t1 * norm, t2 * norm
    # Step i reflects by the segment v, then by w = t_{i+1} − (t_i reflected by v). Both
    # depend on the strand only, so the two compose into one matrix per step, found here
    # without a loop-carried dependency:
    #   M = (I − k₂ w wᵀ)(I − k₁ v vᵀ) = I − k₁ v vᵀ − k₂ w wᵀ + k₁ k₂ (w·v) w vᵀ
    # and the serial part below is one 3×3 product per point.
    for i in range(p - 1):
        v0, v1, v2 = y[0, i + 1] - y[0, i], y[1, i + 1] - y[1, i], y[2, i + 1] - y[2, i]
        k1 = 2.0 / max(v0 * v0 + v1 * v1 + v2 * v2, 1e-18)
        ft = k1 * (v0 * t[0, i] + v1 * t[1, i] + v2 * t[2, i])
        w0 = t[0, i + 1] - t[0, i] + ft * v0
        w1 = t[1, i + 1] - t[1, i] + ft * v1
        w2 = t[2, i + 1] - t[2, i] + ft * v2
        k2 = 2.0 / max(w0 * w0 + w1 * w1 + w2 * w2, 1e-18)
        kk = k1 * k2 * (w0 * v0 + w1 * v1 + w2 * v2)
        m[0, i] = 1.0 - k1 * v0 * v0 - k2 * w0 * w0 + kk * w0 * v0
        m[1, i] = -k1 * v0 * v1 - k2 * w0 * w1 + kk * w0 * v1
        m[2, i] = -k1 * v0 * v2 - k2 * w0 * w2 + kk * w0 * v2
        m[3, i] = -k1 * v1 * v0 - k2 * w1 * w0 + kk * w1 * v0
        m[4, i] = 1.0 - k1 * v1 * v1 - k2 * w1 * w1 + kk * w1 * v1
        m[5, i] = -k1 * v1 * v2 - k2 * w1 * w2 + kk * w1 * v2
        m[6, i] = -k1 * v2 * v0 - k2 * w2 * w0 + kk * w2 * v0
        m[7, i] = -k1 * v2 * v1 - k2 * w2 * w1 + kk * w2 * v1
        m[8, i] = 1.0 - k1 * v2 * v2 - k2 * w2 * w2 + kk * w2 * v2
    # a first normal perpendicular to the root tangent
    hx, hy, hz = (0.0, 1.0, 0.0) if abs(t[1, 0]) < 0.9 else (1.0, 0.0, 0.0)
    r0 = t[1, 0] * hz - t[2, 0] * hy  # t₀ × helper
    r1 = t[2, 0] * hx - t[0, 0] * hz
    r2 = t[0, 0] * hy - t[1, 0] * hx
    norm = 1.0 / max(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), 1e-12)
    r0, r1, r2 = r0 * norm, r1 * norm, r2 * norm
    normal[0, 0], normal[1, 0], normal[2, 0] = r0, r1, r2
    for i in range(p - 1):
        r0, r1, r2 = (
            m[0, i] * r0 + m[1, i] * r1 + m[2, i] * r2,
            m[3, i] * r0 + m[4, i] * r1 + m[5, i] * r2,
            m[6, i] * r0 + m[7, i] * r1 + m[8, i] * r2,
        )
        normal[0, i + 1], normal[1, i + 1], normal[2, i + 1] = r0, r1, r2


@njit(cache=True, fastmath=True, nogil=True)
def add_helix(y, t, normal, radius, dtheta, phase, c, s):
    """y += radius · (cos θ · normal + sin θ · binormal), θ_j = phase + Σ_{i ≤ j} dθ_i.

    θ advances by rotating (cos, sin) by each dθ (one polynomial each, no libm calls).
    y, t, normal : (3, p) float64; radius, dtheta : (p,) float64; c, s : (p,) scratch
    """
    p = y.shape[1]
    for j in range(p):
        c[j], s[j] = _cos_sin(dtheta[j])
    cj, sj = math.cos(phase), math.sin(phase)
    for j in range(p):
        cj, sj = cj * c[j] - sj * s[j], sj * c[j] + cj * s[j]
        c[j], s[j] = cj, sj
    for j in range(p):
        n0, n1, n2 = normal[0, j], normal[1, j], normal[2, j]
        b0 = t[1, j] * n2 - t[2, j] * n1  # binormal = t × normal
        b1 = t[2, j] * n0 - t[0, j] * n2
        b2 = t[0, j] * n1 - t[1, j] * n0
        y[0, j] += radius[j] * (c[j] * n0 + s[j] * b0)
        y[1, j] += radius[j] * (c[j] * n1 + s[j] * b1)
        y[2, j] += radius[j] * (c[j] * n2 + s[j] * b2)
