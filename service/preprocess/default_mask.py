"""Hair mask source c, the built-in default, offline (`default_hair`).

MediaPipe person segmentation within the photo (the face's features and the throat never
hair), refined by per-photo colour and texture models (`hair_likelihood`).

The mask is soft, (N, N) float32 in [0, 1], in the *analysis frame*: the SPEC 256×256
crop (`pose.HeadPose.crop`) scaled to N×N px (N = `analysis_size`); the preprocessing
(`photo_input.preprocess`, its `mask` stage) maps it back to the photo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from . import model_sessions
from .face_geometry import FaceGeometry
from .hair_likelihood import FeatureLikelihood, colour_index, texture_index

SELFIE_SIZE = 256


def person_probability(crop_rgb: np.ndarray, cache: model_sessions.SessionCache) -> np.ndarray:
    """MediaPipe selfie segmentation of the analysis crop.

    crop_rgb : (N, N, 3) uint8
    returns : (N, N) float32 person probability in [0, 1]
    """
    n = crop_rgb.shape[0]
    x = crop_rgb
    if n != SELFIE_SIZE:
        x = cv2.resize(crop_rgb, (SELFIE_SIZE, SELFIE_SIZE), interpolation=cv2.INTER_AREA)
    sess = cache.get(model_sessions.MEDIAPIPE_DIR / model_sessions.SELFIE)
    (p,) = sess.run(["mask"], {"image": x.astype(np.float32)[None] / 255.0})
    p = p[0, :, :, 0]
    if n != SELFIE_SIZE:
        p = cv2.resize(p, (n, n), interpolation=cv2.INTER_LINEAR)
    return np.clip(p, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class DefaultMaskSettings:
    """Tuning of the built-in hair mask; distances in face heights (forehead–chin).

    The mask has no head box: any pixel of the person may be hair. The zones below only
    choose where the colour/texture models take their *samples* and where the prior leans."""

    person_threshold: float = 0.5  # confident person (the clothes sample, the prior's edge)
    person_floor: float = 0.3  # below this person probability a pixel is never hair
    seed_above: float = 1.0  # hair samples: up to this far above the forehead landmark …
    seed_width: float = 0.95  # … and this far either side of the face axis
    seed_person: float = 0.8  # … where the person probability is at least this
    clothes_below: float = 0.6  # clothes samples: the person this far below the chin
    neck_top: float = 0.3  # no hair in the neck strip: below this (0 = chin) …
    neck_bottom: float = -0.5  # … above this (the throat, not the chest) …
    neck_width: float = 0.42  # … and within this of the face axis
    face_prior: float = 0.15  # P(hair) before evidence inside the face oval (locks)
    body_prior: float = 0.5  # … on the rest of the person
    texture_weight: float = 0.35  # weight of the texture log-likelihood ratio
    colour_bins: int = 16
    colour_blur: float = 0.8
    texture_bins: int = 8  # coherence × log-energy histogram, bins per axis
    texture_sigma: float = 1.5  # structure-tensor window, px of the 256 frame
    max_log_ratio: float = 4.0  # each likelihood ratio is clipped to ± this (nats)
    min_hair_seed: int = 30  # px: fewer confident hair pixels → no colour model


@dataclass
class HairMaskResult:
    """hair : (N, N) float32 [0, 1]; person : (N, N) float32 or None; source : name."""

    hair: np.ndarray
    source: str
    person: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def default_hair(
    crop_rgb: np.ndarray,
    valid: np.ndarray,
    geometry: FaceGeometry,
    cache: model_sessions.SessionCache,
    settings: DefaultMaskSettings | None = None,
) -> HairMaskResult:
    """The built-in hair mask in the analysis frame: all the hair connected to the head.

    1. person = selfie segmentation, inside the photo; pixels under `person_floor`, the
       eyes, brows, nose and mouth, and the neck strip under the chin are never hair;
    2. samples: hair = the confident person above the forehead landmark (outside the face
       oval); not hair = the face skin, the backdrop, and the person's clothes below the
       chin — each purified of the values the hair density explains better
       (`FeatureLikelihood.fit`);
    3. two naive-Bayes features, per photo: colour (Lab histogram) and orientation texture
       (structure-tensor coherence × energy, `texture_index`); log-odds = prior (low in the
       face oval, where only locks are hair) + colour ratio + weighted texture ratio, lightly
       smoothed;
    4. hair = log-odds > 0, the connected parts that touch the hair samples — down to the
       frame's edge, over the face, over the shoulders: no head box;
    5. cleanup: small holes filled, softened edge.

    crop_rgb : (N, N, 3) uint8 analysis crop; valid : (N, N) bool, inside the photo
    returns : HairMaskResult with hair (N, N) float32
    """
    s = settings or DefaultMaskSettings()
    n = crop_rgb.shape[0]
    person_p = person_probability(crop_rgb, cache)
    person = (person_p > s.person_threshold) & valid
    up = geometry.along_up(n)
    across = geometry.across(n)
    # the throat and the underside of the jaw are shadowed skin, often hair-coloured
    neck = (up < s.neck_top) & (up > s.neck_bottom) & (across < s.neck_width)
    k = max(3, int(0.06 * geometry.height) | 1)
    face_out = cv2.dilate(geometry.oval.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    allowed = valid & (person_p > s.person_floor) & ~neck & ~geometry.features
    seed = allowed & ~face_out & (person_p > s.seed_person)
    seed &= (up > 1.0) & (up < 1.0 + s.seed_above) & (across < s.seed_width)
    if int(seed.sum()) < s.min_hair_seed:  # no crown to learn from: the person above the brows
        hair = allowed & person & ~face_out & (up > geometry.brow_level) & (across < s.seed_width)
        return _finish(hair, seed | hair, person, geometry, n, person_p, {"colour_model": False})

    colour = FeatureLikelihood(
        colour_index(crop_rgb, s.colour_bins), s.colour_bins, 3, s.colour_blur
    )
    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    tex_idx = texture_index(grey, s.texture_bins, s.texture_sigma * n / 256)
    texture = FeatureLikelihood(tex_idx, s.texture_bins, 2, 0.7)
    # the prior fades out with the person probability between the floor and the threshold
    fade = np.clip((person_p - s.person_floor) / (s.person_threshold - s.person_floor), 0.02, 1)
    prior = np.where(face_out, s.face_prior, s.body_prior) * fade
    log_prior = np.log(prior / (1.0 - prior))
    skin = geometry.skin & valid
    backdrop = valid & (person_p < 0.2)
    clothes = person & (up < -s.clothes_below) & ~neck
    colour.fit(seed, [skin, backdrop, clothes])
    texture.fit(seed, [skin, backdrop, clothes])
    logit = log_prior + colour.log_ratio(s.max_log_ratio)
    logit += s.texture_weight * texture.log_ratio(s.max_log_ratio)
    logit = cv2.GaussianBlur(logit, (0, 0), 0.8 * n / 256)
    hair = allowed & (logit > 0)
    return _finish(hair, seed & hair, person, geometry, n, person_p, {"colour_model": True})


def _finish(hair, anchor, person, geometry, n, person_p, extra) -> HairMaskResult:
    """Connected to the anchor, small holes filled, edge softened (σ ≈ N/512 px).

    Below the chin the connection must be more than a thin bridge: hair that falls onto
    the chest comes down in locks, while a dark zip or seam that touches a hair-coloured
    collar is a line a pixel or two wide.
    """
    below_chin = geometry.along_up(n) < 0
    hair = _keep_connected_to(
        hair, anchor, min_area=max(16, int(0.002 * n * n)), thin_cut=below_chin
    )
    hair = _fill_holes(hair, max_area=int(0.02 * geometry.height**2))
    soft = cv2.GaussianBlur(hair.astype(np.float32), (0, 0), max(0.6, n / 512))
    soft = np.where(person | hair, soft, 0.0).astype(np.float32)
    return HairMaskResult(soft, "default", person_p, extra)


def _keep_connected_to(
    mask: np.ndarray, anchor: np.ndarray, min_area: int, thin_cut: np.ndarray | None = None
) -> np.ndarray:
    """Connected components of `mask` that touch `anchor` and have ≥ min_area px.

    thin_cut : (N, N) bool where parts joined only through 1–2 px wide bridges are not
        connected (the mask eroded by 3×3 there for the connection, then grown back by
        the same 3×3 within the mask)
    """
    joined = mask
    if thin_cut is not None:
        k = np.ones((3, 3), np.uint8)
        joined = np.where(thin_cut, cv2.erode(mask.astype(np.uint8), k) > 0, mask)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(joined.astype(np.uint8), 8)
    if count <= 1:
        return joined
    touched = np.zeros(count, bool)
    touched[np.unique(labels[anchor])] = True
    touched[0] = False
    big = stats[:, cv2.CC_STAT_AREA] >= min_area
    kept = (touched & big)[labels]
    if thin_cut is not None:
        kept = (cv2.dilate(kept.astype(np.uint8), k) > 0) & mask
    return kept


def _fill_holes(mask: np.ndarray, max_area: int) -> np.ndarray:
    """Fill background islands of < max_area px enclosed by the mask."""
    inv = (~mask).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(inv, 4)
    if count <= 1:
        return mask
    h, w = mask.shape
    border = np.zeros(count, bool)
    border[np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))] = True
    small = (stats[:, cv2.CC_STAT_AREA] < max_area) & ~border
    small[0] = small[0] and not border[0]
    return mask | (small[labels] & (inv > 0))
