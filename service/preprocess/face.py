"""Face detection and the 468-point face landmarks, offline.

Main path: the MediaPipe short-range face detector (BlazeFace, 128×128 letterboxed input,
896 SSD anchors, 6 keypoints) and the MediaPipe face mesh (192×192 rotated crop → 468
landmarks), both converted to ONNX (`models.py`). Fallback detector: OpenCV's frontal-face
Haar cascade; its box seeds the same landmark model, whose face score then decides.

All coordinates here are *continuous* photo pixels (x right, y down, pixel centres at
integer + 0.5, as in `hairnet.camera`); `to_cv_affine` converts an affine map to the
integer-centre convention of `cv2.warpAffine`.

Landmark indices used by the rest of the package (MediaPipe face mesh numbering; "right"
is the subject's right, on the image's left in an unmirrored photo): 33/263 outer eye
corners, 133/362 inner eye corners, 1 nose tip, 61/291 mouth corners, 152 chin, 10 top
of the face oval, 234/454 face sides; `FACE_OVAL` is the closed outline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import models

# closed outline of the face in the MediaPipe face mesh, clockwise from the forehead
FACE_OVAL = (
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
    152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
)  # fmt: skip
RIGHT_EYE_OUTER, LEFT_EYE_OUTER = 33, 263
RIGHT_BROW = (70, 63, 105, 66, 107)
LEFT_BROW = (336, 296, 334, 293, 300)

DETECTOR_SIZE = 128
LANDMARK_SIZE = 192
ROI_SCALE = 1.5  # MediaPipe's face ROI: 1.5 × the long side of the box


@dataclass(frozen=True)
class FaceDetection:
    """box : (4,) float64 x0, y0, x1, y1, photo px; score : [0, 1];
    keypoints : (6, 2) float64 photo px (right eye, left eye, nose tip, mouth, right ear,
    left ear) or None (Haar); source : 'blazeface' | 'haar'."""

    box: np.ndarray
    score: float
    keypoints: np.ndarray | None
    source: str

    @property
    def size(self) -> float:
        return float(max(self.box[2] - self.box[0], self.box[3] - self.box[1]))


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


# ---------------------------------------------------------------- geometry helpers
def to_cv_affine(m: np.ndarray) -> np.ndarray:
    """A (2, 3) affine map between continuous coordinates (pixel centres at +0.5) as the
    (2, 3) float64 matrix `cv2.warpAffine` wants (pixel centres at integers)."""
    m = np.asarray(m, np.float64)
    out = m.copy()
    out[:, 2] = m[:, 2] + 0.5 * m[:, :2].sum(axis=1) - 0.5
    return out


def invert_affine(m: np.ndarray) -> np.ndarray:
    """(2, 3) → (2, 3) inverse of an affine map."""
    a = np.vstack([np.asarray(m, np.float64), [0.0, 0.0, 1.0]])
    return np.linalg.inv(a)[:2]


def apply_affine(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """pts : (..., 2) → (..., 2) float64."""
    pts = np.asarray(pts, np.float64)
    return pts @ np.asarray(m)[:, :2].T + np.asarray(m)[:, 2]


def warp(
    image: np.ndarray,
    m: np.ndarray,
    size: tuple[int, int],
    interpolation: int = cv2.INTER_LINEAR,
    border_value: float | tuple = 0,
) -> np.ndarray:
    """Resample `image` with the continuous-coordinate affine map `m` (source → target).

    A map that shrinks by more than 1.5× first cuts the source down to the part the target
    sees and area-averages it (cv2.INTER_AREA) to 1.5× the target's scale, so that large
    photos neither alias into the small model inputs nor cost a full-size blur.

    size : (width, height) of the target
    """
    m = np.asarray(m, np.float64)
    scale = math.sqrt(abs(np.linalg.det(m[:, :2])))
    if scale < 1 / 1.5 and interpolation != cv2.INTER_NEAREST:
        h, w = image.shape[:2]
        tw, th = size
        corners = apply_affine(invert_affine(m), [[0, 0], [tw, 0], [0, th], [tw, th]])
        x0, y0 = np.floor(corners.min(0)).astype(int) - 2
        x1, y1 = np.ceil(corners.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 - x0 >= 2 and y1 - y0 >= 2:  # else the target sees nothing of the image
            f = 1.5 * scale
            sw, sh = max(1, round((x1 - x0) * f)), max(1, round((y1 - y0) * f))
            image = cv2.resize(image[y0:y1, x0:x1], (sw, sh), interpolation=cv2.INTER_AREA)
            fx, fy = sw / (x1 - x0), sh / (y1 - y0)
            # target = m(p) with p = q / (fx, fy) + (x0, y0) for q in the reduced image
            m = np.hstack([m[:, :2] / [fx, fy], (m[:, :2] @ [x0, y0] + m[:, 2])[:, None]])
    return cv2.warpAffine(
        image,
        to_cv_affine(m),
        size,
        flags=interpolation,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border_value,
    )


def inside(m: np.ndarray, size: tuple[int, int], source_size: tuple[int, int]) -> np.ndarray:
    """(H, W) bool of a warp target: True where the pixel centre maps inside the source.

    m : (2, 3) continuous map source → target; size : target (width, height);
    source_size : (width, height)
    """
    inv = invert_affine(m)
    tw, th = size
    xs = np.arange(tw, dtype=np.float64) + 0.5
    ys = np.arange(th, dtype=np.float64) + 0.5
    sx = inv[0, 0] * xs[None, :] + inv[0, 1] * ys[:, None] + inv[0, 2]
    sy = inv[1, 0] * xs[None, :] + inv[1, 1] * ys[:, None] + inv[1, 2]
    return (sx >= 0) & (sx < source_size[0]) & (sy >= 0) & (sy < source_size[1])


def roi_affine(centre: np.ndarray, side: float, angle: float, out: int) -> np.ndarray:
    """(2, 3) continuous map photo → crop of `out`×`out` px: a square of `side` photo px
    centred at `centre`, rotated by `angle` (radians, image axes, y down) so that the
    direction (cos angle, sin angle) becomes the crop's +x."""
    c, s = math.cos(angle), math.sin(angle)
    k = out / side
    rot = np.array([[c, s], [-s, c]]) * k
    t = np.array([out / 2, out / 2]) - rot @ np.asarray(centre, np.float64)
    return np.hstack([rot, t[:, None]])


