"""Head pose from face landmarks: a SPEC `View` and the crop into the 256×256 SPEC frame.

1. `solvePnP` of 11 rigid face-mesh landmarks against their 3D positions on the project's
   bust (`FACE_POINTS`, SPEC world frame), with a pinhole camera guessed for the photo
   (focal = `focal_factor` × the photo's long side, centred principal point).
2. The rotation is made *apparent*: the rotation of the head relative to the line of
   sight (to the rotation pivot, world (0, 1.7, 0)) in the photo, re-applied around the
   line of sight to the pivot's place in the SPEC camera. An off-centre head in a wide
   photo thus keeps its look, not its raw angles.
3. The SPEC view takes that rotation (rx, ry, rz of `M = T·R_y·R_x·R_z·T(0, −1.7, 0)`)
   and a fixed translation `target` (by default the middle of the training ranges of both
   short and long hair), so the head appears where and as large as the renders put it.
4. The crop is the 2D similarity (scale, rotation, shift; least squares) that takes the
   photo landmarks onto the same bust points projected with that view
   (`hairnet.camera.project`). Roll beyond the training range (±15°) is taken out by a
   rotation about the viewing axis, which the crop's in-plane rotation then supplies.

Frames: OpenCV's camera has y down and looks along +z; the SPEC camera has y up and looks
along −z; `F = diag(1, −1, −1)` takes one to the other, so `R_view = F · R_cv`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from hairnet.camera import CAMERA_Z, HEAD_DROP, View, project

# 3D positions of face-mesh landmarks on the bust, SPEC world frame, metres.
# Measured with the shipped face-mesh model (its 3D output) on the two frontal test
# portraits, averaged and made left/right symmetric, scaled to a 9.0 cm outer-eye-corner
# distance (adult mean) and placed with the nasion (168) at (0, 1.773, 0.100): 10.7 cm
# below the top of the SPEC scalp (y 1.88), about what adult head height (vertex–gnathion,
# ~22 cm) less face height (nasion–gnathion, ~11 cm) leaves; forehead and nasion on
# the front of the bust's cranium. (At 11.5 cm, the first placement, the scalp of both
# portraits was drawn above their hair: docs/BENCHMARKS.md.) Mouth corners are left out:
# they move with the expression.
FACE_POINTS: dict[int, tuple[float, float, float]] = {
    33: (-0.0450, 1.7663, 0.0793),  # right eye, outer corner
    263: (0.0450, 1.7663, 0.0793),  # left eye, outer corner
    133: (-0.0172, 1.7653, 0.0846),  # right eye, inner corner
    362: (0.0172, 1.7653, 0.0846),  # left eye, inner corner
    168: (0.0, 1.7730, 0.1000),  # nasion (between the eyes)
    1: (0.0, 1.7330, 0.1246),  # nose tip
    2: (0.0, 1.7262, 0.1096),  # below the nose
    152: (0.0, 1.6627, 0.0925),  # chin
    10: (0.0, 1.8130, 0.0925),  # top of the face oval (forehead)
    234: (-0.0655, 1.7424, 0.0287),  # right side of the face
    454: (0.0655, 1.7424, 0.0287),  # left side of the face
}
PNP_INDICES = tuple(FACE_POINTS)

# middle of the SPEC §4 training ranges that short (ty ±0.1, tz −0.4…0) and long hair
# (ty −0.05…0.1, tz −0.6…−0.1) share
DEFAULT_TARGET = (0.0, 0.025, -0.25)
TRAINING_ROLL_DEG = 15.0

_F = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class HeadPose:
    """view : SPEC view of the head (degrees, metres);
    crop : (2, 3) float64 continuous affine map, photo px → 256-px SPEC frame px;
    crop_scale : SPEC px per photo px; crop_rotation_deg : in-plane rotation of the crop,
    counter-clockwise on screen (non-zero when the roll exceeds the training range);
    yaw, pitch, roll : apparent head angles, degrees (ry, rx, rz before any roll went
    into the crop);
    residual_px : RMS distance, SPEC px, between the photo landmarks mapped by `crop` and
    the bust points projected with `view`."""

    view: View
    crop: np.ndarray
    crop_scale: float
    crop_rotation_deg: float
    yaw: float
    pitch: float
    roll: float
    residual_px: float

    def to_dict(self) -> dict:
        return {
            "view": self.view.as_array().round(4).tolist(),
            "yaw": round(self.yaw, 2),
            "pitch": round(self.pitch, 2),
            "roll": round(self.roll, 2),
            "crop_scale": round(self.crop_scale, 5),
            "crop_rotation_deg": round(self.crop_rotation_deg, 2),
            "residual_px": round(self.residual_px, 3),
        }


def face_points_world() -> np.ndarray:
    """(11, 3) float64 bust landmark positions in `PNP_INDICES` order, metres."""
    return np.array([FACE_POINTS[i] for i in PNP_INDICES], np.float64)


def euler_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """(rx, ry, rz) degrees with r = R_y(ry) · R_x(rx) · R_z(rz) (the SPEC order)."""
    rx = math.asin(float(np.clip(-r[1, 2], -1.0, 1.0)))
    ry = math.atan2(r[0, 2], r[2, 2])
    rz = math.atan2(r[1, 0], r[1, 1])
    return math.degrees(rx), math.degrees(ry), math.degrees(rz)


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ray_rotation(d: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking the optical axis (0, 0, 1) onto direction d."""
    d = np.asarray(d, np.float64) / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s, c = np.linalg.norm(axis), float(z @ d)
    if s < 1e-12:
        return np.eye(3)
    rvec = axis / s * math.atan2(s, c)
    return cv2.Rodrigues(rvec)[0]


