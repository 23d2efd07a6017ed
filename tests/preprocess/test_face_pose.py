"""Face detection, landmarks and head pose on real photos, plus exact synthetic round trips."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, project
from service.preprocess import errors, face, face_detection, pose, preprocess


def _iou(a, b) -> float:
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    area = lambda r: (r[2] - r[0]) * (r[3] - r[1])  # noqa: E731
    return inter / (area(a) + area(b) - inter)


@pytest.fixture(scope="module")
def astro_face(astronaut, cache):
    found = face.find_face(astronaut, cache)
    assert found is not None
    return found


# ---------------------------------------------------------------- detection and landmarks
def test_blazeface_agrees_with_haar_on_astronaut(astronaut, cache):
    dets = face_detection.detect_blazeface(astronaut, cache)
    haar = face_detection.detect_haar(astronaut)
    assert len(dets) == 1 and dets[0].score > 0.8
    assert len(haar) >= 1
    assert _iou(dets[0].box, haar[0].box) > 0.6  # two independent detectors, one face


def test_landmarks_are_anatomically_ordered(astro_face):
    xy = astro_face.landmarks.xy
    assert astro_face.landmarks.score > 0.9
    # unmirrored photo: the subject's right eye (33) is on the image's left
    assert xy[33, 0] < xy[133, 0] < xy[362, 0] < xy[263, 0]
    assert xy[10, 1] < xy[168, 1] < xy[1, 1] < xy[152, 1]  # forehead, nasion, nose, chin
    assert xy[33, 0] < xy[1, 0] < xy[263, 0]
    box = astro_face.detection.box
    inside = (xy[:, 0] > box[0] - 20) & (xy[:, 0] < box[2] + 20) & (xy[:, 1] > box[1] - 25)
    assert inside.mean() > 0.97


def test_haar_fallback_gives_the_same_landmarks(astronaut, cache, astro_face, monkeypatch):
    monkeypatch.setattr(face_detection, "detect_blazeface", lambda *a, **k: [])
    found = face.find_face(astronaut, cache)
    assert found is not None and found.detection.source == "haar"
    err = np.linalg.norm(found.landmarks.xy - astro_face.landmarks.xy, axis=1)
    assert np.median(err) < 2.0


def test_hopper_portrait_has_a_face(hopper_jpeg, cache):
    from service.preprocess import intake

    rgb = intake.decode_image(hopper_jpeg).rgb
    found = face.find_face(rgb, cache)
    assert found is not None and found.detection.source == "blazeface"
    xy = found.landmarks.xy
    assert 150 < xy[1, 0] < 360 and 180 < xy[1, 1] < 300  # nose tip near the image centre


@pytest.mark.parametrize("which", ["rocket", "noise", "flat"])
def test_no_face_found(which, rocket_jpeg, cache):
    from .conftest import encode

    if which == "rocket":
        data = rocket_jpeg
    elif which == "noise":
        data = encode(np.random.default_rng(1).integers(0, 256, (384, 384, 3), np.uint8))
    else:
        data = encode(np.full((300, 300, 3), 128, np.uint8))
    with pytest.raises(errors.NoFaceFound, match=r"^no face was found in the photo$") as e:
        preprocess(data, cache=cache)
    assert e.value.code == "no_face" and e.value.status == 422


# ---------------------------------------------------------------- pose: exact round trips
def _spec_photo_landmarks(view: View) -> np.ndarray:
    """(468, 2) landmarks of a 256-px 'photo' taken by the SPEC camera itself."""
    px, _ = project(pose.face_points_world(), view)
    lm = np.zeros((468, 2))
    lm[list(pose.PNP_INDICES)] = px
    return lm


@pytest.mark.parametrize(
    "angles", [(0, 0, 0), (10, -30, 5), (-12, 60, -10), (14, 85, 12), (-5, -70, 0)]
)
def test_pose_round_trip_in_the_spec_camera(angles):
    t = pose.DEFAULT_TARGET
    truth = View(*angles, *t)
    hp = pose.estimate_pose(
        _spec_photo_landmarks(truth), (IMAGE_SIZE, IMAGE_SIZE), FOCAL_PX / IMAGE_SIZE, t
    )
    assert np.allclose(hp.view.as_array(), truth.as_array(), atol=0.05)
    assert np.allclose(hp.crop, [[1, 0, 0], [0, 1, 0]], atol=1e-3)  # identity crop
    assert hp.residual_px < 0.01


def test_pose_is_independent_of_photo_scale_and_shift():
    """A bigger photo of the same face (scaled ×3, shifted) gives the same view; the crop
    undoes the scale and shift."""
    truth = View(8, 25, -4, *pose.DEFAULT_TARGET)
    lm = _spec_photo_landmarks(truth)
    big = lm * 3 + [100, 40]  # continuous coordinates: the 768-px photo, shifted
    size = (3 * IMAGE_SIZE + 200, 3 * IMAGE_SIZE + 80)
    centre_like = pose.estimate_pose(big, size, FOCAL_PX * 3 / max(size), pose.DEFAULT_TARGET)
    mapped = big @ centre_like.crop[:, :2].T + centre_like.crop[:, 2]
    assert abs(centre_like.crop_scale - 1 / 3) < 0.01
    assert np.abs(mapped - lm)[list(pose.PNP_INDICES)].max() < 1.0
    assert abs(centre_like.yaw - 25) < 2.5 and abs(centre_like.pitch - 8) < 2.5


def test_excess_roll_goes_into_the_crop():
    truth = View(0, 10, 40, *pose.DEFAULT_TARGET)
    hp = pose.estimate_pose(
        _spec_photo_landmarks(truth), (IMAGE_SIZE, IMAGE_SIZE), FOCAL_PX / IMAGE_SIZE
    )
    assert abs(hp.roll - 40) < 0.1 and hp.view.rz == pytest.approx(15.0)
    assert abs(hp.crop_rotation_deg - (-25.0)) < 1.0  # the crop turns the head back by 25°
    assert hp.residual_px < 0.15  # nearly exact: a roll about the line of sight is in-plane


# ---------------------------------------------------------------- pose: real photos
def _pose_of(rgb, cache) -> pose.HeadPose:
    found = face.find_face(rgb, cache)
    assert found is not None
    return pose.estimate_pose(found.landmarks.xy, (rgb.shape[1], rgb.shape[0]))


def test_astronaut_pose_is_near_frontal(astronaut, cache):
    hp = _pose_of(astronaut, cache)
    assert abs(hp.yaw) < 10 and abs(hp.roll) < 8 and abs(hp.pitch) < 15
    assert hp.residual_px < 1.5  # landmarks fit the bust points within 1.5 px of 256
    assert hp.view.as_array()[3:] == pytest.approx(pose.DEFAULT_TARGET, abs=1e-6)


def test_mirrored_photo_mirrors_yaw_and_roll(astronaut, cache):
    a = _pose_of(astronaut, cache)
    b = _pose_of(np.ascontiguousarray(astronaut[:, ::-1]), cache)
    assert abs(a.yaw + b.yaw) < 3.0
    assert abs(a.roll + b.roll) < 3.0
    assert abs(a.pitch - b.pitch) < 2.0


def test_rotated_photo_changes_roll_only(astronaut, cache):
    a = _pose_of(astronaut, cache)
    m = cv2.getRotationMatrix2D((256, 256), 12, 1.0)  # content turns 12° counter-clockwise
    rotated = cv2.warpAffine(astronaut, m, (512, 512), borderMode=cv2.BORDER_REPLICATE)
    b = _pose_of(rotated, cache)
    assert abs((b.roll - a.roll) - 12) < 2.0
    assert abs(b.yaw - a.yaw) < 3.0 and abs(b.pitch - a.pitch) < 3.0


def test_hair_sits_on_the_bust_head(astronaut_result):
    """Where the pose puts the head: the astronaut's hair top in the SPEC frame is within
    a few pixels of the top of the bust's cranium, as in the training renders."""
    label = astronaut_result.image[2]
    rows = np.nonzero((label == 1.0).any(axis=1))[0]
    top_hair = rows.min()
    view = astronaut_result.view
    px, _ = project(np.array([[0.0, 1.877, -0.008]]), view)  # cranium top (bust.py)
    assert abs(top_hair - px[0, 1]) < 10
    cols = np.nonzero(label[top_hair + 10] == 1.0)[0]
    assert abs(cols.mean() - px[0, 0]) < 12  # and centred over it


def test_the_crown_is_drawn_under_the_hair(astronaut_result):
    """The bust's crown roots (y > 1.80 m) projected in the pose's view fall on the
    astronaut's hair region: the face sits on the bust at an adult's height below the
    vertex (`pose.FACE_POINTS`; at the first placement, 8 mm lower, 10 % lay above it)."""
    from hairnet.bust import Bust
    from hairnet.scalp import grid_scalp

    scalp = grid_scalp(bust=Bust())
    roots = scalp.roots.reshape(-1, 3)[scalp.mask.reshape(-1)]
    crown = roots[roots[:, 1] > 1.80].astype(np.float64)
    px, _ = project(crown, astronaut_result.view)
    col, row = np.clip(np.floor(px).astype(int), 0, IMAGE_SIZE - 1).T
    hair = astronaut_result.image[2] == 1.0
    assert hair[row, col].mean() > 0.97
