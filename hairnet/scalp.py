"""The scalp grid of SPEC §2: a (u, v) map from the unit square onto the cranium.

u grows with +x, v grows from the back (−z) to the front (+z). Cell (i, j) of an H×W grid
has its centre at u = (j + 0.5) / W, v = (i + 0.5) / H: the same half-pixel convention as
bilinear upsampling without aligned corners, so upsampled strand features land on the
roots that `grid_roots(H, W)` returns.

The map: the square is stretched onto the unit disc (elliptical grid mapping), the disc's
radius becomes the polar angle from the top of the head, reaching the hairline at the
front, above the ears at the sides and the nape at the back, and that direction is
scaled onto the cranium ellipsoid. Cells whose root falls on the face, the neck or an ear
are masked off.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bust import Bust
from .model_folder import GRID

# polar angle (degrees from +y) of the scalp's edge: front hairline, sides, nape
EDGE_FRONT_DEG = 62.0
EDGE_SIDE_DEG = 101.0
EDGE_BACK_DEG = 138.0
ROOT_LIFT = 0.0005  # metres


def uv_to_direction(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions from the cranium centre for scalp coordinates.

    u, v : (...,) float in [0, 1]
    returns : (..., 3) float64 unit vectors, SPEC frame
    """
    s, t = 2.0 * np.asarray(u, np.float64) - 1.0, 2.0 * np.asarray(v, np.float64) - 1.0
    # square → disc (elliptical grid mapping): x ← s, z ← t
    dx = s * np.sqrt(1.0 - t * t / 2.0)
    dz = t * np.sqrt(1.0 - s * s / 2.0)
    rho = np.hypot(dx, dz)
    sin_a = np.where(rho > 1e-12, dz / np.maximum(rho, 1e-12), 0.0)  # +1 front, −1 back
    cos_a = np.where(rho > 1e-12, dx / np.maximum(rho, 1e-12), 1.0)
    front, back = np.clip(sin_a, 0, None), np.clip(-sin_a, 0, None)
    edge = (
        EDGE_SIDE_DEG
        + (EDGE_FRONT_DEG - EDGE_SIDE_DEG) * front
        + (EDGE_BACK_DEG - EDGE_SIDE_DEG) * back
    )
    theta = np.radians(rho * edge)
    return np.stack([np.sin(theta) * cos_a, np.cos(theta), np.sin(theta) * sin_a], axis=-1)


def cell_centres(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) of the cell centres of an h×w grid, each (h, w) float64; row i is v."""
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    uu, vv = np.meshgrid(u, v)
    return uu, vv


@dataclass(frozen=True)
class Scalp:
    """Roots on an h×w scalp grid.

    roots : (h, w, 3) float32, metres
    normals : (h, w, 3) float32, unit outward normals of the cranium
    mask : (h, w) bool, hair-bearing cells
    """

    roots: np.ndarray
    normals: np.ndarray
    mask: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape

    def save(self, path: str | Path) -> None:
        np.savez(path, roots=self.roots, normals=self.normals, mask=self.mask)

    @classmethod
    def load(cls, path: str | Path) -> Scalp:
        with np.load(path) as f:
            return cls(f["roots"], f["normals"], f["mask"].astype(bool))


def roots_at(u: np.ndarray, v: np.ndarray, bust: Bust) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root positions, normals and validity at arbitrary scalp coordinates.

    u, v : (...,) float in [0, 1]
    returns : roots (..., 3) float64 metres; normals (..., 3) float64; valid (...,) bool
    """
    cranium = bust.part("cranium")
    # 0.5 mm above the surface, so that a root never counts as inside the bust
    roots = cranium[:3] + uv_to_direction(u, v) * (cranium[3:] + ROOT_LIFT)
    normals = bust.surface_normal(roots, "cranium")
    others = [k for k, n in enumerate(bust.names) if n != "cranium"]
    r = bust.normalized_radius(roots)[..., others]
    on_body = (r < 1.02).any(axis=-1)  # root covered by the face or neck
    # ears: the low middle of each side carries no hair
    ear = (
        (np.abs(roots[..., 0]) > 0.072)
        & (roots[..., 1] < 1.775)
        & (np.abs(roots[..., 2] - cranium[2] + 0.005) < 0.04)
    )
    return roots, normals, ~on_body & ~ear


def grid_scalp(h: int = GRID, w: int = GRID, bust: Bust | None = None) -> Scalp:
    """The scalp sampled at the cell centres of an h×w grid (SPEC §2; 32×32 for training)."""
    bust = bust or Bust()
    uu, vv = cell_centres(h, w)
    roots, normals, valid = roots_at(uu, vv, bust)
    return Scalp(roots.astype(np.float32), normals.astype(np.float32), valid)


def mirror_grid(a: np.ndarray) -> np.ndarray:
    """Mirror a per-cell grid array x → −x, i.e. u → 1 − u (the grid's column axis).

    a : (h, w, ...) array
    returns : (h, w, ...) array with columns reversed
    """
    return a[:, ::-1]
