"""A photo made into the network input: photo → SPEC §5 orientation image (`preprocess`).

`preprocess(image_bytes, mask_bytes=None, settings)` runs, timing each stage:

    decode       intake.decode_image (limits from the header, EXIF, → RGB)
    face         face.find_face (BlazeFace + face mesh, Haar fallback)
    pose         pose.estimate_pose → View + similarity crop photo → SPEC 256 frame
    crop         the photo resampled into the analysis frame (the SPEC crop at N×N px)
    mask         hair mask, soft (N, N) in the analysis frame: the client's mask
                 (intake.decode_mask) > the face-parsing model (face_parsing) > the
                 built-in default (default_mask)
    orientation  Gabor bank on the analysis crop, diffusion, averaging down to 256×256
    label        hairnet.render.body_depth at the view (0.5), hair over it (1.0), encode
    photo_mask   the hair mask back at photo resolution
    debug        (only with debug=True) the PNGs of `debug.render_all`

Its settings are `preprocess_settings.PreprocessSettings`; an orientation image uploaded
instead of a photo is read by `orientation_png.orientation_upload`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import IMAGE_SIZE, View
from hairnet.orientation import LABEL_BACKGROUND, LABEL_BODY, LABEL_HAIR, encode
from hairnet.render import body_depth

from . import affine, debug, errors, face, intake, model_sessions, orientation_field, pose
from .default_mask import default_hair
from .face_geometry import FaceGeometry
from .preprocess_settings import PreprocessSettings


@dataclass
class PreprocessResult:
    """image : (3, 256, 256) float32 SPEC §5 network input;
    view : the SPEC view the bust was rendered at; pose : pose.HeadPose;
    hair_mask : (H, W) bool at the photo's full resolution (after EXIF); mask_source : 'client' |
    'face_parsing' | 'default'; timings_ms : stage → milliseconds (see module docstring);
    photo_size : (width, height); face_source : 'blazeface' | 'haar';
    debug_png : name → PNG bytes (empty unless asked for)."""

    image: np.ndarray
    view: View
    pose: pose.HeadPose
    hair_mask: np.ndarray
    mask_source: str
    timings_ms: dict[str, float]
    photo_size: tuple[int, int]
    face_source: str
    debug_png: dict[str, bytes] = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-able facts of the run (for the API's response and logs)."""
        return {
            "photo_size": list(self.photo_size),
            "face_source": self.face_source,
            "mask_source": self.mask_source,
            "pose": self.pose.to_dict(),
            "hair_pixels_256": int((self.image[2] == LABEL_HAIR).sum()),
            "timings_ms": {k: round(v, 2) for k, v in self.timings_ms.items()},
        }


class _Clock:
    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = self.times.get(name, 0.0) + (now - self._t) * 1e3
        self._t = now


_DEFAULT_BUST = Bust()


