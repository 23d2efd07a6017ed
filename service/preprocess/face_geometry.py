"""Face regions in the analysis frame, from the face landmarks (`FaceGeometry`).

The analysis frame is the SPEC 256×256 crop (`pose.HeadPose.crop`) scaled to N×N px; the
hair masks (`default_mask`) take their samples and priors from these regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import face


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
