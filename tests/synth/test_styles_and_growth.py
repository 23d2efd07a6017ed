"""Procedural hairstyles: classes, collisions, determinism, the grid target."""

from __future__ import annotations

import numpy as np

from hairnet.model_folder import GRID
from hairnet.scalp import grid_scalp
from hairnet.strands import curvature, lengths
from training.synth.dataset import make_hairstyle
from training.synth.grow import generate
from training.synth.styles import CLASSES, LENGTH_RANGES, LENGTHS, random_class, random_style


def test_every_class_is_drawn_with_the_class_weights():
    rng = np.random.default_rng(0)
    counts = np.bincount([random_class(rng) for _ in range(3000)], minlength=len(CLASSES))
    assert (counts > 0).all()
    assert counts[2] > counts[0]  # S straight is common, XS straight rare


def test_every_class_grows_strands_of_its_length(bust):
    for c, name in enumerate(CLASSES):
        rng = np.random.default_rng(c)
        style = random_style(rng, c)
        lo, hi = LENGTH_RANGES[LENGTHS[c // 2]]
        assert lo <= style.max_length <= hi, name
        hair = generate(style, rng, bust, dense=200)
        grid = hair.grid[hair.mask]
        chord = np.linalg.norm(grid[:, -1] - grid[:, 0], axis=-1)
        # strands end about one length from the root; a curl's swing adds its diameter
        assert chord.max() <= style.max_length * 1.05 + 0.003 + 2 * style.curl_radius, name
        assert chord.max() >= 0.3 * style.max_length, name
        if style.curly and style.max_length > 0.15:
            arc = lengths(grid)
            assert np.median(arc / np.maximum(chord, 1e-6)) > 1.1, name


def test_no_point_inside_the_bust_over_many_hairstyles(bust):
    inside = 0
    for i in range(200):
        rng = np.random.default_rng([99, i])
        hair = generate(random_style(rng), rng, bust, dense=60)
        inside += int(bust.inside(hair.render_strands()).sum())
    assert inside == 0


def test_grid_strands_start_at_the_scalp_roots_and_have_100_points(long_straight):
    scalp = grid_scalp()
    assert long_straight.grid.shape == (GRID, GRID, 100, 3)
    np.testing.assert_allclose(long_straight.grid[:, :, 0], scalp.roots, atol=2e-3)
    assert (long_straight.mask == scalp.mask).all()
    # masked-off cells carry no hair
    off = long_straight.grid[~scalp.mask]
    assert np.abs(off - off[:, :1]).max() == 0


def test_strands_are_evenly_resampled(long_straight):
    seg = np.linalg.norm(np.diff(long_straight.strands, axis=1), axis=-1)
    spread = seg.std(axis=1) / seg.mean(axis=1)
    assert np.median(spread) < 0.1


def test_long_hair_falls_below_the_shoulders(long_straight):
    tips = long_straight.grid[long_straight.mask][:, -1]
    assert tips[:, 1].min() < 1.55  # below the chin, onto the shoulders or the back


def test_curly_hair_is_curlier_than_straight_hair(long_straight, short_curly):
    def mean_curv(h):
        g = h.grid[h.mask]
        return float((curvature(g) / lengths(g)[:, None]).mean())

    assert mean_curv(short_curly) > 2 * mean_curv(long_straight)


def test_dataset_hairstyles_are_deterministic_per_seed():
    a, _ = make_hairstyle(7, 3, dense=100)
    b, _ = make_hairstyle(7, 3, dense=100)
    c, _ = make_hairstyle(8, 3, dense=100)
    np.testing.assert_array_equal(a.grid, b.grid)
    assert np.abs(a.grid - c.grid).max() > 1e-3