def preprocess(
    image_bytes: bytes,
    mask_bytes: bytes | None = None,
    settings: PreprocessSettings | None = None,
    *,
    debug_images: bool = False,
    cache: model_sessions.SessionCache | None = None,
) -> PreprocessResult:
    """Photo bytes → network input, view, hair mask, timings (and debug PNGs).

    image_bytes : JPEG/PNG/WebP upload
    mask_bytes : optional client hair mask, same size as the (EXIF-rotated) photo
    settings : PreprocessSettings (defaults if None)
    debug_images : also render the debug PNGs (debug.render_all)
    cache : onnxruntime sessions (the process-wide cache if None)
    returns : PreprocessResult; its pose.crop maps full-resolution photo px → SPEC px
    raises : errors.PreprocessError subclasses (intake errors, NoFaceFound, InvalidMask,
             MaskSizeMismatch, EmptyMask, ModelUnavailable)
    """
    s = settings or PreprocessSettings()
    cache = cache or model_sessions.default_cache(s.threads)
    clock = _Clock()

    decoded = intake.decode_image(image_bytes, s.limits, s.max_work_pixels)
    rgb = decoded.rgb  # working resolution: the full photo, or a reduced JPEG decode
    h, w = rgb.shape[:2]
    full_w, full_h = decoded.full_size
    client = None
    if mask_bytes is not None:
        client = intake.decode_mask(mask_bytes, (full_h, full_w), s.limits)
    clock.lap("decode")

    found = face.find_face(
        rgb, cache, s.min_detection_score, s.min_landmark_score, s.refine_landmarks, s.use_haar
    )
    if found is None:
        raise errors.NoFaceFound("no face was found in the photo")
    lm_xy = found.landmarks.xy  # working px
    clock.lap("face")

    full_from_work = 1.0 / decoded.scale
    head = pose.estimate_pose(
        lm_xy * full_from_work, (full_w, full_h), s.focal_factor, s.target, s.max_roll_deg
    )
    clock.lap("pose")

    n = s.analysis_size
    full_to_an = head.crop * (n / IMAGE_SIZE)  # full-resolution px → analysis px
    to_analysis = affine.compose(full_to_an, np.diag([full_from_work, full_from_work, 1.0])[:2])
    crop_rgb = affine.warp(rgb, to_analysis, (n, n), border_value=(0, 0, 0))
    valid = affine.inside(to_analysis, (n, n), (w, h))
    clock.lap("crop")

    if client is not None:
        soft = affine.warp(client.astype(np.float32), full_to_an, (n, n))
        source = "client"
    elif s.face_parsing is not None:
        prob, photo_to_prob = s.face_parsing.hair_probability(rgb, lm_xy, cache)
        prob_to_analysis = affine.compose(to_analysis, affine.invert_affine(photo_to_prob))
        soft = affine.warp(prob, prob_to_analysis, (n, n)) * valid
        source = "face_parsing"
    else:  # at the 256 frame: the person segmentation's own resolution
        m = IMAGE_SIZE
        small = cv2.resize(crop_rgb, (m, m), interpolation=cv2.INTER_AREA) if n != m else crop_rgb
        valid_m = cv2.resize(valid.astype(np.uint8), (m, m), interpolation=cv2.INTER_NEAREST) > 0
        geometry = FaceGeometry.from_points(
            affine.apply_affine(head.crop, lm_xy * full_from_work), m
        )
        soft = default_hair(small, valid_m, geometry, cache, s.default_mask).hair
        if n != m:
            soft = cv2.resize(soft, (n, n), interpolation=cv2.INTER_LINEAR)
        source = "default"
    hair_an = soft > 0.5
    clock.lap("mask")

    grey = cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2GRAY)
    phi_256 = network_directions(grey, hair_an, s)
    hair_256 = cv2.resize(soft, (IMAGE_SIZE, IMAGE_SIZE), interpolation=cv2.INTER_AREA) > 0.5
    clock.lap("orientation")

    depth = body_depth(head.view, s.bust or _DEFAULT_BUST)
    bust_256 = np.isfinite(depth)
    label = np.where(hair_256, LABEL_HAIR, np.where(bust_256, LABEL_BODY, LABEL_BACKGROUND))
    image = encode(phi_256, label)
    clock.lap("label")

    hair_photo = affine.warp(soft, affine.invert_affine(full_to_an), (full_w, full_h)) > 0.5
    clock.lap("photo_mask")

    pngs: dict[str, bytes] = {}
    if debug_images:  # drawn on the working-resolution photo
        hair_work = hair_photo
        if decoded.scale != 1.0:
            hair_work = affine.warp(soft, affine.invert_affine(to_analysis), (w, h)) > 0.5
        spec_to_work = affine.compose(
            affine.invert_affine(to_analysis), np.diag([n / IMAGE_SIZE, n / IMAGE_SIZE, 1.0])[:2]
        )
        pngs = debug.render_all(
            rgb, hair_work, image, bust_256, spec_to_work, lm_xy, pose.PNP_INDICES, crop_rgb
        )
        clock.lap("debug")

    times = dict(clock.times)
    times["total"] = sum(times.values())
    return PreprocessResult(
        image=image,
        view=head.view,
        pose=head,
        hair_mask=hair_photo,
        mask_source=source,
        timings_ms=times,
        photo_size=(full_w, full_h),
        face_source=found.detection.source,
        debug_png=pngs,
    )


def network_directions(grey: np.ndarray, hair: np.ndarray, s: PreprocessSettings) -> np.ndarray:
    """The Gabor orientation of the hair in the analysis frame, at the network's 256 px.

    grey : (N, N) uint8 analysis-frame picture; hair : (N, N) bool region
    returns : (256, 256) float32 φ radians in [0, π) (SPEC §5); also what training's
        photo-made inputs use (training.synth.photo)
    """
    n = grey.shape[0]
    field_an = orientation_field.estimate_orientation(
        grey, hair, s.bank, s.min_confidence, s.smooth_sigma, s.fill_sigma,
        s.boundary_px * n / IMAGE_SIZE,
    )  # fmt: skip
    weight = hair * (0.05 + field_an.confidence)
    return orientation_field.downsample_field(field_an.phi, weight, IMAGE_SIZE)
