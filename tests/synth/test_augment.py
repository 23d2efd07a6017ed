"""Mirroring and blending (paper §3.2)."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet.camera import View
from hairnet.scalp import grid_scalp
from training.synth.augment import blend, mirror
from training.synth.grow import generate
from training.synth.sample_render import render
from training.synth.styles import random_style


def test_mirror_moves_each_strand_to_the_mirrored_cell(long_straight):
    m = mirror(long_straight)
    scalp = grid_scalp()
    np.testing.assert_allclose(m.grid[:, :, 0], scalp.roots, atol=2e-3)
    # cell (i, j)'s mirrored strand is cell (i, 31 − j)'s strand with x negated
    a = long_straight.grid[5, 3]
    b = m.grid[5, 28]
    np.testing.assert_allclose(b * [-1, 1, 1], a, atol=1e-6)
    np.testing.assert_array_equal(mirror(m).grid, long_straight.grid)


def test_mirrored_hair_renders_as_the_mirror_image(long_straight, bust):
    a = render(long_straight, View(), bust, noise_deg=0).image[2]
    b = render(mirror(long_straight), View(), bust, noise_deg=0).image[2]
    agree = (a[:, ::-1] == b).mean()
    assert agree > 0.97


def test_blend_ends_are_the_inputs_and_the_middle_lies_between(bust):
    rng = np.random.default_rng(5)
    s1, s2 = random_style(rng, 6), random_style(rng, 6)
    a = generate(s1, rng, bust, dense=300)
    b = generate(s2, rng, bust, dense_uv=a.roots_uv.astype(np.float64))
    np.testing.assert_allclose(blend(a, b, 0.0, bust).grid, a.grid, atol=2e-3)
    np.testing.assert_allclose(blend(a, b, 1.0, bust).grid, b.grid, atol=2e-3)
    mid = blend(a, b, 0.5, bust)
    assert not bust.inside(mid.render_strands()).any()
    da = np.linalg.norm(mid.grid - a.grid, axis=-1).mean()
    db = np.linalg.norm(mid.grid - b.grid, axis=-1).mean()
    assert 0.3 < da / max(db, 1e-9) < 3


def test_blend_refuses_hairstyles_on_other_roots(bust, long_straight, short_curly):
    with pytest.raises(ValueError, match="same roots"):
        blend(long_straight, short_curly, 0.5, bust)
