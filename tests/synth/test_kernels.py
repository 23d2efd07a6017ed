"""The generator's compiled kernels agree with the core's numpy twins."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix, project, random_view
from hairnet.render import body_depth, visibility
from hairnet.strands import resample
from training.synth import kernels
from training.synth.sample_render import hair_zbuffer

VIEWS = [View(), View(ry=180), View(rx=-10, ry=60, rz=8, tx=0.05, ty=-0.04, tz=-0.3)] + [
    random_view(np.random.default_rng(i)) for i in range(3)
]


def _strands(n: int, p: int, seed: int) -> np.ndarray:
    """(n, p, 3) float32 random-walk polylines around the head, metres."""
    rng = np.random.default_rng(seed)
    roots = rng.uniform([-0.12, 1.65, -0.15], [0.12, 1.9, 0.15], (n, 1, 3))
    walk = np.cumsum(rng.normal(0.0, 0.004, (n, p, 3)) + [0.0, -0.003, 0.0], axis=1)
    return (roots + walk).astype(np.float32)


def test_compiled_resample_matches_the_core():
    x = np.cumsum(np.random.default_rng(0).uniform(0, 0.01, (40, 99, 3)), axis=1)
    np.testing.assert_allclose(kernels.resample(x, 100), resample(x, 100), atol=1e-12)


def test_compiled_push_out_matches_the_core():
    bust = Bust()
    pts = np.random.default_rng(1).uniform([-0.25, 1.0, -0.2], [0.25, 1.95, 0.2], (5000, 3))
    fast = pts.copy()
    kernels.push_out(fast, bust.ellipsoids, 0.001, 16)
    assert not bust.inside(fast).any()
    np.testing.assert_allclose(fast, bust.push_out(pts, 0.001), atol=1e-9)


def _integrate_numpy(roots, d0, comb, fall, jitter, h, stiff, rate, margin, bust, steps):
    """The growth step of `kernels.integrate`, vectorised over strands, with Bust.push_out."""
    p, d = roots.copy(), d0.copy()
    path = [p]
    for k in range(steps):
        arc = k * h
        x = np.clip((arc - stiff) / 0.08, 0.0, 1.0)
        g = (x * x * (3.0 - 2.0 * x))[:, None]
        w = np.sin(arc * 40.0 + jitter[:, 0] * 50.0)[:, None]
        t = (1.0 - g) * comb + g * fall + jitter * w
        t /= np.linalg.norm(t, axis=1, keepdims=True) + 1e-12
        d = d + rate[:, None] * (t - d)
        d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-12
        m = margin * np.minimum(arc / 0.03, 1.0)
        q = bust.push_out(p + h[:, None] * d, m, 2)
        d = (q - p) / np.linalg.norm(q - p, axis=1, keepdims=True)
        p = bust.push_out(p + h[:, None] * d, m, 2)
        path.append(p)
    return np.stack(path, axis=1)


def test_compiled_growth_matches_a_numpy_step():
    bust = Bust()
    rng = np.random.default_rng(2)
    n = 300
    u = rng.normal(size=(n, 3)) * [1.0, 0.3, 1.0] + [0.0, 1.0, 0.0]
    roots = bust.part("cranium")[:3] + 0.113 * u / np.linalg.norm(u, axis=1, keepdims=True)

    def unit(v):
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    args = (
        roots,
        unit(roots - bust.part("cranium")[:3]),  # d0: the normal, roughly
        unit(rng.normal(size=(n, 3)) * 0.3 + [0.0, -0.3, -1.0]),  # comb
        unit(np.tile([0.0, -1.0, -0.25], (n, 1))),  # fall
        unit(rng.normal(size=(n, 3))) * 0.03,  # jitter
        rng.uniform(0.001, 0.007, n),  # h: 0.1–0.7 m strands
        rng.uniform(0.02, 0.2, n),  # stiffness
        rng.uniform(0.05, 0.3, n),  # rate
        rng.uniform(0.0015, 0.02, n),  # margin
    )
    fast = kernels.integrate(*args, bust.ellipsoids, 99)
    slow = _integrate_numpy(*args, bust, 99)
    assert fast.shape == (n, 100, 3)
    assert (np.abs(slow[:, -1, 1] - slow[:, 0, 1]) > 0.05).mean() > 0.5  # they do grow
    np.testing.assert_allclose(fast, slow, atol=1e-9)


def test_compiled_clump_matches_numpy():
    rng = np.random.default_rng(3)
    path = rng.normal(size=(500, 100, 3))
    k = 12
    c = rng.integers(0, k - 2, 500)  # two clumps stay empty
    strength = 0.4
    # the numpy version it replaced: sort by clump, sum per clump, pull
    order = np.argsort(c, kind="stable")
    count = np.bincount(c, minlength=k)
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    used = count > 0
    mean = np.zeros((k, 100, 3))
    mean[used] = np.add.reduceat(path[order], starts[used], axis=0) / count[used, None, None]
    s = np.linspace(0.0, 1.0, 100)[None, :, None] ** 1.5
    expect = path + strength * s * (mean[c] - path)
    pull = strength * np.linspace(0.0, 1.0, 100) ** 1.5
    np.testing.assert_allclose(kernels.clump(path, c, k, pull), expect, atol=1e-12)


def _splat_numpy(strands: np.ndarray, view: View) -> tuple[np.ndarray, np.ndarray]:
    """Reference z-buffer: hairnet.camera.project, then every segment sampled at ≤ 0.7 px
    (as the kernel does), nearest sample wins, the earlier one on a tie; φ by
    hairnet.orientation.direction_angle of the segment's float32 pixel vector."""
    px, depth = project(strands, view)  # (n, p, 2), (n, p)
    seg = np.diff(px.astype(np.float32), axis=1)  # (n, p − 1, 2)
    phi_seg = orientation.direction_angle(seg[..., 0], seg[..., 1]).ravel()
    a, b = px[:, :-1].reshape(-1, 2), px[:, 1:].reshape(-1, 2)
    za, zb = depth[:, :-1].ravel(), depth[:, 1:].ravel()
    steps = np.clip(np.ceil(np.abs(b - a).max(axis=1) / 0.7), 1, 64).astype(np.int64)
    sid = np.repeat(np.arange(len(a)), steps)  # segment of each sample, in drawing order
    first = np.cumsum(steps) - steps
    t = (np.arange(len(sid)) - first[sid] + 0.5) / steps[sid]
    xy = a[sid] + (b - a)[sid] * t[:, None]
    z = za[sid] + (zb - za)[sid] * t
    col, row = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    ok = (z > 0) & (col >= 0) & (col < IMAGE_SIZE) & (row >= 0) & (row < IMAGE_SIZE)
    pix, z, sid = row[ok] * IMAGE_SIZE + col[ok], z[ok], sid[ok]
    win = np.lexsort((np.arange(len(z)), z, pix))  # per pixel: nearest, then earliest
    keep = np.r_[True, pix[win][1:] != pix[win][:-1]]
    zbuf = np.full(IMAGE_SIZE * IMAGE_SIZE, np.inf)
    phi = np.zeros(IMAGE_SIZE * IMAGE_SIZE, np.float32)
    zbuf[pix[win][keep]] = z[win][keep]
    phi[pix[win][keep]] = phi_seg[sid[win][keep]]
    return zbuf.reshape(IMAGE_SIZE, IMAGE_SIZE), phi.reshape(IMAGE_SIZE, IMAGE_SIZE)


