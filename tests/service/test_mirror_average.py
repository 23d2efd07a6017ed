"""Mirror averaging (service/inference/mirror_average.py): an image's strands averaged with
its mirror image's, mirrored back."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet import orientation
from hairnet.model_folder import GRID, POINTS
from hairnet.strands import mirror_maps
from service.inference import mirror_average
from service.inference.model import HairNetModel
from service.inference.strand_jobs import StrandJob, run_batch
from service.reconstruct.density import GridCache, upsample
from training.data import mirror as training_mirror


@pytest.fixture(scope="module")
def model(dev_model_dir) -> HairNetModel:
    return HairNetModel.load(dev_model_dir, intra_op_threads=1)


@pytest.fixture(scope="module")
def grids(model) -> GridCache:
    return GridCache(model.bust, model.scalp)


def _image(seed: int) -> np.ndarray:
    """An input with an asymmetric hair region and a direction field that varies."""
    rng = np.random.default_rng(seed)
    label = np.zeros((256, 256), np.float32)
    label[120:250, 60:200] = orientation.LABEL_BODY
    label[30:140, 70 : 150 + 10 * seed] = orientation.LABEL_HAIR
    phi = rng.uniform(0, np.pi, (256, 256))
    return orientation.encode(phi, label)


def _plain_and_mirrored(model: HairNetModel, image: np.ndarray, h: int, w: int):
    """From the graphs one by one: the network's maps for the image on an h×w grid and on
    the decoder's 32×32 grid, and for its mirror image on both, mirrored back."""
    z = model.encode(np.stack([image, orientation.mirror(image)]))
    features = model.decode(z)
    p, c = model.strand_decode(np.ascontiguousarray(upsample(features, h, w), np.float32))
    p32, c32 = model.strand_decode(features)
    mp, mc = mirror_maps(p[1:], c[1:])
    mp32, mc32 = mirror_maps(p32[1:], c32[1:])
    return (p[0], c[0]), (p32[0], c32[0]), (mp[0], mc[0]), (mp32[0], mc32[0])


def test_an_inputs_mirror_is_the_mirrored_field():
    image = _image(0)
    phi, label = orientation.decode(image)
    expected = orientation.encode(np.pi - phi[:, ::-1], label[:, ::-1])
    np.testing.assert_allclose(orientation.mirror(image), expected, atol=1e-6)
    np.testing.assert_allclose(orientation.mirror(orientation.mirror(image)), image, atol=1e-6)
    as_stored = np.round(image * 255).astype(np.uint8)  # the shards' uint8 storage
    np.testing.assert_allclose(
        orientation.mirror(as_stored).astype(np.float32), np.round(expected * 255), atol=1
    )


def test_the_maps_mirror_as_training_mirrors_its_targets():
    rng = np.random.default_rng(1)
    offsets = rng.normal(size=(POINTS, 3, GRID, GRID)).astype(np.float32)
    curvatures = rng.normal(size=(POINTS, GRID, GRID)).astype(np.float32)
    image = np.zeros((3, 256, 256), np.uint8)
    _, t_offsets, t_curvatures, _ = training_mirror(image, offsets, curvatures, curvatures > 0)
    p, c = mirror_maps(offsets.reshape(1, 3 * POINTS, GRID, GRID), curvatures[None])
    np.testing.assert_array_equal(p[0].reshape(POINTS, 3, GRID, GRID), t_offsets)
    np.testing.assert_array_equal(c[0], t_curvatures)


def test_on_the_decoders_grid_the_answer_is_the_mean_of_both(model, grids):
    image = _image(0)
    grid = grids(int(model.scalp.mask.sum()))  # every cell of the scalp table
    assert (grid.height, grid.width) == (GRID, GRID)
    (out,) = run_batch(model, [StrandJob(image=image, grid=grid, mirror_average=True)])
    (p, c), _, (mp, mc), _ = _plain_and_mirrored(model, image, GRID, GRID)
    assert np.abs(mp - p).max() > 1e-3  # the dev model is not symmetric: they differ
    np.testing.assert_allclose(out.positions, (0.5 * (p + mp)).reshape(3 * POINTS, -1), atol=1e-5)
    np.testing.assert_allclose(out.curvature_map, (0.5 * (c + mc)).reshape(POINTS, -1), atol=1e-5)
    assert "mirror" in out.timings


def test_on_a_grid_a_little_finer_every_strand_is_the_mean(model, grids):
    image = _image(3)
    grid = grids(1024)  # 34×34: decoded on its own grid for the mirror image too
    h, w = grid.height, grid.width
    assert GRID < h and h * w <= mirror_average.EXACT_CELLS
    (out,) = run_batch(model, [StrandJob(image=image, grid=grid, mirror_average=True)])
    (p, c), _, (mp, mc), _ = _plain_and_mirrored(model, image, h, w)
    np.testing.assert_allclose(out.positions, (0.5 * (p + mp)).reshape(3 * POINTS, -1), atol=1e-5)
    np.testing.assert_allclose(out.curvature_map, (0.5 * (c + mc)).reshape(POINTS, -1), atol=1e-5)


