"""StrandGrid's groom metadata: root (u, v) from the cell, guides on the 32×32 grid."""

from __future__ import annotations

import numpy as np

from hairnet.bust import Bust
from hairnet.scalp import grid_scalp
from service.reconstruct.density import GridCache, StrandGrid


def test_root_uv_is_the_cell_centre():
    grid = StrandGrid(4, 8, np.array([0, 9, 31]), np.zeros((3, 3)))
    np.testing.assert_allclose(grid.root_uv(), [[1 / 16, 1 / 8], [3 / 16, 3 / 8], [15 / 16, 7 / 8]])


def test_guides_one_per_decoder_cell_on_dense_grids():
    cache = GridCache(Bust(), grid_scalp())
    small = cache(600)
    assert small.height <= 32 and small.guides().all()
    dense = cache(9000)
    guides = dense.guides()
    uv = dense.root_uv()[guides]
    cells = np.clip(np.round(uv * 32 - 0.5), 0, 31).astype(int)
    flat = cells[:, 1] * 32 + cells[:, 0]
    assert len(np.unique(flat)) == guides.sum()  # at most one guide a cell
    assert 800 < guides.sum() < 1024
    # each guide is the strand nearest its cell's centre
    centre = (cells + 0.5) / 32
    d_guide = np.linalg.norm(uv - centre, axis=1)
    assert (d_guide <= 0.5 / 32 * np.sqrt(2) + 1e-9).all()
