"""Training renders: the SPEC §5 encoding, labels, visibility."""

from __future__ import annotations

import numpy as np

from hairnet import orientation
from hairnet.camera import View
from training.synth.sample_render import render


def test_encoding_ranges_and_labels(long_straight, bust):
    img = render(long_straight, View(tz=-0.2), bust, noise_deg=0).image
    assert img.shape == (3, 256, 256) and img.dtype == np.float32
    assert img.min() >= 0.0 and img.max() <= 1.0
    assert set(np.unique(img[2]).tolist()) == {0.0, 0.5, 1.0}
    off_hair = img[2] != 1.0
    assert np.abs(img[:2][:, off_hair]).max() == 0.0
    # the cos/sin pair lies on the half circle of an undirected angle
    hair = img[2] == 1.0
    cos, sin = 2 * img[0][hair] - 1, img[1][hair]
    np.testing.assert_allclose(cos**2 + sin**2, 1.0, atol=1e-5)


def test_hair_sits_above_the_face_and_the_body_below(long_straight, bust):
    label = render(long_straight, View(), bust, noise_deg=0).image[2]
    rows_hair = np.flatnonzero((label == 1.0).any(axis=1))
    rows_body = np.flatnonzero((label == 0.5).any(axis=1))
    assert rows_hair.min() < rows_body.min()  # the top of the picture is hair
    assert label[-1].max() > 0  # the torso reaches the bottom edge


def test_long_straight_hair_at_the_sides_runs_vertically(long_straight, bust):
    img = render(long_straight, View(), bust, noise_deg=0).image
    phi, label = orientation.decode(img)
    lower = (label == 1.0) & (np.arange(256)[:, None] > 150)
    vertical = orientation.angle_difference(phi[lower], np.pi / 2) < np.radians(30)
    assert vertical.mean() > 0.6


def test_points_behind_the_head_are_invisible_from_the_front(long_straight, bust):
    r = render(long_straight, View(), bust, noise_deg=0)
    grid = long_straight.grid
    # points well behind the head (z < −0.12) at head height and within its width cannot be
    # seen from the front (beside it, hair that stands out can)
    behind = (grid[..., 2] < -0.12) & (grid[..., 1] > 1.7) & (np.abs(grid[..., 0]) < 0.08)
    behind &= long_straight.mask[:, :, None]
    assert behind.sum() > 50
    assert not r.visible[behind].any()
    front = (grid[..., 2] > 0.09) & long_straight.mask[:, :, None]
    if front.any():
        assert r.visible[front].mean() > 0.5
    # from behind it is the other way round
    back = render(long_straight, View(ry=180), bust, noise_deg=0)
    assert back.visible[behind].mean() > 0.5


def test_direction_noise_changes_directions_but_not_labels(long_straight, bust):
    clean = render(long_straight, View(), bust, noise_deg=0).image
    noisy = render(long_straight, View(), bust, np.random.default_rng(1), noise_deg=10).image
    np.testing.assert_array_equal(clean[2], noisy[2])
    hair = clean[2] == 1.0
    d = orientation.angle_difference(orientation.decode(clean)[0], orientation.decode(noisy)[0])
    assert 0.05 < float(np.median(d[hair])) < 0.4