def test_on_a_finer_grid_half_the_difference_is_upsampled_and_added(model, grids):
    image = _image(1)
    grid = grids(3000)
    h, w = grid.height, grid.width
    assert h * w > mirror_average.EXACT_CELLS
    (out,) = run_batch(model, [StrandJob(image=image, grid=grid, mirror_average=True)])
    (p, c), (p32, c32), _, (mp, mc) = _plain_and_mirrored(model, image, h, w)
    half = 0.5 * np.concatenate([mp - p32, mc - c32])[None]
    d = upsample(half.astype(np.float32), h, w)[0]
    np.testing.assert_allclose(out.positions, (p + d[: 3 * POINTS]).reshape(3 * POINTS, -1),
                               atol=1e-5)  # fmt: skip
    np.testing.assert_allclose(out.curvature_map, (c + d[3 * POINTS :]).reshape(POINTS, -1),
                               atol=1e-5)  # fmt: skip


def test_a_batch_answers_each_job_as_it_would_alone(model, grids):
    a, b = _image(0), _image(2)
    z = model.encode(a[None])[0]
    jobs = [
        StrandJob(image=a, grid=grids(3000), mirror_average=True),
        StrandJob(image=b, grid=grids(1024)),  # plain
        StrandJob(latent=z, grid=grids(1024), mirror_average=True),  # a code: as it is
        StrandJob(image=b, grid=grids(1024), mirror_average=True, read_view=True),
        StrandJob(image=a),  # encode only
    ]
    together = run_batch(model, jobs)
    for job, out in zip(jobs, together, strict=True):
        (alone,) = run_batch(model, [job])
        np.testing.assert_allclose(out.latent, alone.latent, atol=1e-5)
        if job.grid is None:
            assert out.positions is None
            continue
        np.testing.assert_allclose(out.positions, alone.positions, atol=1e-5)
        np.testing.assert_allclose(out.curvature_map, alone.curvature_map, atol=1e-5)
    plain = run_batch(model, [StrandJob(latent=z, grid=grids(1024))])[0]
    np.testing.assert_allclose(together[2].positions, plain.positions, atol=1e-5)
    np.testing.assert_allclose(together[0].latent, z, atol=1e-6)  # the image's own code
    assert not np.allclose(together[1].positions, together[3].positions, atol=1e-4)


def test_the_field_or_else_the_setting_decides(make_client, orientation_png):
    """`mirror` on /reconstruct, by default `HAIRNET_MIRROR_AVERAGE`."""

    def post(client, **fields) -> tuple[np.ndarray, dict]:
        r = client.post(
            "/reconstruct",
            files={"image": ("o.png", orientation_png, "image/png")},
            data={"input": "orientation", "strands": "1024", "fit": "false", **fields},
        )
        assert r.status_code == 200, r.text
        return np.asarray(r.json()["strands"], np.float32), r.json()["timings"]

    answers = {}
    for setting in (True, False):
        with make_client(mirror_average=setting) as client:
            for field in (None, True, False):
                fields = {} if field is None else {"mirror": str(field).lower()}
                strands, timings = post(client, **fields)
                on = setting if field is None else field
                assert ("mirror" in timings) == on
                answers[(setting, field)] = strands
            r = client.post("/reconstruct", files={"image": ("o.png", orientation_png)},
                            data={"input": "orientation", "mirror": "maybe"})  # fmt: skip
            assert r.status_code == 422 and "mirror" in r.text
    np.testing.assert_array_equal(answers[(True, None)], answers[(False, True)])
    np.testing.assert_array_equal(answers[(False, None)], answers[(True, False)])
    assert np.abs(answers[(True, None)] - answers[(False, None)]).max() > 1e-4


def test_the_answer_carries_the_mirror_code(client, orientation_png):
    """JSON `mirror_latent`, binary `X-Mirror-Latent`: the mirror image's own code."""
    from service.answers.fields import latent_header

    files = {"image": ("o.png", orientation_png, "image/png")}
    fields = {"input": "orientation", "strands": "64", "fit": "false"}
    r = client.post("/reconstruct", files=files, data=fields)
    assert "x-mirror-latent" not in r.headers  # JSON carries it as a field, as `latent`
    on = r.json()
    off = client.post("/reconstruct", files=files, data={**fields, "mirror": "false"}).json()
    assert off["mirror_latent"] is None and off["latent"] == on["latent"]
    assert len(on["mirror_latent"]) == len(on["latent"]) and on["mirror_latent"] != on["latent"]
    r = client.post("/reconstruct", files=files, data={**fields, "format": "npz"})
    assert r.headers["x-mirror-latent"] == latent_header(np.float32(on["mirror_latent"]))
    r = client.post("/reconstruct", files=files, data={**fields, "format": "npz", "mirror": "0"})
    assert "x-mirror-latent" not in r.headers
