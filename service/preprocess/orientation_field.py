"""Dense undirected 2D hair orientation by a bank of oriented (Gabor) filters.

The bank holds `n_orientations` complex Gabor filters (a Gaussian envelope, σ_along the
strand and σ_across it, times a carrier of `wavelength` px across the strand). They are
applied in the frequency domain on the hair's bounding box: one forward DFT of the box, then
per orientation one product with the filter's one-sided (analytic) Gaussian spectrum and one
inverse DFT. The squared magnitude is the phase-invariant orientation energy E_k(x), so thin
bright and dark strands and their edges respond alike.

Few orientations, then the peak interpolated: at each pixel the K sampled energies E(φ_k)
are fitted with their first circular harmonic, whose peak φ = ½·arg Σ_k E_k e^{2iφ_k} is
exact for a cos²-like response and unbiased for any response symmetric about the true
direction; on strand textures 12 filters reach the median error of 32, 8 fall clearly
behind. The confidence is that harmonic's share of the energy, |Σ E_k e^{2iφ_k}| / Σ E_k:
high on clean strands, low on noise (both measured: docs/BENCHMARKS.md, "Figures moved out
of the code"). As in the official HairNet tool the estimate can be repeated (`passes`):
pass n + 1 filters the peak-energy map of pass n, a cleaner line drawing of the strands
(it helps on noisy photos, and costs a full pass). Pixels below `min_confidence` then take
the confidence-weighted direction of their neighbourhood
(`hairnet.orientation.smooth_directions`), the others a light smoothing.

Angles here are φ of SPEC §5: radians in [0, π), counter-clockwise from image +x with image
y pointing *up* (`hairnet.orientation.direction_angle` of an image-space vector).

Cost: one complex inverse DFT per orientation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from hairnet.orientation import smooth_directions


@dataclass(frozen=True)
class FilterBank:
    """n_orientations : filters over [0, π); wavelength : carrier period across the strand,
    px; sigma_along / sigma_across : Gaussian envelope, px; passes : estimation passes."""

    n_orientations: int = 12
    wavelength: float = 4.0
    sigma_along: float = 4.0
    sigma_across: float = 1.8
    passes: int = 1

    @property
    def angles(self) -> np.ndarray:
        """(K,) float64 strand angles φ_k of the filters, radians."""
        return np.arange(self.n_orientations) * (math.pi / self.n_orientations)


@lru_cache(maxsize=16)
def _spectra(bank: FilterBank, height: int, width: int) -> np.ndarray:
    """(K, H, W, 2) float32 one-sided Gaussian spectra of the bank (cv2 complex layout).

    Filter k selects frequencies across strands of angle φ_k: in image coordinates (y down)
    the strand direction is t = (cos φ, −sin φ) and the carrier runs along n ⊥ t.
    """
    fy = np.fft.fftfreq(height)[:, None] * 2 * math.pi  # radians / px
    fx = np.fft.fftfreq(width)[None, :] * 2 * math.pi
    w0 = 2 * math.pi / bank.wavelength
    out = np.zeros((bank.n_orientations, height, width, 2), np.float32)
    for k, phi in enumerate(bank.angles):
        tx, ty = math.cos(phi), -math.sin(phi)
        nx, ny = -ty, tx
        along = fx * tx + fy * ty
        across = fx * nx + fy * ny
        g = np.exp(
            -0.5 * ((across - w0) * bank.sigma_across) ** 2 - 0.5 * (along * bank.sigma_along) ** 2
        )
        out[k, :, :, 0] = g  # real spectrum, one lobe only → analytic (complex) filter
    return out


def _normalise(grey: np.ndarray, sigma: float) -> np.ndarray:
    """Local contrast normalisation: (I − local mean) / local std, float32."""
    mean = cv2.GaussianBlur(grey, (0, 0), sigma)
    d = grey - mean
    std = np.sqrt(cv2.GaussianBlur(d * d, (0, 0), sigma)) + 1e-3
    return (d / std).astype(np.float32)


def bank_pass(image: np.ndarray, bank: FilterBank) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pass of the bank over an image.

    The energies E_k = |complex Gabor response|² are sampled at the K filter angles; the
    orientation is the peak of the first circular harmonic fitted to E(φ) — with uniform
    samples that is φ = ½·arg Σ_k E_k·e^{2iφ_k} — and the confidence is that harmonic's
    amplitude relative to the mean energy, |Σ E_k e^{2iφ_k}| / Σ E_k ∈ [0, 1]. The energies
    are accumulated filter by filter, never stored as a (K, H, W) stack.

    image : (H, W) float32
    returns : phi (H, W) float32 radians in [0, π); confidence (H, W) float32 in [0, 1];
              peak (H, W) float32, the largest energy over the bank (input of a next pass)
    """
    h, w = image.shape
    pad = int(math.ceil(3 * max(bank.sigma_along, bank.sigma_across)))
    ph, pw = cv2.getOptimalDFTSize(h + 2 * pad), cv2.getOptimalDFTSize(w + 2 * pad)
    padded = cv2.copyMakeBorder(
        image.astype(np.float32), pad, ph - h - pad, pad, pw - w - pad, cv2.BORDER_REFLECT_101
    )
    spec = cv2.dft(padded, flags=cv2.DFT_COMPLEX_OUTPUT)
    spectra = _spectra(bank, ph, pw)
    c_acc = np.zeros((ph, pw), np.float32)
    s_acc = np.zeros((ph, pw), np.float32)
    total = np.zeros((ph, pw), np.float32)
    peak = np.zeros((ph, pw), np.float32)
    for k, phi_k in enumerate(bank.angles):
        re, im = cv2.split(cv2.idft(cv2.mulSpectrums(spec, spectra[k], 0), flags=cv2.DFT_SCALE))
        e = cv2.add(cv2.multiply(re, re), cv2.multiply(im, im))
        cv2.scaleAdd(e, math.cos(2 * phi_k), c_acc, c_acc)
        cv2.scaleAdd(e, math.sin(2 * phi_k), s_acc, s_acc)
        cv2.add(total, e, total)
        cv2.max(peak, e, peak)
    sl = (slice(pad, pad + h), slice(pad, pad + w))
    c_acc, s_acc, total, peak = c_acc[sl], s_acc[sl], total[sl], peak[sl]
    phi = np.mod(0.5 * np.arctan2(s_acc, c_acc), math.pi).astype(np.float32)
    conf = (np.hypot(c_acc, s_acc) / np.maximum(total, 1e-12)).astype(np.float32)
    return phi, np.clip(conf, 0.0, 1.0), np.ascontiguousarray(peak)


