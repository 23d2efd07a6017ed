"""Face detection, offline: where the faces of a photo are, before any landmark.

Main detector: the MediaPipe short-range face detector (BlazeFace, 128×128 letterboxed
input, 896 SSD anchors, 6 keypoints), converted to ONNX (`model_sessions.py`). Fallback: OpenCV's
frontal-face Haar cascade. Boxes and keypoints are continuous photo px (`affine`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import model_sessions

DETECTOR_SIZE = 128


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
    rgb: np.ndarray, cache: model_sessions.SessionCache, min_score: float = 0.5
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
    sess = cache.get(model_sessions.MEDIAPIPE_DIR / model_sessions.FACE_DETECTOR)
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
