"""Per-photo naive-Bayes likelihoods of hair, for the built-in hair mask (`default_mask`).

Two features, each a histogram cell index per analysis pixel: colour (`colour_index`, a
Lab histogram) and orientation texture (`texture_index`, structure-tensor coherence ×
energy). `FeatureLikelihood` learns p(cell | hair) and p(cell | not hair) from samples of
the photo itself and gives their log ratio per pixel.
"""

from __future__ import annotations

import cv2
import numpy as np


def colour_index(rgb: np.ndarray, bins: int) -> np.ndarray:
    """(…, 3) uint8 RGB → (…,) int32 index of a bins³ Lab histogram cell."""
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    q = (lab.astype(np.int32) * bins) >> 8
    return (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]


def texture_index(grey: np.ndarray, bins: int, sigma: float) -> np.ndarray:
    """(N, N) int32 index of a bins² histogram cell of the local orientation texture.

    Axes: the structure tensor's coherence ((λ1 − λ2) / (λ1 + λ2), 0 isotropic … 1 one
    direction) and its log energy (log(1 + λ1 + λ2), scaled to the image's own
    maximum). Hair is strongly oriented *and* textured; skin is smooth, flat backdrops
    have no energy, most clothes are less oriented.

    grey : (N, N) uint8; sigma : tensor window, px
    """
    g = grey.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), sigma)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), sigma)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), sigma)
    trace = jxx + jyy
    coh = np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy) / np.maximum(trace, 1e-6)
    energy = np.log1p(trace)
    top = max(float(cv2.minMaxLoc(energy)[1]), 1e-6)  # the window already smooths it
    qc = np.clip((coh * bins).astype(np.int32), 0, bins - 1)
    qe = np.clip((energy * (bins / top)).astype(np.int32), 0, bins - 1)
    return qc * bins + qe


def _density(values: np.ndarray, bins: int, dims: int, blur: float) -> np.ndarray:
    """(bins**dims,) float32 normalised histogram of cell indices `values`, Gaussian-smoothed
    over `blur` cells on every axis (so that unseen but close values get mass)."""
    shape = (bins,) * dims
    h = np.bincount(values, minlength=bins**dims).astype(np.float32).reshape(shape)
    if blur > 0:
        c = np.arange(bins, dtype=np.float32)
        g = np.exp(-0.5 * ((c[:, None] - c[None, :]) / blur) ** 2)
        for _ in range(dims):  # blur the first axis, then rotate the axes
            h = np.moveaxis((g @ h.reshape(bins, -1)).reshape(shape), 0, -1)
    total = float(h.sum())
    return (h / total).reshape(-1).astype(np.float32) if total > 0 else h.reshape(-1)


class FeatureLikelihood:
    """Hair vs not-hair likelihoods of one feature (colour or texture cell indices)."""

    def __init__(self, idx: np.ndarray, bins: int, dims: int, blur: float) -> None:
        self.idx, self.bins, self.dims, self.blur = idx, bins, dims, blur

    def fit(self, hair: np.ndarray, others: list[np.ndarray]) -> None:
        """hair : (N, N) bool hair samples; others : (N, N) bool samples of each kind of
        not-hair (skin, backdrop, clothes). Each not-hair sample first drops the pixels
        whose value the hair density explains better than the sample's own: a lock over
        the cheek, or long hair over the chest, is not taken as skin or clothes. (A
        stricter rule fails the other way: where long hair covers most of the chest, the
        clothes sample *is* mostly hair and would keep it.)"""
        b, dims, blur = self.bins, self.dims, self.blur
        self.hair = _density(self.idx[hair], b, dims, blur)
        kept = []
        for w in others:
            v = self.idx[w]
            if v.size < 16:
                continue
            own = _density(v, b, dims, blur)
            v = v[self.hair[v] <= own[v]]
            if v.size >= 16:
                kept.append(_density(v, b, dims, blur))
        n = self.hair.size
        self.other = np.mean(kept, axis=0) if kept else np.full(n, 1.0 / n, np.float32)

    def log_ratio(self, clip: float) -> np.ndarray:
        """(N, N) float32 log p(value | hair) − log p(value | not hair), clipped."""
        eps = np.float32(1e-3 / self.hair.size)
        lr = np.log(self.hair + eps) - np.log(self.other + eps)
        return np.clip(lr, -clip, clip).astype(np.float32)[self.idx]