@dataclass(frozen=True)
class OrientationField:
    """phi : (H, W) float32 radians [0, π), diffused into weak pixels of the region;
    confidence : (H, W) float32 [0, 1] (0 outside the region); raw_phi : before diffusion."""

    phi: np.ndarray
    confidence: np.ndarray
    raw_phi: np.ndarray


def estimate_orientation(
    grey: np.ndarray,
    region: np.ndarray,
    bank: FilterBank | None = None,
    min_confidence: float = 0.35,
    smooth_sigma: float = 1.0,
    fill_sigma: float = 6.0,
    boundary_px: float = 0.0,
) -> OrientationField:
    """Dense orientation over a region (the hair) of a grey image.

    grey : (H, W) uint8 or float, any range
    region : (H, W) bool, where the field is wanted (filtering runs on its bounding box,
             grown by the filter support)
    bank : FilterBank
    min_confidence : pixels below take the diffused direction of their neighbourhood
    smooth_sigma, fill_sigma : px, Gaussian sigmas of the light smoothing of confident
             pixels and of the diffusion into weak ones
    boundary_px : confidence ramps from 0 at the region's outline to full at this depth
             (0: off), so directions near the outline come from the interior
    returns : OrientationField (zeros outside the region)
    """
    bank = bank or FilterBank()
    h, w = grey.shape
    phi_full = np.zeros((h, w), np.float32)
    conf_full = np.zeros((h, w), np.float32)
    raw_full = np.zeros((h, w), np.float32)
    if not region.any():
        return OrientationField(phi_full, conf_full, raw_full)
    bx, by, bw, bh = cv2.boundingRect(region.astype(np.uint8))
    margin = int(math.ceil(2 * bank.wavelength + 2 * bank.sigma_along))
    y0, y1 = max(0, by - margin), min(h, by + bh + margin)
    x0, x1 = max(0, bx - margin), min(w, bx + bw + margin)
    box = np.asarray(grey, np.float32)[y0:y1, x0:x1]
    reg = region[y0:y1, x0:x1]

    img = _normalise(box, 2.0 * bank.wavelength)
    phi = conf = None
    for i in range(max(1, bank.passes)):
        phi, conf, peak = bank_pass(img, bank)
        if i + 1 < bank.passes:
            img = _normalise(np.sqrt(peak), 2.0 * bank.wavelength)

    if boundary_px > 0:
        # the region's own outline (hairline, silhouette) is a strong edge the filters
        # follow; trust pixels less the closer they are to it, so the interior fills them
        dist = cv2.distanceTransform(reg.astype(np.uint8), cv2.DIST_L2, 3)
        conf = conf * np.clip(dist / boundary_px, 0.0, 1.0)
    weight = np.where(reg, conf * conf, 0.0).astype(np.float32)
    smoothed = smooth_directions(phi, weight, smooth_sigma)
    filled = smooth_directions(phi, weight, fill_sigma)
    out = np.where(conf >= min_confidence, smoothed, filled)
    sl = (slice(y0, y1), slice(x0, x1))
    phi_full[sl] = np.where(reg, out, 0.0)
    conf_full[sl] = np.where(reg, conf, 0.0)
    raw_full[sl] = np.where(reg, phi, 0.0)
    return OrientationField(phi_full, conf_full, raw_full)


def downsample_field(
    phi: np.ndarray, weight: np.ndarray, size: int, fill_sigma: float = 3.0
) -> np.ndarray:
    """Average an undirected field onto a coarser square grid (doubled-angle vectors).

    phi : (H, W) float radians; weight : (H, W) float ≥ 0 (e.g. hair × confidence)
    size : target side, px (area averaging, so H = W = a multiple of size is exact)
    returns : (size, size) float32 radians in [0, π); cells with no weight take their
              neighbourhood's direction (Gaussian `fill_sigma` cells)
    """
    w = np.asarray(weight, np.float32)
    c_full = np.zeros(w.shape, np.float32)
    s_full = np.zeros(w.shape, np.float32)
    bx, by, bw, bh = cv2.boundingRect((w > 0).astype(np.uint8))
    if bw:  # cos/sin only on the weighted box
        sl = (slice(by, by + bh), slice(bx, bx + bw))
        two = 2.0 * np.asarray(phi, np.float32)[sl]
        c_full[sl] = w[sl] * np.cos(two)
        s_full[sl] = w[sl] * np.sin(two)
    area = cv2.INTER_AREA
    c = cv2.resize(c_full, (size, size), interpolation=area)
    s = cv2.resize(s_full, (size, size), interpolation=area)
    out = np.mod(0.5 * np.arctan2(s, c), math.pi).astype(np.float32)
    mag = np.hypot(c, s)
    weak = mag < 1e-3 * max(float(mag.max()), 1e-12)
    if weak.any():
        filled = smooth_directions(out, mag, fill_sigma)
        out = np.where(weak, filled, out).astype(np.float32)
    return out
