"""`PreprocessSettings`: everything the photo preprocessing (`photo_input`) is tuned by."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hairnet.bust import Bust
from hairnet.camera import IMAGE_SIZE

from . import intake, orientation_field, pose
from .default_mask import DefaultMaskSettings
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
