"""Hair masks. Three sources, in precedence:

a. a client-uploaded mask (`intake.decode_mask`), same size as the photo;
b. a pluggable ONNX face-parsing model named by the settings (`FaceParsingModel`);
c. the built-in default, offline: MediaPipe person segmentation within the head region,
   minus the face skin (landmark face oval), refined by a colour model (`default_hair`).

All masks are soft, (N, N) float32 in [0, 1], in the *analysis frame*: the SPEC 256×256
crop (`pose.HeadPose.crop`) scaled to N×N px (N = `analysis_size`). The pipeline maps them
back to the photo.

Face-parsing contract (source b), for models such as BiSeNet trained on CelebAMask-HQ:
- input: one tensor (1, 3, S, S) float32 RGB (layout "NCHW", or (1, S, S, 3) with
  layout "NHWC"), value = (rgb/255 − mean) / std, defaults ImageNet mean/std, S = 512;
  the crop is a square around the face, `crop_factor` × the forehead–chin distance,
  centred `centre_shift` face heights above the face's centre (CelebA-HQ-like framing);
- output: the first output, either logits / probabilities (1, C, S', S') (or NHWC with
  layout "NHWC"), or an integer label map (1, S', S'); S' may differ from S;
- hair: the class indices in `hair_labels` (CelebAMask-HQ order as BiSeNet uses it:
  0 background, 1 skin, ..., 17 hair, 18 hat → hair_labels = (17,)). With logits the
  hair probability is the softmax mass of those classes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from . import affine, errors, face, models

SELFIE_SIZE = 256


# ---------------------------------------------------------------- person segmentation
def person_probability(crop_rgb: np.ndarray, cache: models.SessionCache) -> np.ndarray:
    """MediaPipe selfie segmentation of the analysis crop.

    crop_rgb : (N, N, 3) uint8
    returns : (N, N) float32 person probability in [0, 1]
    """
    n = crop_rgb.shape[0]
    x = crop_rgb
    if n != SELFIE_SIZE:
        x = cv2.resize(crop_rgb, (SELFIE_SIZE, SELFIE_SIZE), interpolation=cv2.INTER_AREA)
    sess = cache.get(models.MEDIAPIPE_DIR / models.SELFIE)
    (p,) = sess.run(["mask"], {"image": x.astype(np.float32)[None] / 255.0})
    p = p[0, :, :, 0]
    if n != SELFIE_SIZE:
        p = cv2.resize(p, (n, n), interpolation=cv2.INTER_LINEAR)
    return np.clip(p, 0.0, 1.0).astype(np.float32)


# ---------------------------------------------------------------- face geometry in the crop
@dataclass(frozen=True)
class FaceGeometry:
    """Face landmarks in the analysis frame and regions derived from them.

    points : (468, 2) float64 analysis px; height : forehead (10) – chin (152), px;
    up : (2,) unit vector from chin to forehead (image axes, y down);
    oval : (N, N) bool, inside the landmark face oval;
    skin : (N, N) bool, the oval's inner part below the eyebrows (skin colour samples);
    brow_level : height of the eyebrows above the chin, face heights (see `along_up`);
    features : (N, N) bool, the eyes, brows, nose and mouth (landmark hulls, grown): never
    hair, even under a lock."""

    points: np.ndarray
    height: float
    up: np.ndarray
    oval: np.ndarray
    skin: np.ndarray
    brow_level: float
    features: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray, n: int) -> FaceGeometry:
        pts = np.asarray(points, np.float64)
        chin, top = pts[152], pts[10]
        height = float(np.linalg.norm(top - chin))
        up = (top - chin) / max(height, 1e-9)
        oval = np.zeros((n, n), np.uint8)
        poly = np.round((pts[list(face.FACE_OVAL)] - 0.5) * 16).astype(np.int32)
        cv2.fillPoly(oval, [poly], 1, cv2.LINE_AA, shift=4)
        # skin samples: the oval shrunk by 12 % of the face height, below the brows,
        # minus the eyes and the mouth (landmark hulls grown a little)
        k = max(3, int(0.12 * height) | 1)
        inner = cv2.erode(oval, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        brow = pts[list(face.RIGHT_BROW + face.LEFT_BROW)]
        below_brow = _project_grid(n, brow.mean(0), up) < -0.04 * height
        holes = np.zeros((n, n), np.uint8)
        for idx in (_RIGHT_EYE, _LEFT_EYE, _MOUTH):
            hull = cv2.convexHull(np.round(pts[list(idx)] - 0.5).astype(np.int32))
            cv2.fillConvexPoly(holes, hull, 1)
        holes = cv2.dilate(holes, np.ones((k, k), np.uint8))
        skin = (inner > 0) & below_brow & (holes == 0)
        brow_level = float((brow.mean(0) - chin) @ up / max(height, 1e-9))
        parts = np.zeros((n, n), np.uint8)
        for idx in (_RIGHT_EYE, _LEFT_EYE, _MOUTH, _NOSE, face.RIGHT_BROW, face.LEFT_BROW):
            hull = cv2.convexHull(np.round(pts[list(idx)] - 0.5).astype(np.int32))
            cv2.fillConvexPoly(parts, hull, 1)
        kf = max(3, int(0.04 * height) | 1)
        features = cv2.dilate(parts, np.ones((kf, kf), np.uint8)) > 0
        return cls(pts, height, up, oval > 0, skin, brow_level, features)

    def along_up(self, n: int) -> np.ndarray:
        """(N, N) float32: signed distance of every pixel from the chin along `up`, in face
        heights (0 at the chin, 1 at the forehead landmark)."""
        return _project_grid(n, self.points[152], self.up) / np.float32(self.height)

    def across(self, n: int) -> np.ndarray:
        """(N, N) float32: |distance| from the face's vertical axis, in face heights."""
        side = np.array([-self.up[1], self.up[0]])
        centre = 0.5 * (self.points[152] + self.points[10])
        return np.abs(_project_grid(n, centre, side)) / np.float32(self.height)


