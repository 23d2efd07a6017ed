"""The fitting stage (service/reconstruct/fit.py) on synthetic hair whose input is
changed, so that each test fails when the fitting does not follow the input."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import View
from hairnet.render import body_depth
from hairnet.scalp import grid_scalp
from service.reconstruct import fit, refine
from service.reconstruct import reprojection as rp
from service.schemas import InterpolateResponse, ReconstructResponse
from tests.service.svc_helpers import assert_error, png_bytes, upload, validated

VIEW = View(tz=-0.25)
BUST = Bust()


@pytest.fixture(scope="module")
def hair():
    """(n, 100, 3) strands: out along the scalp normal, then down and toward +x (a side
    sweep), 30 cm; their cells on the 32×32 grid."""
    scalp = grid_scalp(bust=BUST)
    cells = np.flatnonzero(scalp.mask.reshape(-1))
    roots = scalp.roots.reshape(-1, 3)[cells].astype(np.float64)
    normals = scalp.normals.reshape(-1, 3)[cells].astype(np.float64)
    s = np.linspace(0.0, 1.0, 100)[None, :, None]
    down = np.array([0.35, -1.0, 0.15])
    down /= np.linalg.norm(down)
    bend = np.minimum(s / 0.1, 1.0)
    direction = (1 - bend) * normals[:, None] + bend * down
    steps = direction / np.linalg.norm(direction, axis=-1, keepdims=True) * (0.3 / 99)
    strands = roots[:, None] + np.concatenate(
        [np.zeros_like(steps[:, :1]), steps[:, 1:]], 1
    ).cumsum(1)
    strands = BUST.push_out(strands, 0.002)
    strands[:, 0] = roots
    return strands.astype(np.float32), cells


def _input(strands, view=VIEW) -> np.ndarray:
    """The SPEC §5 input of strands: rendered hair (and its directions) over the bust."""
    body = body_depth(view, BUST)
    region, phi = rp.render_hair(strands, view, BUST, body)
    phi = orientation.smooth_directions(phi, (phi != 0).astype(np.float32), 1.0)
    label = np.where(region, 1.0, np.where(np.isfinite(body), 0.5, 0.0))
    return orientation.encode(phi, label)


def _mirror(image: np.ndarray) -> np.ndarray:
    """The input seen in a mirror: columns reversed, directions φ → π − φ."""
    phi, label = orientation.decode(image[:, :, ::-1])
    return orientation.encode(np.pi - phi, label)


def _final(strands, cells, image, fitted=True):
    if fitted:
        strands = fit.fit_strands(strands, 32, 32, cells, image, VIEW, BUST)
    offsets = strands - strands[:, :1]
    curv = np.zeros(strands.shape[:2], np.float32)
    return refine.reconstruct(offsets, curv, strands[:, 0], BUST, refine.RefineParams())


def test_cut_region_takes_the_strands_out_of_it(hair):
    strands, cells = hair
    image = _input(strands)
    cut = image.copy()
    rows = np.arange(256)[:, None] >= 150  # the lower part of the hair is removed
    gone = rows & (image[2] == 1.0)
    cut[:2, gone] = 0.0
    cut[2, gone] = 0.0
    before = rp.reprojection(_final(strands, cells, cut, fitted=False), cut, VIEW, BUST)
    answer = _final(strands, cells, cut)
    after = rp.reprojection(answer, cut, VIEW, BUST)
    assert after["iou"] > before["iou"] + 0.1, (before, after)
    drawn, _ = rp.render_hair(answer, VIEW, BUST)
    unfitted, _ = rp.render_hair(_final(strands, cells, cut, fitted=False), VIEW, BUST)
    # strands hidden behind the cut ones keep the network's shape and show through there
    assert (drawn & gone).sum() < 0.6 * (unfitted & gone).sum()


def test_mirrored_input_turns_the_sweep(hair):
    strands, cells = hair
    mirrored = _mirror(_input(strands))
    before = rp.reprojection(_final(strands, cells, mirrored, fitted=False), mirrored, VIEW, BUST)
    answer = _final(strands, cells, mirrored)
    after = rp.reprojection(answer, mirrored, VIEW, BUST)
    assert after["orientation_deg"] < before["orientation_deg"] - 5, (before, after)
    assert after["iou"] > before["iou"], (before, after)
    # the visible strands now sweep toward −x, as the mirrored picture does
    tips = answer[:, -1, 0] - answer[:, 0, 0]
    unfitted = strands[:, -1, 0] - strands[:, 0, 0]
    front = strands[:, 0, 2] > 0.0
    assert np.median(tips[front]) < np.median(unfitted[front]) - 0.02


def test_retrace_follows_a_mirrored_field_further(hair):
    """One pass leaves the outline's bends and the far turns of a mirrored sweep off the
    field; `retrace` traces and draws to the outline once more."""
    from service.reconstruct.fit_params import FitParams

    strands, cells = hair
    mirrored = _mirror(_input(strands))
    errors = []
    for retrace in (False, True):
        s = fit.fit_strands(
            strands, 32, 32, cells, mirrored, VIEW, BUST, FitParams(retrace=retrace)
        )
        answer = refine.reconstruct(
            s - s[:, :1], np.zeros(s.shape[:2], np.float32), s[:, 0], BUST, refine.RefineParams()
        )
        errors.append(rp.reprojection(answer, mirrored, VIEW, BUST)["orientation_deg"])
    assert errors[1] < errors[0] - 5, errors


def _screened(steps, target, weight):
    from service.reconstruct.field_kernels import screened_factors, screened_solve

    n = len(steps)
    cp, inv, out = np.empty(n), np.empty(n), np.empty((n, 2))
    screened_factors(weight, n, cp, inv)
    screened_solve(0.0, 0.0, steps, target, n, weight, out, cp, inv, np.empty(n))
    return out


def test_screened_path_balances_steps_against_the_prediction():
    """`screened_solve`: a light tether follows the steps, a heavy one the prediction."""
    steps = np.tile([1.0, 0.0], (5, 1))  # the field says: along columns
    target = np.stack([np.zeros(5), np.arange(1.0, 6.0)], axis=1)  # predicted: along rows
    np.testing.assert_allclose(_screened(steps, target, 1e-6), np.cumsum(steps, axis=0), atol=1e-3)
    np.testing.assert_allclose(_screened(steps, target, 1e6), target, atol=1e-3)
    out = _screened(steps, target, 0.05)
    assert 0.5 < out[-1, 0] < 4.5 and 0.5 < out[-1, 1] < 4.5  # in between


@pytest.mark.parametrize("n", [1, 2, 7])
def test_screened_solve_is_the_least_squares_path(n):
    """The factored solve against the normal equations written out: the path x_1..x_n
    minimising Σ |x_k − x_k−1 − d_k−1|² + w Σ |x_k − t_k|² (x_0 = 0)."""
    rng = np.random.default_rng(n)
    steps, target, w = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), 0.3
    diff = np.eye(n) - np.eye(n, k=-1)  # row k: x_k − x_k−1
    a = diff.T @ diff + w * np.eye(n)
    expected = np.linalg.solve(a, diff.T @ steps + w * target)
    np.testing.assert_allclose(_screened(steps, target, w), expected, atol=1e-9)


def test_untouched_trace_keeps_the_prediction_point_for_point(hair):
    """Steps never turned, nothing pulled or extended: the fitted strands are the
    (smoothed) prediction, each point where it was (the resampling keeps its spacing)."""
    strands, cells = hair
    image = _mirror(_input(strands))
    params = fit.FitParams(max_deviation_deg=180.0, extend_fraction=0.0, pull_sigma=-1.0)
    plan = fit.plan_guides(32, 32, cells, params)
    c = fit.change(plan, strands, image, VIEW, BUST, params)
    assert c.traced > 100
    moved = c.offsets(np.flatnonzero(c.moving))
    assert np.abs(moved).max() < 1e-4


def test_same_input_changes_little(hair):
    strands, cells = hair
    image = _input(strands)
    moved = fit.fit_strands(strands, 32, 32, cells, image, VIEW, BUST)
    assert np.median(np.linalg.norm(moved - strands, axis=-1)) < 0.01


def test_empty_hair_region_leaves_strands_unchanged(hair):
    strands, cells = hair
    image = _input(strands)
    image[:2] = 0.0
    image[2][image[2] == 1.0] = 0.5
    out = fit.fit_strands(strands, 32, 32, cells, image, VIEW, BUST)
    assert out.tobytes() == strands.tobytes()


def test_unseen_strands_keep_their_shape_exactly(hair):
    strands, cells = hair
    back = View(ry=180.0, tz=-0.25)
    image = _input(strands, back)
    out = fit.fit_strands(strands, 32, 32, cells, image, back, BUST)
    # seen from behind, the front of the scalp is hidden: its strands stay bitwise
    same = (out == strands).all(axis=(1, 2))
    assert same[strands[:, 0, 2] > 0.07].mean() > 0.9


def test_dense_grid_uses_guides_and_moves_everything_near_them(hair):
    strands, cells = hair
    image = _mirror(_input(strands))
    dense = grid_scalp(96, 96, BUST)
    dcells = np.flatnonzero(dense.mask.reshape(-1))
    roots = dense.roots.reshape(-1, 3)[dcells]
    # dense strands: each the nearest coarse strand moved to its root
    near = np.argmin(((roots[:, None] - strands[None, :, 0]) ** 2).sum(-1), axis=1)
    dstrands = (strands[near] - strands[near, :1] + roots[:, None]).astype(np.float32)
    params = fit.FitParams(push_max=0.0)  # the flow alone: the outline bends strands too
    plan = fit.plan_guides(96, 96, dcells, params)
    assert 800 < len(plan.strands) < 1024
    coarse = fit.plan_guides(96, 96, dcells, fit.FitParams(guide_side=16))
    assert 200 < len(coarse.strands) < 256 and coarse.table.shape == (16, 16)
    out = fit.fit_strands(dstrands, 96, 96, dcells, image, VIEW, BUST, params)
    before = rp.reprojection(dstrands, image, VIEW, BUST)["orientation_deg"]
    assert rp.reprojection(out, image, VIEW, BUST)["orientation_deg"] < before - 5


def test_fitted_answer_is_outside_the_bust(hair):
    strands, cells = hair
    answer = _final(strands, cells, _mirror(_input(strands)))
    assert not BUST.inside(answer[:, 1:].reshape(-1, 3)).any()


# ---------------------------------------------------------------------- API
@pytest.mark.parametrize(
    ("view", "fragment"),
    [
        ("0,0,0,0,0,5", "view.tz"),
        ('{"ry": 500}', "view.ry"),
        ('{"rx": "a"}', "view.rx"),
        ("1,2,3", "6 comma-separated"),
        ('{"yaw": 1}', "'yaw'"),
        ("0,0,0,nan,0,0", "view.tx"),
    ],
)
def test_bad_view_is_refused_naming_the_component(client, orientation_png, view, fragment):
    r = client.post("/reconstruct", **upload(orientation_png, view=view))
    assert_error(r, 422, "invalid_parameter", fragment)


def test_view_is_used_and_returned(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, view="5,-20,0,0.01,0.02,-0.2"))
    body = validated(r, ReconstructResponse)
    assert body["fit"] is True
    assert body["view"] == {"rx": 5, "ry": -20, "rz": 0, "tx": 0.01, "ty": 0.02, "tz": -0.2,
                            "source": "form"}  # fmt: skip
    assert r.headers["x-view"] == "5,-20,0,0.01,0.02,-0.2"
    assert "fit;dur=" in r.headers["server-timing"]
    assert body["timings"]["fit"] >= 0


def test_view_is_estimated_without_the_field(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, fit=True))
    body = validated(r, ReconstructResponse)
    view = body["view"]
    assert body["fit"] is True and view["source"] == "label"
    assert -90 <= view["ry"] <= 90 and -0.7 <= view["tz"] <= 0.2


def test_orientation_without_view_is_not_fitted_unless_asked(client, orientation_png):
    """Fitted in a view told from the label alone, validation answers got worse
    (docs/BENCHMARKS.md): by default such an upload is answered unfitted."""
    r = client.post("/reconstruct", **upload(orientation_png, strands=500))
    body = validated(r, ReconstructResponse)
    assert body["fit"] is False and body["view"] is None
    assert r.headers["x-fit"] == "false" and "fit" not in body["timings"]
    unfitted = client.post("/reconstruct", **upload(orientation_png, strands=500, fit=False))
    assert body["strands"] == unfitted.json()["strands"]


def test_fit_false_is_the_unfitted_answer(client, orientation_png):
    from service.answers.json_body import strands_json
    from service.flow.deliver import finish
    from service.inference.strand_jobs import StrandJob, run_batch
    from service.preprocess import orientation_upload

    r = client.post("/reconstruct", **upload(orientation_png, fit=False, strands=500))
    body = validated(r, ReconstructResponse)
    assert body["fit"] is False and body["view"] is None
    assert "fit" not in body["timings"]
    runtime = client.app.state.runtime
    grid = runtime.grids(500)
    job = StrandJob(image=orientation_upload(orientation_png), grid=grid, mirror_average=True)
    out = run_batch(runtime.model, [job])  # mirror-averaged, as the service answers
    expected = strands_json(finish(runtime, out[0], grid, True))
    assert np.array_equal(np.asarray(body["strands"], np.float32), expected)


def test_fitted_answer_differs_and_stays_outside_the_bust(client):
    from tests.service.svc_helpers import orientation_image

    image = orientation_image(3, hair_box=(20, 200, 30, 226))
    png = png_bytes(image)
    on = client.post("/reconstruct", **upload(png, view="0,0,0,0,0,-0.25"))
    off = client.post("/reconstruct", **upload(png, view="0,0,0,0,0,-0.25", fit=False))
    a, b = (np.asarray(validated(r, ReconstructResponse)["strands"]) for r in (on, off))
    assert not np.array_equal(a, b)
    assert not Bust().inside(a[:, 1:].reshape(-1, 3)).any()


def test_interpolate_images_take_fit(client, orientation_png, orientation_png_b):
    files = [("images", ("a.png", orientation_png, "image/png")),
             ("images", ("b.png", orientation_png_b, "image/png"))]  # fmt: skip
    data = {"input": "orientation", "steps": "3", "strands": "300", "fit": "true"}
    r = client.post("/interpolate", files=files, data=data)
    assert "fit" in validated(r, InterpolateResponse)["timings"]
    r = client.post("/interpolate", files=files, data={**data, "fit": "false"})
    assert "fit" not in validated(r, InterpolateResponse)["timings"]
    # orientation images carry no view: unfitted unless asked
    r = client.post("/interpolate", files=files, data={k: v for k, v in data.items() if k != "fit"})
    assert "fit" not in validated(r, InterpolateResponse)["timings"]


def test_overlay_draws_only_what_the_camera_sees():
    """Hair hanging straight down behind the head must not be drawn over the face."""
    from hairnet.camera import project

    scalp = grid_scalp(bust=BUST)
    roots = scalp.roots.reshape(-1, 3)[scalp.mask.reshape(-1)]
    roots = roots[roots[:, 2] < -0.03]  # the back of the head
    drop = np.linspace(0.0, 0.4, 100)[None, :, None] * np.array([0.0, -1.0, 0.0])
    strands = BUST.push_out(roots[:, None] + drop, 0.002).astype(np.float32)
    face = BUST.ellipsoids[1, :3]  # the face ellipsoid's centre
    col, row = project(face[None].astype(np.float64), VIEW)[0][0]
    box = (slice(int(row) - 4, int(row) + 5), slice(int(col) - 4, int(col) + 5))
    px, _ = project(strands.reshape(-1, 3).astype(np.float64), VIEW)
    inside = (np.abs(px[:, 0] - col) < 4) & (np.abs(px[:, 1] - row) < 4)
    assert inside.any()  # some strand passes behind the face: the case is real
    drawn = rp.draw_over(np.zeros((256, 256, 3), np.uint8), strands, VIEW, bust=BUST)
    assert drawn.any(axis=-1).sum() > 300  # what shows beside the head and neck is drawn
    assert not drawn[box].any()


def test_hair_drawn_outside_a_tighter_region_is_pulled_in(hair):
    """Volume the picture does not show: the region's outline shrunk by 6 px where it lies
    over the background (no root is there); the answer's hair drawn there (more than the
    fitting's 2 px of slack out) must mostly go."""
    import cv2

    strands, cells = hair
    image = _input(strands)
    region = (image[2] == 1.0).astype(np.uint8)
    tight = cv2.erode(region, np.ones((13, 13), np.uint8)) > 0
    gone = (region > 0) & ~tight & ~np.isfinite(body_depth(VIEW, BUST))
    shrunk = image.copy()
    shrunk[:, gone] = 0.0  # background: nothing seen there
    drawn = [
        rp.render_hair(_final(strands, cells, shrunk, fitted), VIEW, BUST)[0]
        for fitted in (False, True)
    ]
    kept = (shrunk[2] == 1.0).astype(np.uint8)
    far = gone & (cv2.dilate(kept, np.ones((5, 5), np.uint8)) == 0)
    before, after = int((drawn[0] & far).sum()), int((drawn[1] & far).sum())
    assert before > 500  # the unfitted answer fills the band
    assert after < 0.3 * before, (before, after)


