"""service.reconstruct: density grids, bilinear upsampling, refinement, push-out."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.scalp import cell_centres, grid_scalp, roots_at
from hairnet.strands import curvature, parallel_frames, smooth
from service.reconstruct import helix_kernels
from service.reconstruct.density import GridCache, bilinear_matrix, grid_side, upsample
from service.reconstruct.refine import RefineParams, reconstruct, refine_with_radius

BUST = Bust()
FAR = Bust(ellipsoids=BUST.ellipsoids + [100.0, 0, 0, 0, 0, 0])  # nothing to push out of


@pytest.fixture(scope="module")
def grids():
    return GridCache(BUST, grid_scalp(bust=BUST))


@pytest.mark.parametrize("n", [1, 100, 940, 1024, 9000, 30000])
def test_grid_has_exactly_n_valid_roots(grids, n):
    g = grids(n)
    assert g.count == n and g.roots.shape == (n, 3)
    assert len(np.unique(g.cells)) == n and (np.diff(g.cells) > 0).all()
    uu, vv = cell_centres(g.height, g.width)
    roots, _, valid = roots_at(uu.ravel()[g.cells], vv.ravel()[g.cells], BUST)
    assert valid.all()
    np.testing.assert_allclose(g.roots, roots, atol=1e-6)
    assert not BUST.inside(g.roots).any()


def test_grid_sizes_follow_the_paper(grids):
    assert grids(1024).height in (33, 34)  # ≈ 32×32 ≈ 1K (SPEC §6)
    assert 96 <= grids(9000).height <= 100  # 96×96 ≈ 9K
    assert 173 <= grids(30000).height <= 182  # 173×173 ≈ 30K
    assert grid_side(30000, 0.92) == 181


def test_grid_cache_reuses(grids):
    assert grids(777) is grids(777)


def test_bilinear_matrix_half_pixel():
    a = bilinear_matrix(64, 32)
    np.testing.assert_allclose(a.sum(axis=1), 1.0, atol=1e-6)
    # output centre (i + 0.5) / 64 maps to input coordinate (i + 0.5) / 2 − 0.5
    x = np.arange(32, dtype=np.float32)
    np.testing.assert_allclose(a @ x, np.clip((np.arange(64) + 0.5) / 2 - 0.5, 0, 31), atol=1e-5)


def test_upsample_matches_torch():
    import torch  # the [train] extra, installed with the tests

    f = np.random.default_rng(0).normal(size=(2, 5, 32, 32)).astype(np.float32)
    for h in (32, 34, 97, 173):
        ref = torch.nn.functional.interpolate(
            torch.from_numpy(f), size=(h, h), mode="bilinear", align_corners=False
        ).numpy()
        np.testing.assert_allclose(upsample(f, h, h), ref, atol=1e-5, rtol=1e-5)


def test_upsample_of_a_constant_is_constant():
    f = np.full((1, 3, 32, 32), 0.25, np.float32)
    np.testing.assert_allclose(upsample(f, 50, 70), 0.25, atol=1e-6)


def _hanging(n=50, p=100, seed=0):
    rng = np.random.default_rng(seed)
    roots = grid_scalp(bust=BUST).roots.reshape(-1, 3)[grid_scalp(bust=BUST).mask.ravel()][:n]
    t = np.linspace(0, 1, p)[None, :, None]
    offsets = np.concatenate([0.05 * np.sin(3 * t) + 0 * t, -0.4 * t, 0.02 * t], axis=2)
    offsets = np.broadcast_to(offsets, (n, p, 3)) + rng.normal(0, 0.002, (n, p, 3)) * t
    return offsets.astype(np.float32), roots


def _absolute(offsets, roots):
    s = offsets + roots[:, None]
    s[:, 0] = roots
    return s


def test_without_refinement_strands_are_root_plus_offset():
    offsets, roots = _hanging()
    offsets[:, 0] = 0.3  # whatever the net says for point 0, the root is the table's
    s = reconstruct(offsets, offsets[..., 0], roots, FAR, RefineParams(), refine=False)
    np.testing.assert_array_equal(s[:, 0], roots)
    np.testing.assert_allclose(s[:, 1:], offsets[:, 1:] + roots[:, None], atol=1e-6)


def test_smoothing_matches_the_core_smooth():
    offsets, roots = _hanging()
    params = RefineParams(smooth_sigma=1.5, curl_threshold=1.0)  # no curl
    s = reconstruct(offsets, np.zeros(offsets.shape[:2]), roots, FAR, params)
    np.testing.assert_allclose(s, smooth(_absolute(offsets, roots), 1.5), atol=1e-6)


def test_frames_match_the_core_parallel_frames():
    offsets, roots = _hanging()
    strand = _absolute(offsets, roots)[3].astype(np.float64)  # (p, 3)
    p = len(strand)
    t, normal = np.empty((3, p)), np.empty((3, p))
    helix_kernels.parallel_frames(np.ascontiguousarray(strand.T), t, normal, np.empty((9, p)))
    t_ref, n_ref, _ = parallel_frames(strand[None])
    np.testing.assert_allclose(t.T, t_ref[0], atol=1e-9)
    np.testing.assert_allclose(normal.T, n_ref[0], atol=1e-9)


def test_polynomial_cos_sin():
    x = np.linspace(0, np.pi / 2, 1001)
    c, s = np.array([helix_kernels._cos_sin(v) for v in x]).T
    assert np.abs(c - np.cos(x)).max() < 1e-7 and np.abs(s - np.sin(x)).max() < 1e-7


def test_curl_detail_adds_the_missing_curvature():
    offsets, roots = _hanging()
    own = curvature(_absolute(offsets, roots))
    target = own + 0.002  # ask for more curvature everywhere
    target[:, [0, -1]] = 0
    params = RefineParams(smooth_sigma=0, curl_threshold=0.0005, curl_period=0.03)
    curled, radius = refine_with_radius(offsets, target, roots, FAR, params)
    assert (radius > 0).mean() > 0.5 and radius.max() <= params.curl_max_radius
    gained = curvature(curled)[:, 20:80].mean() - own[:, 20:80].mean()
    assert 0.0005 < gained < 0.006
    np.testing.assert_array_equal(curled[:, 0], roots)  # roots stay put
    assert np.abs(radius[:, :3]).max() < radius[:, 20:].mean() / 4  # faded in at the root
    straight, r0 = refine_with_radius(offsets, own, roots, FAR, params)  # nothing missing
    np.testing.assert_allclose(straight, _absolute(offsets, roots), atol=1e-6)
    assert r0.max() == 0
    skipped, none = refine_with_radius(offsets, target, roots, FAR, params, keep_radius=False)
    np.testing.assert_array_equal(skipped, curled)  # the same strands without the radius
    assert none.shape == (0, offsets.shape[1])


def test_curl_phases_differ_between_strands_and_follow_the_seed():
    offsets, roots = _hanging()
    target = curvature(_absolute(offsets, roots)) + 0.002
    params = RefineParams(smooth_sigma=0, curl_period=0.03)
    a = reconstruct(offsets, target, roots, FAR, params, phase_seed=np.arange(len(roots)))
    b = reconstruct(offsets, target, roots, FAR, params, phase_seed=np.arange(len(roots)) + 1)
    assert np.abs(a - b).max() > 1e-3
    again = reconstruct(offsets, target, roots, FAR, params, phase_seed=np.arange(len(roots)))
    np.testing.assert_array_equal(a, again)  # the seed fixes the phase: answers repeat


def test_push_out_leaves_no_point_inside_and_keeps_roots():
    rng = np.random.default_rng(1)
    pts = rng.normal([0, 1.7, 0], [0.1, 0.2, 0.1], (200, 100, 3)).astype(np.float32)
    roots = np.repeat(grid_scalp(bust=BUST).roots[16, 16][None], 200, axis=0)
    pts[:, 0] = roots
    assert BUST.inside(pts[:, 1:]).mean() > 0.2
    out = reconstruct(pts - roots[:, None], np.zeros((200, 100)), roots, BUST, RefineParams(),
                      refine=False)  # fmt: skip
    assert not BUST.inside(out[:, 1:].reshape(-1, 3)).any()
    np.testing.assert_array_equal(out[:, 0], pts[:, 0])
    moved = np.linalg.norm(out - pts, axis=-1) > 1e-6
    assert not moved[~BUST.inside(pts, margin=0.001)].any()  # outside points do not move
    inside = BUST.inside(pts, margin=0.001)
    inside[:, 0] = False
    ref = BUST.push_out(pts[inside], 0.001 + 2e-6)  # the numpy reference rule
    np.testing.assert_allclose(out[inside], ref, atol=1e-6)


def test_threads_give_the_same_strands():
    offsets, roots = _hanging(n=50)
    offsets, roots = np.tile(offsets, (200, 1, 1)), np.tile(roots, (200, 1))  # 10,000 strands
    curv = curvature(_absolute(offsets, roots)) + 0.001
    one = reconstruct(offsets, curv, roots, BUST, RefineParams(), threads=1)
    two = reconstruct(offsets, curv, roots, BUST, RefineParams(), threads=2)
    np.testing.assert_array_equal(one, two)


def test_reconstruct_refine_and_not():
    offsets, roots = _hanging()
    curv = curvature(_absolute(offsets, roots)) + 0.001
    params = RefineParams()
    a = reconstruct(offsets, curv, roots, BUST, params, refine=True)
    b = reconstruct(offsets, curv, roots, BUST, params, refine=False)
    assert a.dtype == np.float32 and a.shape == offsets.shape
    assert not BUST.inside(a[:, 1:]).any() and not BUST.inside(b[:, 1:]).any()
    assert not np.allclose(a, b)


def test_decoder_layout_gives_the_same_strands():
    offsets, roots = _hanging(n=20)
    curv = curvature(_absolute(offsets, roots)) + 0.001
    cells = np.array([3, 4, 7, 8, 9, 12, 13, 14, 20, 21, 22, 23, 30, 31, 33, 35, 36, 38, 39, 40])
    positions = np.zeros((300, 41), np.float32)  # (3p, M): point j's axis d in row 3j + d
    positions[:, cells] = offsets.reshape(20, 300).T
    curv_map = np.zeros((100, 41), np.float32)
    curv_map[:, cells] = curv.T
    a = reconstruct(offsets, curv, roots, BUST, RefineParams(), phase_seed=cells)
    b = reconstruct(positions, curv_map, roots, BUST, RefineParams(), phase_seed=cells, cells=cells)
    np.testing.assert_array_equal(a, b)
