"""Inputs made the photo way: a shaded grey render through the service's estimator."""

from __future__ import annotations

import numpy as np

from hairnet import orientation
from hairnet.camera import View
from training.synth.dataset import make_sample
from training.synth.photo import photo_image, shaded_picture
from training.synth.sample_render import render


def test_photo_way_directions_follow_the_strands_with_photo_like_error(long_straight, bust):
    view = View(ry=25.0)
    clean = render(long_straight, view, bust, noise_deg=0)
    image = photo_image(long_straight, view, bust, clean.image[2], np.random.default_rng(0))
    np.testing.assert_array_equal(image[2], clean.image[2])  # the label is the render's
    phi, _ = orientation.decode(image)
    phi_clean, _ = orientation.decode(clean.image)
    hair = clean.image[2] == orientation.LABEL_HAIR
    err = np.degrees(orientation.angle_difference(phi, phi_clean)[hair].mean())
    # the estimate follows the strands (a broken or rotated estimator gives ≥ 40°) but is
    # not the render's exact field
    assert 1.0 < err < 25.0, err


def test_shaded_picture_is_a_textured_grey_image(long_straight, bust):
    grey, hair = shaded_picture(long_straight, View(), bust, np.random.default_rng(1), 512)
    assert grey.shape == hair.shape == (512, 512) and grey.dtype == np.uint8
    assert hair.mean() > 0.05
    # strands of different brightness: texture inside the hair region
    assert grey[hair].std() > 10


def test_photo_fraction_keeps_the_views_and_marks_photo_views():
    clean = make_sample(5, 2, views=2, dense=300)
    photo = make_sample(5, 2, views=2, dense=300, photo_fraction=1.0)
    assert not clean["photo"].any() and photo["photo"].all()
    np.testing.assert_array_equal(clean["views"], photo["views"])
    np.testing.assert_array_equal(clean["visibility"], photo["visibility"])
    np.testing.assert_array_equal(clean["images"][:, 2], photo["images"][:, 2])
    assert (clean["images"][:, :2] != photo["images"][:, :2]).mean() > 0.01
