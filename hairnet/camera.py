"""The synthetic camera and view transforms of SPEC §4.

World frame (SPEC §1): y up, the face looks toward +z, metres. The camera sits at
(0, 0, 1.3) looking toward -z with y up, so world +x appears on the image's right.
A view moves the *bust and hair* (not the camera) with

    M = T(t) · R_y(ry) · R_x(rx) · R_z(rz) · T(0, -1.7, 0)

Pixel coordinates are (col, row) with row 0 at the top of the image and pixel centres
at integer + 0.5, as OpenCV draws them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

IMAGE_SIZE = 256
CAMERA_Z = 1.3
FOV_Y_DEG = 26.5
FOCAL_PX = (IMAGE_SIZE / 2) / math.tan(math.radians(FOV_Y_DEG) / 2)  # ≈ 543.6 px
HEAD_DROP = 1.7  # metres: T(0, -1.7, 0) brings the head near the optical axis


@dataclass(frozen=True)
class View:
    """One view: rotations in degrees, translation in metres (SPEC §4)."""

    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0
    tx: float = 0.0
    ty: float = 0.0
    tz: float = 0.0

    def as_array(self) -> np.ndarray:
        """(6,) float32: rx, ry, rz (degrees), tx, ty, tz (metres)."""
        return np.array([self.rx, self.ry, self.rz, self.tx, self.ty, self.tz], np.float32)

    @classmethod
    def from_array(cls, a: np.ndarray) -> View:
        return cls(*(float(x) for x in np.asarray(a).reshape(6)))

    def mirrored(self) -> View:
        """The view that sees the x-mirrored scene as the mirror image of this one."""
        return View(self.rx, -self.ry, -self.rz, -self.tx, self.ty, self.tz)


FRONT = View()
VIEW_NAMES = tuple(f.name for f in fields(View))
# (low, high) of every view `random_view` can draw, per VIEW_NAMES (short and long hair)
RANDOM_VIEW_BOUNDS = ((-15.0, 15.0), (-90.0, 90.0), (-15.0, 15.0), (-0.1, 0.1), (-0.1, 0.1),
                      (-0.6, 0.0))  # fmt: skip


def random_view(rng: np.random.Generator, long_hair: bool = False) -> View:
    """A random training view with the ranges of SPEC §4.

    long_hair : bool
        Longest strand > 0.8 m: the view is moved down and back so that the tips stay
        in the picture.
    """
    rx, rz = rng.uniform(-15.0, 15.0, size=2)
    ry = rng.uniform(-90.0, 90.0)
    tx = rng.uniform(-0.1, 0.1)
    if long_hair:
        ty, tz = rng.uniform(-0.05, 0.1), rng.uniform(-0.6, -0.1)
    else:
        ty, tz = rng.uniform(-0.1, 0.1), rng.uniform(-0.4, 0.0)
    return View(float(rx), float(ry), float(rz), float(tx), float(ty), float(tz))


def rotation(view: View) -> np.ndarray:
    """(3, 3) float64 R_y(ry) · R_x(rx) · R_z(rz), multiplied out (a view search builds
    thousands of cameras a request)."""
    cx, sx = math.cos(math.radians(view.rx)), math.sin(math.radians(view.rx))
    cy, sy = math.cos(math.radians(view.ry)), math.sin(math.radians(view.ry))
    cz, sz = math.cos(math.radians(view.rz)), math.sin(math.radians(view.rz))
    return np.array(
        [
            [cy * cz + sy * sx * sz, sy * sx * cz - cy * sz, sy * cx],
            [cx * sz, cx * cz, -sx],
            [cy * sx * sz - sy * cz, sy * sz + cy * sx * cz, cy * cx],
        ]
    )


def camera_matrix(view: View) -> np.ndarray:
    """(3, 4) float64 [R | t]: world point p → camera point R · p + t, metres (the form
    compiled kernels take)."""
    cam = np.empty((3, 4))
    cam[:, :3] = rotation(view)
    cam[:, 3] = cam[:, 1] * -HEAD_DROP + [view.tx, view.ty, view.tz - CAMERA_Z]  # R·drop + t
    return cam


def model_matrix(view: View) -> np.ndarray:
    """(4, 4) float64 matrix M that takes world points into the camera's scene (the
    camera matrix before the camera's own offset of CAMERA_Z)."""
    m = np.eye(4)
    m[:3] = camera_matrix(view)
    m[2, 3] += CAMERA_Z
    return m


def to_camera(points: np.ndarray, view: View) -> np.ndarray:
    """World points to camera coordinates (camera at the origin looking toward -z).

    points : (..., 3) float, metres, world frame
    returns : (..., 3) float64, metres; depth is -z
    """
    cam = camera_matrix(view)
    pts = np.asarray(points)
    flat = pts.reshape(-1, 3).astype(np.float64, copy=False)
    p = flat @ cam[:, :3].T  # a 2D product runs as one BLAS call, much faster than a batched one
    p += cam[:, 3]
    return p.reshape(pts.shape)


def project(points: np.ndarray, view: View) -> tuple[np.ndarray, np.ndarray]:
    """Perspective projection of world points into the 256×256 image.

    points : (..., 3) float, metres, world frame
    returns : pixels (..., 2) float64 as (col, row), row 0 at the top;
              depth (...,) float64, metres in front of the camera (> 0 when visible)
    """
    c = to_camera(points, view)
    depth = -c[..., 2]
    safe = np.where(depth > 1e-6, depth, 1e-6)
    col = IMAGE_SIZE / 2 + FOCAL_PX * c[..., 0] / safe
    row = IMAGE_SIZE / 2 - FOCAL_PX * c[..., 1] / safe
    return np.stack([col, row], axis=-1), depth


def pixel_rays(view: View, size: int = IMAGE_SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays through every pixel centre, expressed in the *world* frame.

    size : rays on a size×size grid covering the same 256-px image (size < 256 is coarser)
    returns : origin (3,) float64; directions (size, size, 3) float64, unit length,
              row-major image order, so that world point = origin + t · direction;
              depth_per_t (size, size) float64, the camera depth of one metre along a ray
    """
    m = model_matrix(view)
    r, t = m[:3, :3], m[:3, 3]
    scale = IMAGE_SIZE / size
    idx = (np.arange(size) + 0.5) * scale
    col, row = np.meshgrid(idx, idx)
    d_cam = np.stack(
        [(col - IMAGE_SIZE / 2) / FOCAL_PX, -(row - IMAGE_SIZE / 2) / FOCAL_PX, -np.ones_like(col)],
        axis=-1,
    )
    d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
    # camera origin is (0, 0, CAMERA_Z) in scene coordinates; scene = R·world + t
    origin = r.T @ (np.array([0.0, 0.0, CAMERA_Z]) - t)
    return origin, d_cam @ r, -d_cam[..., 2]  # d_cam @ r is R^T·d for each ray