def _project_grid(n: int, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(N, N) float32: (pixel centre − origin) · direction for every pixel of an N×N grid."""
    c = np.arange(n, dtype=np.float32) + 0.5
    gx = (c - np.float32(origin[0])) * np.float32(direction[0])
    gy = (c - np.float32(origin[1])) * np.float32(direction[1])
    return gy[:, None] + gx[None, :]


_RIGHT_EYE = (33, 7, 163, 144, 145, 153, 154, 155, 133, 173, 157, 158, 159, 160, 161, 246)
_LEFT_EYE = (263, 249, 390, 373, 374, 380, 381, 382, 362, 398, 384, 385, 386, 387, 388, 466)
_MOUTH = (61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291, 409, 270, 269, 267, 0, 37, 39,
          40, 185)  # fmt: skip
_NOSE = (168, 6, 197, 195, 5, 4, 1, 2, 98, 327, 129, 358, 64, 294)


# ---------------------------------------------------------------- colour model
def _colour_index(rgb: np.ndarray, bins: int) -> np.ndarray:
    """(…, 3) uint8 RGB → (…,) int32 index of a bins³ Lab histogram cell."""
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    q = (lab.astype(np.int32) * bins) >> 8
    return (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]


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


def texture_index(grey: np.ndarray, bins: int, sigma: float) -> np.ndarray:
    """(N, N) int32 index of a bins² histogram cell of the local orientation texture.

    Axes: the structure tensor's coherence ((λ1 − λ2) / (λ1 + λ2), 0 isotropic … 1 one
    direction) and its log energy (log(1 + λ1 + λ2), scaled to the image's own
    maximum). Hair is strongly oriented *and* textured; skin is smooth, flat backdrops
    have no energy, most clothes are less oriented.

    grey : (N, N) uint8; sigma : tensor window, px
    """
    g = grey.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), sigma)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), sigma)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), sigma)
    trace = jxx + jyy
    coh = np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy) / np.maximum(trace, 1e-6)
    energy = np.log1p(trace)
    top = max(float(cv2.minMaxLoc(energy)[1]), 1e-6)  # the window already smooths it
    qc = np.clip((coh * bins).astype(np.int32), 0, bins - 1)
    qe = np.clip((energy * (bins / top)).astype(np.int32), 0, bins - 1)
    return qc * bins + qe


def _density(values: np.ndarray, bins: int, dims: int, blur: float) -> np.ndarray:
    """(bins**dims,) float32 normalised histogram of cell indices `values`, Gaussian-smoothed
    over `blur` cells on every axis (so that unseen but close values get mass)."""
    shape = (bins,) * dims
    h = np.bincount(values, minlength=bins**dims).astype(np.float32).reshape(shape)
    if blur > 0:
        c = np.arange(bins, dtype=np.float32)
        g = np.exp(-0.5 * ((c[:, None] - c[None, :]) / blur) ** 2)
        for _ in range(dims):  # blur the first axis, then rotate the axes
            h = np.moveaxis((g @ h.reshape(bins, -1)).reshape(shape), 0, -1)
    total = float(h.sum())
    return (h / total).reshape(-1).astype(np.float32) if total > 0 else h.reshape(-1)


class _Model:
    """Hair vs not-hair likelihoods of one feature (colour or texture cell indices)."""

    def __init__(self, idx: np.ndarray, bins: int, dims: int, blur: float) -> None:
        self.idx, self.bins, self.dims, self.blur = idx, bins, dims, blur

    def fit(self, hair: np.ndarray, others: list[np.ndarray]) -> None:
        """hair : (N, N) bool hair samples; others : (N, N) bool samples of each kind of
        not-hair (skin, backdrop, clothes). Each not-hair sample first drops the pixels
        whose value the hair density explains better than the sample's own: a lock over
        the cheek, or long hair over the chest, is not taken as skin or clothes. (A
        stricter rule fails the other way: where long hair covers most of the chest, the
        clothes sample *is* mostly hair and would keep it.)"""
        b, dims, blur = self.bins, self.dims, self.blur
        self.hair = _density(self.idx[hair], b, dims, blur)
        kept = []
        for w in others:
            v = self.idx[w]
            if v.size < 16:
                continue
            own = _density(v, b, dims, blur)
            v = v[self.hair[v] <= own[v]]
            if v.size >= 16:
                kept.append(_density(v, b, dims, blur))
        n = self.hair.size
        self.other = np.mean(kept, axis=0) if kept else np.full(n, 1.0 / n, np.float32)

    def log_ratio(self, clip: float) -> np.ndarray:
        """(N, N) float32 log p(value | hair) − log p(value | not hair), clipped."""
        eps = np.float32(1e-3 / self.hair.size)
        lr = np.log(self.hair + eps) - np.log(self.other + eps)
        return np.clip(lr, -clip, clip).astype(np.float32)[self.idx]


def default_hair(
    crop_rgb: np.ndarray,
    valid: np.ndarray,
    geometry: FaceGeometry,
    cache: models.SessionCache,
    settings: DefaultMaskSettings | None = None,
) -> HairMaskResult:
    """The built-in hair mask in the analysis frame: all the hair connected to the head.

    1. person = selfie segmentation, inside the photo; pixels under `person_floor`, the
       eyes, brows, nose and mouth, and the neck strip under the chin are never hair;
    2. samples: hair = the confident person above the forehead landmark (outside the face
       oval); not hair = the face skin, the backdrop, and the person's clothes below the
       chin — each purified of the values the hair density explains better (`_Model.fit`);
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

    colour = _Model(_colour_index(crop_rgb, s.colour_bins), s.colour_bins, 3, s.colour_blur)
    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    tex_idx = texture_index(grey, s.texture_bins, s.texture_sigma * n / 256)
    texture = _Model(tex_idx, s.texture_bins, 2, 0.7)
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
    """Connected to the anchor, small holes filled, edge softened (σ ≈ N/512 px)."""
    hair = _keep_connected_to(hair, anchor, min_area=max(16, int(0.002 * n * n)))
    hair = _fill_holes(hair, max_area=int(0.02 * geometry.height**2))
    soft = cv2.GaussianBlur(hair.astype(np.float32), (0, 0), max(0.6, n / 512))
    soft = np.where(person | hair, soft, 0.0).astype(np.float32)
    return HairMaskResult(soft, "default", person_p, extra)