@pytest.mark.parametrize("view", VIEWS)
def test_compiled_splat_matches_project_and_direction_angle(view):
    strands = _strands(400, 30, 4)
    slow_z, slow_phi = _splat_numpy(strands, view)
    fast_z, fast_phi = hair_zbuffer([strands], view)
    assert np.isfinite(slow_z).sum() > 2000
    # the same pixels are drawn: at most a sample on a pixel edge may round the other way
    assert (np.isfinite(fast_z) != np.isfinite(slow_z)).mean() < 1e-3
    both = np.isfinite(fast_z) & np.isfinite(slow_z)
    same = np.zeros_like(both)
    same[both] = np.abs(fast_z[both] - slow_z[both]) < 1e-12
    assert same[both].mean() > 0.999
    np.testing.assert_allclose(fast_phi[both & same], slow_phi[both & same], atol=1e-6)
    # two strand sets drawn in turn are their concatenation drawn at once
    half_z, half_phi = hair_zbuffer([strands[:150], strands[150:]], view)
    np.testing.assert_array_equal(half_z, fast_z)
    np.testing.assert_array_equal(half_phi, fast_phi)


@pytest.mark.parametrize("view", VIEWS)
@pytest.mark.parametrize("size", [IMAGE_SIZE, 64])
def test_compiled_body_depth_matches_the_core(view, size):
    bust = Bust()
    fast = kernels.body_depth(camera_matrix(view), FOCAL_PX, bust.ellipsoids, size, IMAGE_SIZE)
    slow = body_depth(view, bust, size)
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(slow))
    hit = np.isfinite(slow)
    assert hit.mean() > 0.05
    np.testing.assert_allclose(fast[hit], slow[hit], rtol=1e-10)


@pytest.mark.parametrize("view", VIEWS)
def test_compiled_visibility_matches_the_core(view):
    bust = Bust()
    points = _strands(200, 50, 5)
    zbuf = np.minimum(body_depth(view, bust), _splat_numpy(points, view)[0])
    flat = points.reshape(-1, 3)
    fast = kernels.visibility(flat, camera_matrix(view), FOCAL_PX, zbuf, 0.05)
    slow = visibility(flat, view, zbuf)
    assert 0.05 < slow.mean() < 0.95
    assert (fast != slow).mean() < 1e-3  # only a point on a pixel edge may differ
