"""Bust ellipsoids and the scalp grid (SPEC §1–2)."""

from __future__ import annotations

import numpy as np

from hairnet.bust import Bust
from hairnet.model_folder import GRID
from hairnet.scalp import cell_centres, grid_scalp, mirror_grid, roots_at


def test_scalp_has_about_940_valid_cells_within_the_spec_extents():
    s = grid_scalp()
    assert s.roots.shape == (GRID, GRID, 3) and s.mask.shape == (GRID, GRID)
    assert 900 <= s.mask.sum() <= 980
    r = s.roots[s.mask]
    assert -0.10 < r[:, 0].min() < -0.07 and 0.07 < r[:, 0].max() < 0.10
    assert 1.65 < r[:, 1].min() < 1.72 and 1.86 < r[:, 1].max() < 1.90
    assert -0.13 < r[:, 2].min() < -0.10 and 0.08 < r[:, 2].max() < 0.11


def test_u_grows_with_x_and_v_toward_the_face():
    s = grid_scalp()
    assert s.roots[16, 31, 0] > s.roots[16, 0, 0]
    assert s.roots[31, 16, 2] > s.roots[0, 16, 2]


def test_scalp_is_mirror_symmetric():
    s = grid_scalp()
    np.testing.assert_array_equal(mirror_grid(s.mask), s.mask)
    np.testing.assert_allclose(mirror_grid(s.roots) * [-1, 1, 1], s.roots, atol=1e-6)


def test_roots_lie_just_outside_the_bust_with_outward_normals():
    bust = Bust()
    s = grid_scalp()
    assert not bust.inside(s.roots[s.mask]).any()
    assert bust.inside(s.roots[s.mask] - 0.002 * s.normals[s.mask]).all()


def test_denser_grids_use_the_same_map():
    bust = Bust()
    uu, vv = cell_centres(GRID, GRID)
    roots, _, valid = roots_at(uu, vv, bust)
    s = grid_scalp()
    np.testing.assert_allclose(roots, s.roots, atol=1e-6)
    dense = grid_scalp(96, 96)
    assert 0.88 < dense.mask.mean() < 0.96


def test_push_out_leaves_no_point_inside_and_keeps_outside_points():
    bust = Bust()
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.25, 1.0, -0.2], [0.25, 1.95, 0.2], size=(20000, 3))
    out = bust.push_out(pts, margin=0.001)
    assert not bust.inside(out).any()
    outside = ~bust.inside(pts, margin=0.001)
    np.testing.assert_array_equal(out[outside], pts[outside])


def test_raycast_hits_the_face_first_from_the_front():
    bust = Bust()
    t, part = bust.raycast(np.array([0.0, 1.69, 1.0]), np.array([[0.0, 0.0, -1.0]]))
    assert bust.names[part[0]] == "face"
    assert abs((1.0 - t[0]) - (0.022 + 0.088)) < 1e-9


def test_bust_round_trips_through_json(tmp_path):
    b = Bust()
    b.save(tmp_path / "bust.json")
    c = Bust.load(tmp_path / "bust.json")
    assert c.names == b.names
    np.testing.assert_array_equal(c.ellipsoids, b.ellipsoids)
