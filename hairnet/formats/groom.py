"""Groom attributes: the per-strand and per-point data engines read next to the points.

Names follow Unreal Engine's Alembic groom schema (also read by Houdini's and MetaHuman's
groom tools), so that a file converted to Alembic imports as a groom with its attributes:

- `groom_id` (per strand, int): the strand index 0 … n − 1, the same in every format of
  one answer;
- `groom_root_uv` (per strand, float2): scalp (u, v) of the root (SPEC §2): u grows with
  +x, v from the back (−z) to the front (+z), both in (0, 1);
- `groom_guide` (per strand, int 0/1): 1 for a strand decoded at the network's own 32×32
  grid (a guide), 0 for one interpolated from the upsampled features;
- `groom_width` (per point, float, metres): the strand's diameter, a linear taper from
  the root's width to the tip's;
- `groom_color` (per strand or per point, float3 linear RGB): optional.

How each format stores them is in docs/GROOM.md (USD: primvars of the BasisCurves; glTF:
`_`-prefixed vertex attributes of the LINES primitive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._strands import point_fraction

__all__ = ["ROOT_WIDTH", "TIP_WIDTH", "Groom", "taper"]

# A human hair is 17–180 µm thick; 0.1 mm at the root tapering to 0.02 mm reads as hair
# in renderers without looking like wire at 1K strands.
ROOT_WIDTH = 1e-4  # metres
TIP_WIDTH = 2e-5  # metres
VERSION = (1, 4)  # groom_version_major/minor of Unreal's Alembic groom schema


@dataclass(frozen=True)
class Groom:
    """Per-strand attributes of one hairstyle (per-point widths come from `taper`).

    root_uv : (n, 2) float32, scalp (u, v) in [0, 1], SPEC §2
    guide : (n,) bool, True for strands decoded at the network's 32×32 grid
    colors : None, or (n, 3) per strand or (n, p, 3) per point, linear RGB in [0, 1]
    """

    root_uv: np.ndarray
    guide: np.ndarray
    colors: np.ndarray | None = None

    @classmethod
    def of(cls, root_uv, guide, colors=None) -> Groom:
        """Normalised and checked: float32 (n, 2) uv in [0, 1], bool (n,) guide."""
        uv = np.ascontiguousarray(root_uv, np.float32)
        g = np.ascontiguousarray(guide, bool)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise ValueError(f"root_uv must be (n, 2), got {uv.shape}")
        if g.shape != (len(uv),):
            raise ValueError(f"guide must be ({len(uv)},), got {g.shape}")
        if not (np.isfinite(uv).all() and uv.min(initial=0) >= 0 and uv.max(initial=0) <= 1):
            raise ValueError("root_uv must be finite and within [0, 1]")
        c = None
        if colors is not None:
            c = np.ascontiguousarray(colors, np.float32)
            if c.ndim not in (2, 3) or c.shape[0] != len(uv) or c.shape[-1] != 3:
                raise ValueError(
                    f"colors must be (n, 3) or (n, p, 3) for n={len(uv)}, got {c.shape}"
                )
            if not np.isfinite(c).all():
                raise ValueError("colors contain NaN or infinite values")
            c = np.clip(c, 0.0, 1.0)
        return cls(uv, g, c)

    @property
    def count(self) -> int:
        return len(self.root_uv)

    def check(self, n: int, p: int | None = None) -> None:
        """Raise ValueError unless this groom belongs to n strands (of p points each)."""
        if self.count != n:
            raise ValueError(f"groom attributes are for {self.count} strands, strands has {n}")
        if self.colors is not None and self.colors.ndim == 3 and self.colors.shape[1] != p:
            raise ValueError(f"per-point colors have {self.colors.shape[1]} points, strands {p}")


def taper(counts: np.ndarray, root_width: float = ROOT_WIDTH, tip_width: float = TIP_WIDTH):
    """Per-point strand diameter, linear from root to tip.

    counts : (n,) int, points per strand
    root_width, tip_width : metres, finite and ≥ 0
    returns : (sum counts,) float32, metres
    """
    if not (np.isfinite([root_width, tip_width]).all() and min(root_width, tip_width) >= 0):
        raise ValueError("root_width and tip_width must be finite and non-negative")
    t = point_fraction(counts)
    return (root_width + (tip_width - root_width) * t).astype(np.float32)
