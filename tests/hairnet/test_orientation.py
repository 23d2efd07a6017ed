"""SPEC §5 encoding and the doubled-angle smoothing."""

from __future__ import annotations

import numpy as np

from hairnet import orientation as o


def test_encode_decode_round_trip_and_ranges():
    rng = np.random.default_rng(0)
    phi = rng.uniform(0, np.pi, (32, 32)).astype(np.float32)
    label = rng.choice([0.0, 0.5, 1.0], (32, 32)).astype(np.float32)
    img = o.encode(phi, label)
    assert img.shape == (3, 32, 32) and img.min() >= 0 and img.max() <= 1
    assert np.abs(img[:2][:, label != 1.0]).max() == 0
    back, lab = o.decode(img)
    hair = label == 1.0
    assert np.abs(o.angle_difference(back[hair], phi[hair])).max() < 1e-5
    np.testing.assert_array_equal(lab, label)


def test_direction_angle_counts_counter_clockwise_with_y_up():
    # one pixel right and one row *up* (row index decreases) is 45°
    assert abs(o.direction_angle(np.float32(1), np.float32(-1)) - np.pi / 4) < 1e-6
    # undirected: the opposite vector is the same direction
    assert abs(o.direction_angle(np.float32(-1), np.float32(1)) - np.pi / 4) < 1e-6
    assert abs(o.direction_angle(np.float32(0), np.float32(1)) - np.pi / 2) < 1e-6


def test_official_tool_png_layout_is_b_g_r():
    phi = np.full((4, 4), 0.3, np.float32)
    label = np.array([[1, 1, 0.5, 0]] * 4, np.float32)
    img = o.encode(phi, label)
    bgr = o.to_bgr8(img)
    assert bgr[0, 0, 2] == 255 and bgr[0, 2, 2] == 128 and bgr[0, 3, 2] == 0  # R = label
    assert bgr[0, 0, 0] == round((0.5 + 0.5 * np.cos(0.3)) * 255)  # B = channel 0
    back = o.from_bgr8(bgr)
    np.testing.assert_array_equal(back[2], label)
    assert np.abs(back[:2] - img[:2]).max() < 1 / 255


def test_smoothing_averages_undirected_angles_across_the_wrap():
    phi = np.where(np.arange(64)[None, :] % 2 == 0, 0.02, np.pi - 0.02).astype(np.float32)
    phi = np.repeat(phi, 64, axis=0)
    out = o.smooth_directions(phi, np.ones_like(phi), 2.0)
    # 0.02 and π − 0.02 are both nearly horizontal: the mean is horizontal, not vertical
    assert o.angle_difference(out[32, 32], 0.0) < 0.01


def test_smoothing_fills_pixels_without_weight():
    phi = np.full((32, 32), 1.0, np.float32)
    w = np.ones_like(phi)
    w[10:14, 10:14] = 0
    phi[10:14, 10:14] = 0.0
    out = o.smooth_directions(phi, w, 1.5)
    assert abs(out[12, 12] - 1.0) < 1e-3


def test_label_shares_average_each_cell():
    label = np.zeros((256, 256), np.float32)
    label[:128, :64] = o.LABEL_HAIR  # the top left quarter's left half
    label[200:, :] = o.LABEL_BODY
    hair = o.label_shares(label, o.LABEL_HAIR, 2)
    np.testing.assert_allclose(hair, [[0.5, 0.0], [0.0, 0.0]], atol=1e-6)
    body = o.label_shares(label, o.LABEL_BODY, 16)
    assert body.shape == (16, 16)
    np.testing.assert_allclose(body[:12], 0.0, atol=1e-6)
    np.testing.assert_allclose(body[13:], 1.0, atol=1e-6)
    np.testing.assert_allclose(body[12], 0.5, atol=1e-6)  # rows 192–207: 200–207 are body
