"""Strand maths (SPEC §3): arc-length resampling, curvature, smoothing, parallel frames.

A batch of strands is `(n, p, 3)` float, metres, root first. The training target and the
network output have p = 100.
"""

from __future__ import annotations

import cv2
import numpy as np

from .model_folder import POINTS


def _norm(v: np.ndarray) -> np.ndarray:
    """|v| along the last axis (einsum: a few times faster than np.linalg.norm for (n, p, 3))."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def segment_lengths(strands: np.ndarray) -> np.ndarray:
    """(n, p − 1) float: length of each segment, metres."""
    return _norm(np.diff(strands, axis=-2))


def lengths(strands: np.ndarray) -> np.ndarray:
    """(n,) float: arc length of each strand, metres."""
    return segment_lengths(strands).sum(axis=-1)


def resample(strands: np.ndarray, points: int = POINTS) -> np.ndarray:
    """Resample every strand to `points` points evenly spaced by arc length.

    Vectorised over strands: each output sample finds its segment with a per-strand
    cumulative-length search.

    strands : (n, p, 3) float, metres
    returns : (n, points, 3) float64, metres; the root and the tip are kept exactly
    """
    s = np.asarray(strands, np.float64)
    n, p, _ = s.shape
    seg = segment_lengths(s)  # (n, p-1)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seg, axis=1)], axis=1)  # (n, p)
    total = np.maximum(cum[:, -1:], 1e-12)
    frac = cum / total  # (n, p), 0 … 1 along each strand
    target = np.broadcast_to(np.linspace(0.0, 1.0, points), (n, points))
    # one searchsorted for all strands: shift strand k's values into [2k, 2k + 1]
    shift = 2.0 * np.arange(n)[:, None]
    flat = np.searchsorted((frac + shift).ravel(), (target + shift).ravel(), side="right")
    idx = np.clip(flat.reshape(n, points) - 1 - np.arange(n)[:, None] * p, 0, p - 2)
    target = target * total
    rows = np.arange(n)[:, None]
    c0, c1 = cum[rows, idx], cum[rows, idx + 1]
    w = np.where(c1 > c0, (target - c0) / np.maximum(c1 - c0, 1e-12), 0.0)[..., None]
    out = s[rows, idx] * (1.0 - w) + s[rows, idx + 1] * w
    out[:, 0], out[:, -1] = s[:, 0], s[:, -1]
    return out


def curvature(strands: np.ndarray) -> np.ndarray:
    """SPEC §3 curvature c_i = |2 p_i − p_{i−1} − p_{i+1}|, 0 at both ends.

    strands : (..., p, 3) float, metres
    returns : (..., p) same float dtype, metres
    """
    s = np.asarray(strands)
    c = np.zeros(s.shape[:-1], s.dtype)
    c[..., 1:-1] = _norm(2 * s[..., 1:-1, :] - s[..., :-2, :] - s[..., 2:, :])
    return c


def smooth(strands: np.ndarray, sigma: float, keep_root: bool = True) -> np.ndarray:
    """Gaussian smoothing along each strand (paper §3.4), with point-reflected ends.

    Point reflection (2·p_end − p_mirror) keeps each end's tangent, so a smoothed strand
    neither shrinks toward its middle nor bends at the tip. One OpenCV filter over the
    strands as an image of n rows.

    strands : (n, p, 3) float, metres
    sigma : standard deviation in points (0 returns a copy)
    returns : (n, p, 3) float32, metres; the root is pinned when keep_root
    """
    s = np.ascontiguousarray(strands, np.float32)
    radius = int(np.ceil(3 * sigma))
    if sigma <= 0 or s.shape[1] < 2:
        return s.copy()
    radius = min(radius, s.shape[1] - 1)
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k = (k / k.sum()).astype(np.float32)[None, :]
    padded = np.concatenate(
        [2 * s[:, :1] - s[:, radius:0:-1], s, 2 * s[:, -1:] - s[:, -2 : -radius - 2 : -1]], axis=1
    )  # (n, p + 2r, 3): an image of n rows with 3 channels
    out = cv2.filter2D(padded, -1, k, borderType=cv2.BORDER_CONSTANT)[:, radius:-radius]
    out = np.ascontiguousarray(out)
    if keep_root:
        out[:, 0] = s[:, 0]
    return out


def tangents(strands: np.ndarray) -> np.ndarray:
    """(n, p, 3) unit tangents by central differences (one-sided at the ends)."""
    t = np.gradient(np.asarray(strands, np.float64), axis=1)
    return t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)


def parallel_frames(strands: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotation-minimising frames along each strand (double reflection, Wang et al. 2008).

    strands : (n, p, 3) float, metres
    returns : tangent, normal, binormal, each (n, p, 3) float64 unit vectors
    """
    t = tangents(strands)
    n_, p, _ = t.shape
    # a first normal perpendicular to the root tangent
    helper = np.where(np.abs(t[:, :1, 1:2]) < 0.9, [[[0.0, 1.0, 0.0]]], [[[1.0, 0.0, 0.0]]])
    r = np.cross(t[:, 0], helper[:, 0])
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    normals = np.empty_like(t)
    normals[:, 0] = r
    x = np.asarray(strands, np.float64)
    for i in range(p - 1):
        v1 = x[:, i + 1] - x[:, i]
        c1 = np.maximum((v1 * v1).sum(-1, keepdims=True), 1e-18)
        r_l = r - 2 / c1 * (v1 * r).sum(-1, keepdims=True) * v1
        t_l = t[:, i] - 2 / c1 * (v1 * t[:, i]).sum(-1, keepdims=True) * v1
        v2 = t[:, i + 1] - t_l
        c2 = np.maximum((v2 * v2).sum(-1, keepdims=True), 1e-18)
        r = r_l - 2 / c2 * (v2 * r_l).sum(-1, keepdims=True) * v2
        normals[:, i + 1] = r
    return t, normals, np.cross(t, normals)


def mirror_x(strands: np.ndarray) -> np.ndarray:
    """Mirror strands through the plane x = 0 (the bust is symmetric)."""
    out = np.array(strands, copy=True)
    out[..., 0] *= -1
    return out


def mirror_maps(positions: np.ndarray, curvatures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The strand decoder's maps of a hairstyle mirrored through x = 0: the grid's columns
    reversed (u → 1 − u: the scalp grid is symmetric) and x negated; curvature, a
    magnitude, only moves with its strand.

    positions : (N, 3·POINTS, H, W) root-relative metres, row 3j + axis holds point j
    curvatures : (N, POINTS, H, W)
    returns : new arrays, same shapes
    """
    p = positions[..., ::-1].copy()
    p[:, 0::3] *= -1
    return p, curvatures[..., ::-1].copy()
