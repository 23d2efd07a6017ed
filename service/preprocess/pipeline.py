"""The preprocessing entry points: photo → SPEC §5 orientation image, and orientation uploads.

`preprocess(image_bytes, mask_bytes=None, settings)` runs, timing each stage:

    decode       intake.decode_image (limits from the header, EXIF, → RGB)
    face         face.find_face (BlazeFace + face mesh, Haar fallback)
    pose         pose.estimate_pose → View + similarity crop photo → SPEC 256 frame
    crop         the photo resampled into the analysis frame (the SPEC crop at N×N px)
    mask         hair mask: client mask > face-parsing model > built-in default
    orientation  Gabor bank on the analysis crop, diffusion, averaging down to 256×256
    label        hairnet.render.body_depth at the view (0.5), hair over it (1.0), encode
    photo_mask   the hair mask back at photo resolution
    debug        (only with debug=True) the PNGs of `debug.render_all`

`orientation_upload(png_bytes)` reads a 256×256 PNG stored as the official HairNet tools
store it (B = ch0, G = ch1, R = label) into the same (3, 256, 256) float32 input.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import IMAGE_SIZE, View
from hairnet.orientation import LABEL_BACKGROUND, LABEL_BODY, LABEL_HAIR, encode, from_bgr8
from hairnet.render import body_depth

from . import affine, debug, errors, face, intake, models, orientation_field, pose
from .default_mask import DefaultMaskSettings, default_hair
from .face_geometry import FaceGeometry
from .face_parsing import FaceParsingModel


@dataclass(frozen=True)
class PreprocessSettings:
    """Everything the preprocessing can be tuned by; defaults are the service's.

    limits : upload limits checked before decoding
    threads : onnxruntime intra-op threads per session (OpenCV's are the caller's)
    analysis_size : N, side of the analysis frame (the SPEC crop at N/256 × resolution)
    focal_factor : assumed photo focal length / photo long side (pose.estimate_pose)
    target : (tx, ty, tz) metres, where the head is placed in the SPEC view
    max_roll_deg : roll kept in the view (the training range); the rest rotates the crop
    min_detection_score, min_landmark_score : face acceptance thresholds
    refine_landmarks : run the face mesh again on its own ROI (a second pass, steadier pose)
    use_haar : try the Haar cascade when BlazeFace finds no face
    face_parsing : optional pluggable model (mask source b)
    default_mask : tuning of the built-in hair mask (source c)
    bank : the Gabor filter bank; min_confidence, smooth/fill sigmas: see
           orientation_field.estimate_orientation (sigmas in analysis px);
           boundary_px : depth (256-frame px) over which the hair outline is distrusted
    bust : the bust rendered into the label channel (None: the project's default bust)
    max_work_pixels : larger JPEGs are decoded at a reduced DCT scale (the hair mask is
           still returned at full resolution); None: always decode in full
    """

    limits: intake.IntakeLimits = field(default_factory=intake.IntakeLimits)
    threads: int = 2
    analysis_size: int = 512
    focal_factor: float = 1.2
    target: tuple[float, float, float] = pose.DEFAULT_TARGET
    max_roll_deg: float = pose.TRAINING_ROLL_DEG
    min_detection_score: float = 0.5
    min_landmark_score: float = 0.5
    refine_landmarks: bool = True
    use_haar: bool = True
    face_parsing: FaceParsingModel | None = None
    default_mask: DefaultMaskSettings = field(default_factory=DefaultMaskSettings)
    bank: orientation_field.FilterBank = field(default_factory=orientation_field.FilterBank)
    min_confidence: float = 0.35
    smooth_sigma: float = 1.0
    fill_sigma: float = 6.0
    boundary_px: float = 3.0
    bust: Bust | None = None
    max_work_pixels: int | None = 4_000_000

    def __post_init__(self) -> None:
        if self.analysis_size % IMAGE_SIZE or not 256 <= self.analysis_size <= 1024:
            raise ValueError("analysis_size must be 256, 512, 768 or 1024")

    @classmethod
    def with_face_parsing(cls, path: str | Path, **parsing: object) -> PreprocessSettings:
        """Settings whose mask source b is the ONNX model at `path` (see face_parsing.py)."""
        return cls(face_parsing=FaceParsingModel(Path(path), **parsing))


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
    cache: models.SessionCache | None = None,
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
    cache = cache or models.default_cache(s.threads)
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
    to_analysis = _compose(full_to_an, np.diag([full_from_work, full_from_work, 1.0])[:2])
    crop_rgb = affine.warp(rgb, to_analysis, (n, n), border_value=(0, 0, 0))
    valid = affine.inside(to_analysis, (n, n), (w, h))
    clock.lap("crop")

    if client is not None:
        soft = affine.warp(client.astype(np.float32), full_to_an, (n, n))
        source = "client"
    elif s.face_parsing is not None:
        prob, photo_to_prob = s.face_parsing.hair_probability(rgb, lm_xy, cache)
        prob_to_analysis = _compose(to_analysis, affine.invert_affine(photo_to_prob))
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
        spec_to_work = _compose(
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


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(2, 3) affine a ∘ b (b first)."""
    a3 = np.vstack([a, [0.0, 0.0, 1.0]])
    b3 = np.vstack([b, [0.0, 0.0, 1.0]])
    return (a3 @ b3)[:2]


def orientation_upload(png_bytes: bytes, limits: intake.IntakeLimits | None = None) -> np.ndarray:
    """An `input=orientation` upload → the (3, 256, 256) float32 network input.

    The PNG must be 256×256 with three colour channels stored as the official HairNet
    tools store their orientation images: blue = ch0 (0.5 + 0.5 cos φ), green = ch1
    (sin φ), red = label (hairnet.orientation.to_bgr8). An alpha channel is ignored, EXIF
    is not applied (those tools write none).

    raises : intake errors for unreadable bytes; InvalidOrientationImage for another
             format, size or channel count, or no hair pixel
    """
    limits = limits or intake.IntakeLimits(min_side=1)
    fmt, (w, h) = intake.check_bytes(png_bytes, limits)
    if fmt != "PNG":
        raise errors.InvalidOrientationImage(
            f"an orientation image must be a PNG (lossless), not {fmt}"
        )
    if (w, h) != (IMAGE_SIZE, IMAGE_SIZE):
        raise errors.InvalidOrientationImage(
            f"an orientation image must be {IMAGE_SIZE}×{IMAGE_SIZE} pixels, not {w}×{h}"
        )
    im = intake.open_image(png_bytes, fmt, (w, h))
    if im.mode not in ("RGB", "RGBA"):
        raise errors.InvalidOrientationImage(
            f"an orientation image must have 3 colour channels (8-bit RGB), not mode {im.mode}"
        )
    rgb = np.asarray(im.convert("RGB"), np.uint8)
    image = from_bgr8(np.ascontiguousarray(rgb[..., ::-1]))
    if not (image[2] == LABEL_HAIR).any():
        raise errors.InvalidOrientationImage(
            "the orientation image has no hair pixel (red channel ≥ 192 nowhere)"
        )
    return image
