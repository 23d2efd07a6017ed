"""Pillow's colour modes → (H, W, 3) uint8 RGB (`to_rgb`), alpha composited over white.

Greyscale, palette, 16-bit, CMYK become RGB; an alpha channel is composited over white (a
cut-out portrait then shows a plain background). 16-bit samples and alpha are converted in
row bands of `BAND_PIXELS` with integer arithmetic: no full-size float copy (a 40 MP RGBA
PNG once took gigabytes and seconds that way).
"""

from __future__ import annotations

import numpy as np

BAND_PIXELS = 1 << 18  # pixels converted at once: temporaries stay a few MB


def _bands(height: int, width: int):
    step = max(1, BAND_PIXELS // max(width, 1))
    for r0 in range(0, height, step):
        yield slice(r0, min(r0 + step, height))


def grey16_to_rgb(a: np.ndarray, hi: int) -> np.ndarray:
    """(H, W) integer samples of full scale `hi` → (H, W, 3) uint8, round(a × 255 / hi),
    in row bands with integer arithmetic (no full-size float copy)."""
    h, w = a.shape
    out = np.empty((h, w, 3), np.uint8)
    for rows in _bands(h, w):
        band = np.clip(a[rows], 0, hi).astype(np.uint32)  # × 255 < 2³² for hi ≤ 65535
        band *= 255
        band += hi // 2
        band //= hi
        out[rows] = band.astype(np.uint8)[..., None]
    return out


def over_white(rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(H, W, 4) uint8 → RGB composited over white, round(c·a/255 + 255·(1 − a/255)), and
    the alpha (None when opaque), in row bands with integer arithmetic."""
    h, w = rgba.shape[:2]
    alpha = np.ascontiguousarray(rgba[..., 3])
    if alpha.min() == 255:
        return np.ascontiguousarray(rgba[..., :3]), None
    out = np.empty((h, w, 3), np.uint8)
    for rows in _bands(h, w):  # c·a + 255·(255 − a) + 127 ≤ 65152: uint16 holds it
        a = alpha[rows, :, None].astype(np.uint16)
        c = rgba[rows, :, :3].astype(np.uint16)
        c *= a
        a = 255 - a
        a *= 255
        c += a
        c += 127
        c //= 255
        out[rows] = c
    return out, alpha


def to_rgb(im) -> tuple[np.ndarray, np.ndarray | None]:
    """A decoded Pillow image → (H, W, 3) uint8 RGB and the (H, W) uint8 alpha, if any."""
    mode = im.mode
    if mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
        mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        a = np.asarray(im)
        if mode == "F":
            a = np.nan_to_num(a, nan=0.0, posinf=65535.0, neginf=0.0)
        hi = 65535 if mode.startswith("I;16") or float(a.max()) > 255 else 255
        return grey16_to_rgb(a, hi), None
    if mode == "1":
        im = im.convert("L")
        mode = "L"
    if mode == "L":
        grey = np.asarray(im, np.uint8)
        return np.repeat(grey[..., None], 3, axis=2), None
    if mode in ("LA", "La", "RGBA", "RGBa", "PA"):
        if mode != "RGBA":
            im = im.convert("RGBA")
        return over_white(np.asarray(im, np.uint8))
    if mode != "RGB":
        im = im.convert("RGB")
    return np.asarray(im, np.uint8).copy(), None
