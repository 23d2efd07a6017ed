"""SPEC §4 camera: focal length, image orientation, view transforms."""

from __future__ import annotations

import numpy as np

from hairnet.camera import (
    FOCAL_PX,
    RANDOM_VIEW_BOUNDS,
    VIEW_NAMES,
    View,
    camera_matrix,
    model_matrix,
    pixel_rays,
    project,
    random_view,
    rotation,
)


def test_focal_length_matches_the_spec():
    assert abs(FOCAL_PX - 543.6) < 0.1


def test_head_centre_projects_near_the_image_centre_and_x_goes_right():
    px, depth = project(np.array([[0.0, 1.7, 0.0], [0.1, 1.7, 0.0], [0.0, 1.8, 0.0]]), View())
    np.testing.assert_allclose(px[0], [128, 128], atol=1e-9)
    assert abs(depth[0] - 1.3) < 1e-12
    assert px[1, 0] > 128  # world +x on the image's right
    assert px[2, 1] < 128  # up is toward row 0
    assert abs(px[1, 0] - 128 - FOCAL_PX * 0.1 / 1.3) < 1e-9


def test_view_order_is_translate_ry_rx_rz_drop():
    v = View(rx=10, ry=30, rz=-5, tx=0.05, ty=-0.02, tz=-0.3)
    m = model_matrix(v)
    p = np.array([0.02, 1.75, 0.05])
    q = m[:3, :3] @ (p - [0, 1.7, 0]) + [0.05, -0.02, -0.3]
    np.testing.assert_allclose(m[:3, :3] @ p + m[:3, 3], q, atol=1e-12)
    # yaw +90° turns the face (+z) toward +x
    r = model_matrix(View(ry=90))[:3, :3]
    np.testing.assert_allclose(r @ [0, 0, 1], [1, 0, 0], atol=1e-12)


def test_rotation_is_ry_then_rx_then_rz():
    def axis(k: int, deg: float) -> np.ndarray:  # right-handed rotation about axis k
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        i, j = [a for a in range(3) if a != k]
        r = np.eye(3)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        return r if k != 1 else r.T  # about y, z × x = y: the sine's sign flips

    for rx, ry, rz in [(10, 30, -5), (-25, 170, 28), (0, -90, 0), (3, 0, 0)]:
        v = View(rx=rx, ry=ry, rz=rz, tx=0.1, ty=-0.2, tz=-0.4)
        want = axis(1, ry) @ axis(0, rx) @ axis(2, rz)
        np.testing.assert_allclose(rotation(v), want, atol=1e-12)
        cam = camera_matrix(v)
        np.testing.assert_allclose(cam[:, :3], want, atol=1e-12)
        world = np.array([0.05, 1.8, 0.1])
        np.testing.assert_allclose(
            cam[:, :3] @ world + cam[:, 3],
            want @ (world - [0, 1.7, 0]) + [0.1, -0.2, -0.4 - 1.3],
            atol=1e-12,
        )


def test_pixel_rays_hit_the_points_that_project_to_their_pixel():
    v = View(rx=5, ry=-40, tz=-0.2)
    origin, dirs, depth_per_t = pixel_rays(v)
    t = 1.2
    world = origin + dirs[40, 200] * t
    px, depth = project(world[None], v)
    np.testing.assert_allclose(px[0], [200.5, 40.5], atol=1e-6)
    assert abs(depth[0] - t * depth_per_t[40, 200]) < 1e-9


def test_mirrored_view_sees_the_mirror_image():
    v = View(rx=7, ry=25, rz=4, tx=0.03, ty=0.01, tz=-0.2)
    p = np.array([[0.04, 1.8, 0.02]])
    a, _ = project(p, v)
    b, _ = project(p * [-1, 1, 1], v.mirrored())
    np.testing.assert_allclose(b[0, 0], 256 - a[0, 0], atol=1e-9)
    np.testing.assert_allclose(b[0, 1], a[0, 1], atol=1e-9)


def test_random_views_fill_their_stated_bounds_and_stay_inside():
    rng = np.random.default_rng(0)
    drawn = np.array([random_view(rng, long_hair=i % 2 == 1).as_array() for i in range(4000)])
    lo, hi = np.array(RANDOM_VIEW_BOUNDS).T
    assert VIEW_NAMES == ("rx", "ry", "rz", "tx", "ty", "tz")
    assert (drawn >= lo - 1e-6).all() and (drawn <= hi + 1e-6).all()
    # the bounds are the draws' own: each end is approached (within 3% of its range)
    span = hi - lo
    assert (drawn.min(0) < lo + 0.03 * span).all() and (drawn.max(0) > hi - 0.03 * span).all()