def test_outline_short_of_a_wider_region_is_pushed_out(hair):
    """The picture shows hair 6 px beyond the answer's outline (over the background): the
    fitted answer must cover much of that band."""
    import cv2

    strands, cells = hair
    image = _input(strands)
    region = (image[2] == 1.0).astype(np.uint8)
    wide = cv2.dilate(region, np.ones((13, 13), np.uint8)) > 0
    band = wide & (region == 0) & ~np.isfinite(body_depth(VIEW, BUST))
    widened = image.copy()
    widened[:2, band] = image[:2].reshape(2, -1).mean(axis=1)[:, None]  # some direction
    widened[2, band] = 1.0
    drawn = [
        rp.render_hair(_final(strands, cells, widened, fitted), VIEW, BUST)[0]
        for fitted in (False, True)
    ]
    before, after = int((drawn[0] & band).sum()), int((drawn[1] & band).sum())
    assert after > before + 0.3 * band.sum(), (before, after, int(band.sum()))


def test_a_strand_pushed_at_two_points_bends_out_as_one_arc():
    from service.reconstruct import outline_kernels
    from service.reconstruct.outline import _push_kernel
    from service.reconstruct.refine import gaussian_weights

    params = fit.FitParams()
    strands = np.zeros((1, 100, 3), np.float32)
    strand, point = np.zeros(2, np.int64), np.array([40, 50])
    target = np.float32([[0.01, 0, 0], [0.01, 0, 0]])  # 1 cm out, at two points

    def bent(pushed: bool) -> np.ndarray:
        out = strands.copy()
        outline_kernels.bend_strands(
            strands, strand, point, target, np.full(2, pushed), 2,
            gaussian_weights(params.pull_sigma, 100).astype(np.float32),
            _push_kernel(params.push_sigma), out,
        )  # fmt: skip
        return out[0, :, 0]

    arc = bent(pushed=True)
    np.testing.assert_allclose(arc[40:51], 0.01, rtol=1e-3)  # no dip between the points
    assert arc[99] < 0.25 * 0.01 and arc[0] < 0.25 * 0.01  # faded toward root and tip
    assert np.all(np.diff(arc[50:]) <= 1e-9)
    # pulled points each land exactly, and the strand between them sags
    spikes = bent(pushed=False)
    assert spikes[40] == spikes[50] == np.float32(0.01) and spikes[45] < 0.8 * 0.01
    assert spikes[0] == 0.0  # the root stays


