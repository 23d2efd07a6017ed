"""The view of an orientation input told from its label (service.reconstruct.view) and
the bust silhouettes it is scored with (camera_kernels.silhouette)."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, View, camera_matrix
from hairnet.render import body_depth
from service.reconstruct import camera_kernels as ck
from service.reconstruct.view import FACE, RANGES, estimate_view

BUST = Bust()
ELL = np.ascontiguousarray(BUST.ellipsoids, np.float64)
NO_MAPS = np.empty((0, 0, 0), np.float32)


@pytest.mark.parametrize("size", [64, 256])
def test_silhouette_is_the_exact_ray_cast_and_its_score_the_drawn_sum(size):
    rng = np.random.default_rng(size)
    lo, hi = zip(*RANGES.values(), strict=True)
    for _ in range(12):
        view = View.from_array(rng.uniform(lo, hi))
        cam = camera_matrix(view)
        maps = np.full((2, size, size), 7.0, np.float32)  # every cell must be written
        ck.silhouette(cam, ELL, FACE, FOCAL_PX, np.zeros((2, size, size), np.float32), maps)
        exact = np.isfinite(body_depth(view, BUST, size))
        assert (maps[0].astype(bool) != exact).sum() <= size // 32  # a few grazing rays
        assert not (maps[1].astype(bool) & ~maps[0].astype(bool)).any()
        weights = rng.normal(size=(2, size, size)).astype(np.float32)
        score = ck.silhouette(cam, ELL, FACE, FOCAL_PX, weights, NO_MAPS)
        assert score == pytest.approx(float((maps * weights).sum()), abs=1e-3)


def bare_bust_label(view: View) -> np.ndarray:
    image = np.zeros((3, 256, 256), np.float32)
    image[2][np.isfinite(body_depth(view, BUST))] = orientation.LABEL_BODY
    return image


@pytest.mark.parametrize(
    "view",
    [View(), View(8, 30, -5, 0.03, -0.04, -0.2), View(-10, -60, 10, -0.05, 0.05, -0.45),
     View(0, 75, 0, 0.0, 0.0, -0.3)],
)  # fmt: skip
def test_the_view_of_a_bare_bust_is_found(view):
    found = estimate_view(bare_bust_label(view), BUST)
    assert abs(found.ry - view.ry) <= 10  # the face alone tells the turn
    assert abs(found.tx - view.tx) <= 0.02 and abs(found.ty - view.ty) <= 0.02
    assert abs(found.tz - view.tz) <= 0.05
    seen = np.isfinite(body_depth(found, BUST))
    body = np.isfinite(body_depth(view, BUST))
    assert (seen & body).sum() / (seen | body).sum() >= 0.95


@pytest.mark.parametrize("ry", [20, 40, -60])
def test_a_mirrored_label_gives_the_mirrored_view(ry):
    label = bare_bust_label(View(3, ry, -4, 0.02, 0.01, -0.2))
    found = estimate_view(label, BUST)
    mirrored = estimate_view(label[:, :, ::-1].copy(), BUST)
    # the search's order is not symmetric, so the two may end a step or two apart
    assert np.sign(mirrored.ry) == -np.sign(found.ry) and abs(mirrored.ry + found.ry) <= 5
    assert abs(mirrored.tx + found.tx) <= 0.01 and abs(mirrored.tz - found.tz) <= 0.03
