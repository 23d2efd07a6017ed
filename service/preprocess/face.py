"""The face of a portrait: its 468-point face landmarks, offline (`find_face`).

The detections of `face_detection` (BlazeFace, Haar fallback) seed the MediaPipe face mesh
(192×192 rotated crop → 468 landmarks, converted to ONNX: `model_sessions.py`), whose face score
then decides.

All coordinates here are *continuous* photo pixels (x right, y down, pixel centres at
integer + 0.5, as in `hairnet.camera`; the maps and warps are in `affine`).

Landmark indices used by the rest of the package (MediaPipe face mesh numbering; "right"
is the subject's right, on the image's left in an unmirrored photo): 33/263 outer eye
corners, 133/362 inner eye corners, 1 nose tip, 61/291 mouth corners, 152 chin, 10 top
of the face oval, 234/454 face sides; `FACE_OVAL` is the closed outline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import face_detection, model_sessions
from .affine import apply_affine, invert_affine, roi_affine, warp
from .face_detection import FaceDetection

# closed outline of the face in the MediaPipe face mesh, clockwise from the forehead
FACE_OVAL = (
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
    152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
)  # fmt: skip
RIGHT_EYE_OUTER, LEFT_EYE_OUTER = 33, 263
RIGHT_BROW = (70, 63, 105, 66, 107)
LEFT_BROW = (336, 296, 334, 293, 300)

LANDMARK_SIZE = 192
ROI_SCALE = 1.5  # MediaPipe's face ROI: 1.5 × the long side of the box


@dataclass(frozen=True)
class FaceLandmarks:
    """points : (468, 3) float32 — x, y in photo px, z relative depth in px (toward the
    camera negative); score : face presence in [0, 1]; roi : (centre (2,), side px, angle
    radians) of the crop the model saw."""

    points: np.ndarray
    score: float
    roi: tuple[np.ndarray, float, float] = field(repr=False)

    @property
    def xy(self) -> np.ndarray:
        """(468, 2) float64, photo px."""
        return self.points[:, :2].astype(np.float64)

    def face_height(self) -> float:
        """Distance forehead (10) – chin (152), photo px."""
        return float(np.linalg.norm(self.xy[10] - self.xy[152]))


# ---------------------------------------------------------------- landmarks
def roi_from_detection(det: FaceDetection) -> tuple[np.ndarray, float, float]:
    """(centre (2,), side px, angle radians) of the landmark crop for a detection.

    BlazeFace: box centre, 1.5 × its long side, rotated so the eyes are level. Haar boxes
    are taller (brow to chin) and unrotated: 1.3 × their side, centre moved down 5 %.
    """
    x0, y0, x1, y1 = det.box
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    if det.keypoints is None:
        centre[1] += 0.05 * (y1 - y0)
        return centre, 1.3 * det.size, 0.0
    d = det.keypoints[1] - det.keypoints[0]  # right eye → left eye
    return centre, ROI_SCALE * det.size, math.atan2(d[1], d[0])


def roi_from_landmarks(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The tracking ROI of the face mesh: eyes level, 1.5 × the landmarks' extent."""
    xy = np.asarray(points, np.float64)[:, :2]
    d = xy[LEFT_EYE_OUTER] - xy[RIGHT_EYE_OUTER]
    angle = math.atan2(d[1], d[0])
    c, s = math.cos(angle), math.sin(angle)
    local = xy @ np.array([[c, -s], [s, c]])  # coordinates along / across the eye line
    lo, hi = local.min(0), local.max(0)
    centre_local = (lo + hi) / 2
    centre = np.array([[c, -s], [s, c]]) @ centre_local
    return centre, ROI_SCALE * float((hi - lo).max()), angle


def face_landmarks(
    rgb: np.ndarray, roi: tuple[np.ndarray, float, float], cache: model_sessions.SessionCache
) -> FaceLandmarks:
    """Run the face mesh on one ROI.

    rgb : (H, W, 3) uint8
    roi : (centre, side, angle) from `roi_from_detection` / `roi_from_landmarks`
    returns : FaceLandmarks in photo px
    """
    centre, side, angle = roi
    m = roi_affine(centre, side, angle, LANDMARK_SIZE)
    crop = warp(rgb, m, (LANDMARK_SIZE, LANDMARK_SIZE), border_value=(0, 0, 0))
    x = crop.astype(np.float32)[None] / 255.0
    sess = cache.get(model_sessions.MEDIAPIPE_DIR / model_sessions.FACE_LANDMARKS)
    lm, flag = sess.run(["landmarks", "face_flag"], {"image": x})
    pts = lm.reshape(468, 3).astype(np.float64)
    inv = invert_affine(m)
    xy = apply_affine(inv, pts[:, :2])
    z = pts[:, 2] * side / LANDMARK_SIZE
    score = float(1.0 / (1.0 + np.exp(-float(flag.reshape(-1)[0]))))
    return FaceLandmarks(np.column_stack([xy, z]).astype(np.float32), score, roi)


@dataclass(frozen=True)
class Face:
    """The face the preprocessing works with: detection, landmarks, how it was found."""

    detection: FaceDetection
    landmarks: FaceLandmarks


def find_face(
    rgb: np.ndarray,
    cache: model_sessions.SessionCache,
    min_detection_score: float = 0.5,
    min_landmark_score: float = 0.5,
    refine: bool = True,
    use_haar: bool = True,
) -> Face | None:
    """The main face of a portrait: the largest face the landmark model accepts.

    Candidates come from BlazeFace, then (if none is accepted) from the Haar cascade.
    With `refine`, the landmarks are run a second time on the ROI the first landmarks give
    (MediaPipe's tracking step), which centres and levels the crop exactly.

    returns : Face, or None when no candidate passes the landmark face score
    """
    candidates = face_detection.detect_blazeface(rgb, cache, min_detection_score)
    candidates.sort(key=lambda d: -d.size)
    tried_haar = False
    while True:
        for det in candidates[:3]:
            lms = face_landmarks(rgb, roi_from_detection(det), cache)
            if lms.score < min_landmark_score:
                continue
            if refine:
                again = face_landmarks(rgb, roi_from_landmarks(lms.points), cache)
                if again.score >= min_landmark_score:
                    lms = again
            return Face(det, lms)
        if tried_haar or not use_haar:
            return None
        candidates, tried_haar = face_detection.detect_haar(rgb), True