def _keep_connected_to(mask: np.ndarray, anchor: np.ndarray, min_area: int) -> np.ndarray:
    """Connected components of `mask` that touch `anchor` and have ≥ min_area px."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    if count <= 1:
        return mask
    touched = np.zeros(count, bool)
    touched[np.unique(labels[anchor])] = True
    touched[0] = False
    big = stats[:, cv2.CC_STAT_AREA] >= min_area
    return (touched & big)[labels]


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


# ---------------------------------------------------------------- face parsing (source b)
@dataclass(frozen=True)
class FaceParsingModel:
    """A pluggable ONNX face-parsing model (see the module docstring for the contract).

    path : .onnx file; input_size : S; layout : 'NCHW' | 'NHWC';
    mean, std : per RGB channel, applied to rgb/255; hair_labels : hair class indices;
    crop_factor : crop side / forehead–chin distance; centre_shift : crop centre above the
    face centre, in face heights."""

    path: Path
    input_size: int = 512
    layout: str = "NCHW"
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    hair_labels: tuple[int, ...] = (17,)
    output: str = "logits"  # 'logits' | 'probabilities' (ignored for integer label maps)
    crop_factor: float = 2.6
    centre_shift: float = 0.15

    def crop_affine(self, landmarks_xy: np.ndarray) -> np.ndarray:
        """(2, 3) continuous map photo px → model input px (an upright square crop)."""
        pts = np.asarray(landmarks_xy, np.float64)
        chin, top = pts[152], pts[10]
        height = float(np.linalg.norm(top - chin))
        up = (top - chin) / max(height, 1e-9)
        centre = 0.5 * (chin + top) + self.centre_shift * height * up
        angle = math.atan2(up[0], -up[1])  # the crop's +y (down) is −up
        return affine.roi_affine(centre, self.crop_factor * height, angle, self.input_size)

    def hair_probability(
        self, rgb: np.ndarray, landmarks_xy: np.ndarray, cache: models.SessionCache
    ) -> tuple[np.ndarray, np.ndarray]:
        """Run the model on the face crop of a photo.

        rgb : (H, W, 3) uint8 photo; landmarks_xy : (468, 2) photo px
        returns : hair probability (S', S') float32 in [0, 1]; the (2, 3) continuous map
                  photo px → that probability map's px
        raises : ModelUnavailable when the file is missing, does not load, or its
                 input/output do not follow the contract
        """
        m = self.crop_affine(landmarks_xy)
        s = self.input_size
        crop = affine.warp(rgb, m, (s, s), border_value=(0, 0, 0))
        x = (crop.astype(np.float32) / 255.0 - np.float32(self.mean)) / np.float32(self.std)
        x = x.transpose(2, 0, 1)[None] if self.layout == "NCHW" else x[None]
        sess = cache.get(self.path)
        try:
            out = sess.run(None, {sess.get_inputs()[0].name: np.ascontiguousarray(x)})[0]
        except Exception as exc:  # onnxruntime's own exception types
            raise errors.ModelUnavailable(
                f"face-parsing model {Path(self.path).name} failed on a {s}×{s} input"
            ) from exc
        prob = self._hair_from_output(np.asarray(out))
        if prob.shape[0] != prob.shape[1]:
            raise errors.ModelUnavailable(
                f"face-parsing model {Path(self.path).name} gave a non-square {prob.shape} map"
            )
        return prob, m * (prob.shape[0] / s)

    def _hair_from_output(self, out: np.ndarray) -> np.ndarray:
        """(S', S') float32 hair probability from the model's first output."""
        name = Path(self.path).name
        if np.issubdtype(out.dtype, np.integer):  # a label map (1, S', S') or (1, 1, S', S')
            labels = out.reshape(out.shape[-2:]) if out.size == np.prod(out.shape[-2:]) else None
            if labels is None:
                raise errors.ModelUnavailable(f"face-parsing model {name} gave labels {out.shape}")
            return np.isin(labels, self.hair_labels).astype(np.float32)
        if out.ndim != 4 or out.shape[0] != 1:
            raise errors.ModelUnavailable(f"face-parsing model {name} gave shape {out.shape}")
        scores = out[0] if self.layout == "NCHW" else out[0].transpose(2, 0, 1)  # (C, S', S')
        if max(self.hair_labels) >= scores.shape[0]:
            raise errors.ModelUnavailable(
                f"face-parsing model {name} has {scores.shape[0]} classes, "
                f"hair label {max(self.hair_labels)} does not exist"
            )
        if self.output == "probabilities":
            p = scores[list(self.hair_labels)].sum(axis=0)
        else:
            e = np.exp(scores - scores.max(axis=0, keepdims=True))
            p = e[list(self.hair_labels)].sum(axis=0) / e.sum(axis=0)
        return np.clip(p, 0.0, 1.0).astype(np.float32)