def test_the_fit_cut_over_threads_is_the_serial_fit(hair):
    """The guides' loops in two slices on a pool, and the region computed ahead, give the
    serial fit's change bit for bit (slices write disjoint rows; the z-buffers see all)."""
    from concurrent.futures import ThreadPoolExecutor

    from service.reconstruct.region import Region

    strands, cells = hair
    image = _mirror(_input(strands))
    params = fit.FitParams()
    plan = fit.plan_guides(32, 32, cells, params)
    serial = fit.change(plan, strands, image, VIEW, BUST, params)
    assert serial.moved > 100
    with ThreadPoolExecutor(2) as pool:
        cut = fit.change(plan, strands, image, VIEW, BUST, params, Region.of(image), 2, pool)
    np.testing.assert_array_equal(cut.cells, serial.cells)
    np.testing.assert_array_equal(cut.grid, serial.grid)
    assert cut.traced == serial.traced


def test_nearest_pixel_is_the_nearest_mask_pixel_centre():
    """`region.nearest_pixel` against brute force on a small random mask (OpenCV's 5×5
    distance is within 2% of the Euclidean one), and on an empty mask."""
    from service.reconstruct.region import nearest_pixel

    mask = np.random.default_rng(3).random((24, 32)) < 0.05
    col, row, dist = nearest_pixel(mask)
    rows, cols = np.nonzero(mask)
    yy, xx = np.mgrid[:24, :32]
    d = np.hypot(yy[..., None] - rows, xx[..., None] - cols)  # (24, 32, k)
    np.testing.assert_allclose(dist, d.min(-1), rtol=0.02, atol=1e-6)
    picked = np.hypot(yy + 0.5 - row, xx + 0.5 - col)  # the distance to the centre given
    np.testing.assert_allclose(picked, d.min(-1), rtol=0.02, atol=1e-6)
    assert (col[mask] == xx[mask] + 0.5).all() and (row[mask] == yy[mask] + 0.5).all()
    empty = nearest_pixel(np.zeros((4, 4), bool))
    assert np.isnan(empty[0]).all() and np.isinf(empty[2]).all()
