"""Training inputs made the way photos are made (generator v2, issue "A model that knows
real hairstyles", item 2).

A clean render hands the network the exact 2D direction of every strand. A photo's input
is the service's Gabor estimate (`service.preprocess.orientation_field`) on a grey picture
of hair: blurred, noisy, wrong across strand gaps and highlights. Here a hairstyle is drawn
as such a picture — strands z-buffered at the photo pipeline's analysis resolution,
shaded by the angle to a light, in random brightness groups so that neighbouring strands
differ as real ones do, darker where they lie under other hair, over a shaded bust and a
textured background, then blurred, noised and JPEG-compressed — and the service's own
estimator turns it into the SPEC §5 direction channels. The label channel is the clean
render's: the photo pipeline's mask is a separate stage with its own errors.
"""

from __future__ import annotations

import math
from functools import cache

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import kernels
from .grow import Hairstyle

GROUPS = 12  # strand brightness groups


@cache
def _settings():
    # the service's defaults, so that training sees the estimator the service runs
    from service.preprocess.preprocess_settings import PreprocessSettings

    return PreprocessSettings()


def shaded_picture(
    hair: Hairstyle, view: View, bust: Bust, rng: np.random.Generator, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """A grey picture of the hairstyle and the bust from `view`.

    size : side in px (the photo pipeline's analysis resolution, a multiple of 256)
    returns : grey (size, size) uint8; hair (size, size) bool, where hair is in front
    """
    cam = camera_matrix(view)
    focal = FOCAL_PX * size / IMAGE_SIZE
    zbuf = np.full((size, size), np.inf)
    dcol = np.zeros((size, size), np.float32)
    drow = np.zeros((size, size), np.float32)
    group = np.zeros((size, size), np.int64)
    strands = hair.render_strands()
    order = rng.integers(0, GROUPS, len(strands))
    for g in range(GROUPS):
        before = zbuf.copy()
        kernels.splat_strands(strands[order == g], cam, focal, zbuf, dcol, drow)
        group[zbuf < before] = g  # a later group's nearer segment takes the pixel
    body = kernels.body_depth(cam, focal, bust.ellipsoids, size, size)
    hair_px = np.isfinite(zbuf) & (zbuf < body)
    closed = cv2.morphologyEx(
        hair_px.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
    ).astype(bool)

    # hair: Kajiya-Kay-like diffuse term of the 2D tangent against a light direction,
    # a brightness per group, and shadow where a strand lies deeper than its neighbours
    light = rng.uniform(0, math.pi)
    tangent = np.arctan2(-drow, dcol)
    diffuse = np.abs(np.sin(tangent - light))
    albedo = rng.uniform(0.15, 0.85)
    groups = albedo * rng.uniform(0.6, 1.4, GROUPS)
    zz = np.where(hair_px, zbuf, np.nan).astype(np.float32)
    near = cv2.erode(np.nan_to_num(zz, nan=1e3), np.ones((7, 7), np.uint8))
    shadow = np.clip((np.nan_to_num(zz, nan=0) - near) / 0.02, 0, 1)
    hair_grey = groups[group] * (0.55 + 0.45 * diffuse) * (1.0 - 0.5 * shadow)
    # the bust: a random skin tone, darker where it turns away (deeper than its nearest)
    on_body = np.isfinite(body)
    depth = np.where(on_body, body, 0.0)
    nearest = depth[on_body].min() if on_body.any() else 0.0
    skin = rng.uniform(0.3, 0.85) * np.clip(1.0 - (depth - nearest) / 0.25, 0.4, 1.0)
    # background: a smooth random field
    back = cv2.GaussianBlur(rng.uniform(0, 1, (size, size)).astype(np.float32), (0, 0), size / 16)
    back = rng.uniform(0.1, 0.9) + (back - back.mean()) * rng.uniform(0, 8)
    grey = np.where(on_body, skin, back)
    grey = np.where(closed, np.where(hair_px, hair_grey, 0.5 * albedo), grey)
    grey = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), rng.uniform(0.4, 1.2))
    grey = grey + rng.normal(0, rng.uniform(0.005, 0.03), grey.shape)
    grey8 = np.clip(grey * 255, 0, 255).astype(np.uint8)
    quality = int(rng.integers(60, 96))
    ok, jpeg = cv2.imencode(".jpg", grey8, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if ok:
        grey8 = cv2.imdecode(jpeg, cv2.IMREAD_GRAYSCALE)
    return grey8, closed


def photo_directions(grey: np.ndarray, hair: np.ndarray) -> np.ndarray:
    """The photo pipeline's orientation estimate, at the network's 256 px.

    grey : (N, N) uint8 picture; hair : (N, N) bool region
    returns : (256, 256) float32 φ radians in [0, π) (SPEC §5)
    """
    from service.preprocess.photo_input import network_directions

    return network_directions(grey, hair, _settings())


def photo_image(
    hair: Hairstyle, view: View, bust: Bust, label: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The network input of a view made the photo way.

    label : (256, 256) float32 the clean render's label channel (SPEC §5)
    returns : (3, 256, 256) float32 in [0, 1]
    """
    size = _settings().analysis_size
    grey, region = shaded_picture(hair, view, bust, rng, size)
    phi = photo_directions(grey, region)
    return orientation.encode(phi, label)