def similarity_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares 2D similarity (Umeyama) taking src onto dst.

    src, dst : (n, 2) float
    returns : (2, 3) float64
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    cov = b.T @ a / len(src)
    u, sv, vt = np.linalg.svd(cov)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    scale = float((sv * np.diag(d)).sum() / (a**2).sum(axis=1).mean())
    m = np.hstack([scale * rot, (md - scale * rot @ ms)[:, None]])
    return m


def estimate_pose(
    landmarks_xy: np.ndarray,
    image_size: tuple[int, int],
    focal_factor: float = 1.2,
    target: tuple[float, float, float] = DEFAULT_TARGET,
    max_roll_deg: float = TRAINING_ROLL_DEG,
) -> HeadPose:
    """Head pose and SPEC crop of one face.

    landmarks_xy : (468, 2) float, continuous photo px (face-mesh order)
    image_size : (width, height) of the photo, px
    focal_factor : focal length of the assumed photo camera / the photo's long side
    target : (tx, ty, tz) metres of the SPEC view the head is placed at
    max_roll_deg : |rz| kept in the view; the rest goes into the crop's rotation
    returns : HeadPose
    """
    w, h = image_size
    f = focal_factor * max(w, h)
    k = np.array([[f, 0.0, w / 2], [0.0, f, h / 2], [0.0, 0.0, 1.0]])
    pivot = np.array([0.0, HEAD_DROP, 0.0])
    obj = face_points_world() - pivot
    img = np.asarray(landmarks_xy, np.float64)[list(PNP_INDICES)]
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:  # pragma: no cover - SQPnP returns a solution for any 3+ points
        ok, rvec, tvec = cv2.solvePnP(obj, img, k, None, flags=cv2.SOLVEPNP_EPNP)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, None, rvec, tvec)
    r_cv = cv2.Rodrigues(rvec)[0]

    # rotation relative to the line of sight to the pivot (the model matrix's rotation
    # centre, which sits at t in the SPEC scene), moved onto the SPEC line of sight
    r_apparent = _ray_rotation(tvec.reshape(3)).T @ r_cv
    t = np.asarray(target, np.float64)
    r_cv_spec = _ray_rotation(_F @ (t - np.array([0.0, 0.0, CAMERA_Z]))) @ r_apparent
    r_view = _F @ r_cv_spec
    rx, ry, rz = euler_from_matrix(r_view)
    roll = rz
    # roll beyond the training range: turn the head about the viewing axis (what an
    # in-plane rotation of the crop does exactly) until R_z is within range
    for _ in range(8):
        excess = rz - float(np.clip(rz, -max_roll_deg, max_roll_deg))
        if abs(excess) < 1e-3:
            break
        r_view = _rot_z(-excess) @ r_view
        rx, ry, rz = euler_from_matrix(r_view)
    view = View(rx, ry, float(np.clip(rz, -max_roll_deg, max_roll_deg)), *map(float, t))

    # crop: photo landmarks onto the bust landmarks as the SPEC camera sees them
    spec_px, _ = project(face_points_world(), view)
    crop = similarity_fit(img, spec_px)
    mapped = img @ crop[:, :2].T + crop[:, 2]
    residual = float(np.sqrt(((mapped - spec_px) ** 2).sum(axis=1).mean()))
    scale = float(math.sqrt(abs(np.linalg.det(crop[:, :2]))))
    rotation = -math.degrees(math.atan2(crop[1, 0], crop[0, 0]))  # counter-clockwise, y up
    pitch, yaw, _ = euler_from_matrix(_F @ r_cv_spec)
    return HeadPose(view, crop, scale, rotation, yaw, pitch, roll, residual)