# ---------------------------------------------------------------- detection
def _anchors() -> np.ndarray:
    """(896, 2) float32 anchor centres of the short-range detector, normalised x, y.

    SSD anchors as configured for this model: strides 8, 16, 16, 16 on a 128 input, i.e.
    a 16×16 grid with 2 anchors a cell then an 8×8 grid with 6, fixed unit anchor size.
    """
    out = []
    for grid, per_cell in ((16, 2), (8, 6)):
        ys, xs = np.mgrid[0:grid, 0:grid]
        centres = np.stack([(xs + 0.5) / grid, (ys + 0.5) / grid], axis=-1).reshape(-1, 1, 2)
        out.append(np.repeat(centres, per_cell, axis=1).reshape(-1, 2))
    return np.concatenate(out).astype(np.float32)


ANCHORS = _anchors()


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x0 = np.maximum(box[0], boxes[:, 0])
    y0 = np.maximum(box[1], boxes[:, 1])
    x1 = np.minimum(box[2], boxes[:, 2])
    y1 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / np.maximum(area + areas - inter, 1e-12)


def _weighted_nms(
    boxes: np.ndarray, kps: np.ndarray, scores: np.ndarray, iou: float = 0.3
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """MediaPipe-style weighted NMS: overlapping candidates are averaged by score."""
    order = np.argsort(-scores)
    boxes, kps, scores = boxes[order], kps[order], scores[order]
    out = []
    alive = np.ones(len(scores), bool)
    for i in range(len(scores)):
        if not alive[i]:
            continue
        group = alive & (_iou(boxes[i], boxes) > iou)
        group[i] = True
        w = scores[group][:, None]
        out.append(
            (
                (boxes[group] * w).sum(0) / w.sum(),
                (kps[group] * w[:, :, None]).sum(0) / w.sum(),
                float(scores[i]),
            )
        )
        alive &= ~group
    return out


def detect_blazeface(
    rgb: np.ndarray, cache: models.SessionCache, min_score: float = 0.5
) -> list[FaceDetection]:
    """Faces found by the short-range detector, best first.

    rgb : (H, W, 3) uint8
    returns : detections with box and keypoints in photo px
    """
    h, w = rgb.shape[:2]
    scale = DETECTOR_SIZE / max(h, w)
    rw, rh = max(1, round(w * scale)), max(1, round(h * scale))
    small = cv2.resize(rgb, (rw, rh), interpolation=cv2.INTER_AREA)
    ox, oy = (DETECTOR_SIZE - rw) // 2, (DETECTOR_SIZE - rh) // 2
    x = np.zeros((DETECTOR_SIZE, DETECTOR_SIZE, 3), np.float32)  # letterbox: 0 in [-1, 1]
    x[oy : oy + rh, ox : ox + rw] = small.astype(np.float32) / 127.5 - 1.0
    sess = cache.get(models.MEDIAPIPE_DIR / models.FACE_DETECTOR)
    reg, raw = sess.run(["regressors", "scores"], {"image": x[None]})
    reg, raw = reg[0], raw[0, :, 0]
    scores = 1.0 / (1.0 + np.exp(-np.clip(raw.astype(np.float64), -100.0, 100.0)))
    keep = scores >= min_score
    if not keep.any():
        return []
    reg, scores, anc = reg[keep], scores[keep], ANCHORS[keep]
    # regressors are in 128-px units relative to the anchor centre
    cxy = reg[:, 0:2] / DETECTOR_SIZE + anc
    half = reg[:, 2:4] / DETECTOR_SIZE / 2
    boxes = np.hstack([cxy - half, cxy + half]) * DETECTOR_SIZE
    kps = (reg[:, 4:16].reshape(-1, 6, 2) / DETECTOR_SIZE + anc[:, None, :]) * DETECTOR_SIZE
    sx, sy = rw / w, rh / h  # back to photo px
    boxes = (boxes - [ox, oy, ox, oy]) / [sx, sy, sx, sy]
    kps = (kps - [ox, oy]) / [sx, sy]
    found = _weighted_nms(boxes.astype(np.float64), kps.astype(np.float64), scores)
    return [FaceDetection(b, s, k, "blazeface") for b, k, s in found]


def detect_haar(rgb: np.ndarray) -> list[FaceDetection]:
    """Frontal faces by OpenCV's Haar cascade (fallback), largest first; score is 0.5."""
    h, w = rgb.shape[:2]
    scale = min(1.0, 360 / max(h, w))
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    if scale < 1.0:
        grey = cv2.resize(grey, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
    grey = cv2.equalizeHist(grey)
    cascade = _haar_cascade()
    min_side = max(24, int(0.08 * min(grey.shape)))
    rects = cascade.detectMultiScale(grey, 1.1, 5, minSize=(min_side, min_side))
    out = []
    for x, y, rw, rh in sorted(np.asarray(rects).reshape(-1, 4).tolist(), key=lambda r: -r[2]):
        box = np.array([x, y, x + rw, y + rh], np.float64) / scale
        out.append(FaceDetection(box, 0.5, None, "haar"))
    return out


_CASCADE = None


def _haar_cascade():
    global _CASCADE
    if _CASCADE is None:
        _CASCADE = cv2.CascadeClassifier(
            cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
        )
    return _CASCADE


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
    rgb: np.ndarray, roi: tuple[np.ndarray, float, float], cache: models.SessionCache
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
    sess = cache.get(models.MEDIAPIPE_DIR / models.FACE_LANDMARKS)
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
    cache: models.SessionCache,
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
    candidates = detect_blazeface(rgb, cache, min_detection_score)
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
        candidates, tried_haar = detect_haar(rgb), True
