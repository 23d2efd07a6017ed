"""Mirror averaging: an image's answer averaged with its mirror image's answer, mirrored
back (test-time augmentation by the problem's one exact symmetry).

The SPEC camera sits on the x = 0 plane and the bust and the scalp grid are symmetric in
x, so the mirrored input (`hairnet.orientation.mirror`) shows the mirrored hairstyle in
the mirrored view, and the network's answer to it, mirrored back
(`hairnet.strands.mirror_maps`), is a second estimate of the same hairstyle. Their mean
errs less than either (docs/BENCHMARKS.md, mirror averaging).

The mirror image's code goes through the decoder beside the image's; then, on the
answer's own H×W grid (the half-pixel upsampling is symmetric, so its columns mirror too):

- grids of at most `EXACT_CELLS` cells (up to about 1,900 strands): the mirror image's
  features are decoded on that grid too, and every strand is the mean of the two;
- finer grids: both are decoded on the decoder's 32×32 grid only, and half their
  difference is upsampled as the features are and added, so the cost does not grow with
  the density; at a 32×32 cell centre the answer is the mean, between them the
  difference is interpolated.
"""

from __future__ import annotations

import numpy as np

from hairnet.model_folder import GRID, POINTS
from hairnet.strands import mirror_maps

from ..reconstruct.density import upsample
from .model import HairNetModel

EXACT_CELLS = 2 * GRID * GRID  # beyond: two 32×32 decodes cost less than one on the grid


def average(
    model: HairNetModel,
    mirror_features: np.ndarray,
    direct_features: np.ndarray,
    maps: list[tuple[np.ndarray, np.ndarray]],
    grid_shape: tuple[int, int],
    alone: bool = False,
) -> None:
    """Move the answers of images sharing one H×W grid to the mean of theirs and their
    mirror images', in place.

    mirror_features, direct_features : (N, C, 32, 32) decoder features of the mirror
        images and of the images
    maps : per image its answer's (positions (3·POINTS, H·W), curvatures (POINTS, H·W))
    grid_shape : (H, W)
    """
    h, w = grid_shape
    n = len(maps)
    if h * w <= EXACT_CELLS:
        up = np.ascontiguousarray(upsample(mirror_features, h, w), np.float32)
        mp, mc = mirror_maps(*model.strand_decode(up, alone))
        for k, (p, c) in enumerate(maps):
            p += mp[k].reshape(p.shape)
            p *= 0.5
            c += mc[k].reshape(c.shape)
            c *= 0.5
        return
    both = np.concatenate([mirror_features, direct_features])
    p32, c32 = model.strand_decode(both, alone)
    mp, mc = mirror_maps(p32[:n], c32[:n])
    half = 0.5 * np.concatenate([mp - p32[n:], mc - c32[n:]], axis=1)  # (N, 4·POINTS, 32, 32)
    d = upsample(np.ascontiguousarray(half, np.float32), h, w).reshape(n, 4 * POINTS, h * w)
    for k, (p, c) in enumerate(maps):
        p += d[k, : 3 * POINTS]
        c += d[k, 3 * POINTS :]
