"""End to end against the shipped model in models/hairnet-v1 (committed: a missing model fails).

The same checks as the dev-model tests, on the trained network: plausible strands at the
paper's densities, every format, interpolation end points, both precisions.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from fastapi.testclient import TestClient

from hairnet.bust import Bust
from hairnet.formats import FORMATS
from service.app import create_app
from service.schemas import InterpolateResponse, ModelDescription, ReconstructResponse
from tests.service.svc_helpers import (
    orientation_image,
    png_bytes,
    shipped_model,
    upload,
    validated,
)

SHIPPED = shipped_model()
# test_model_card.py fails when the model is missing; here the checks would only error
pytestmark = pytest.mark.skipif(SHIPPED is None, reason="no shipped model in models/hairnet-v1")


@contextlib.contextmanager
def shipped_client(make_settings, **overrides):
    app = create_app(make_settings(model_dir=SHIPPED, intra_op_threads=2, **overrides))
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def shipped(make_settings):
    with shipped_client(make_settings) as c:
        yield c


@pytest.fixture(scope="module")
def png() -> bytes:
    return png_bytes(orientation_image(11))


def test_model_description(shipped):
    info = validated(shipped.get("/v1/model"), ModelDescription)
    assert info["latent_dim"] == 512
    assert info["version"] and info["hashes"]


@pytest.mark.parametrize("count", [1024, 9000])
def test_plausible_strands(shipped, png, count):
    r = shipped.post("/reconstruct", **upload(png, strands=count, format="npz"))
    assert r.status_code == 200, r.text
    strands = FORMATS["npz"].loads(r.content)
    assert strands.shape == (count, 100, 3) and np.isfinite(strands).all()
    bust = Bust.load(SHIPPED / "bust.json")
    assert not bust.inside(strands[:, 1:]).any()
    lengths = np.linalg.norm(np.diff(strands, axis=1), axis=-1).sum(axis=1)
    assert 0.005 < np.median(lengths) < 1.5
    assert np.abs(strands - strands[:, :1]).max() < 2.0  # within 2 m of the root


@pytest.mark.parametrize("fmt", ["json", "glb", "data", "hair", "usd"])
def test_formats(shipped, png, fmt):
    r = shipped.post("/reconstruct", **upload(png, strands=300, format=fmt))
    assert r.status_code == 200, r.text
    if fmt == "json":
        assert validated(r, ReconstructResponse)["strand_count"] == 300


def test_interpolation_end_points(shipped, png):
    # refine off: a curl threshold must not flip on batch-size rounding (1 vs 3 frames)
    a, b = (
        validated(
            shipped.post("/reconstruct", **upload(p, strands=200, refine=False, fit=False)),
            ReconstructResponse,
        )
        for p in (png, png_bytes(orientation_image(5)))
    )
    body = {
        "latents": [a["latent"], b["latent"]],
        "mirror_latents": [a["mirror_latent"], b["mirror_latent"]],  # answers are averaged
        "steps": 3,
        "strands": 200,
        "refine": False,
    }
    frames = validated(shipped.post("/interpolate", json=body), InterpolateResponse)["frames"]
    np.testing.assert_allclose(frames[0]["strands"], a["strands"], atol=1e-3)
    np.testing.assert_allclose(frames[-1]["strands"], b["strands"], atol=1e-3)


def test_int8_variant(make_settings, png):
    assert (SHIPPED / "int8" / "encoder.onnx").is_file(), "the shipped model has an int8 variant"
    with shipped_client(make_settings, precision="int8") as c:
        assert c.post("/reconstruct", **upload(png, strands=1024)).status_code == 200


@pytest.fixture(scope="module")
def rendered() -> list[tuple[bytes, np.ndarray]]:
    """Eight synthetic hairstyles of a seed no data split uses, each rendered from one
    random SPEC view: (orientation PNG, the true view (6,))."""
    from training.synth.dataset import make_sample

    out = []
    for i in range(8):
        row = make_sample(9_990_001, i, views=1, dense=3000)
        out.append((png_bytes(row["images"][0] / 255.0), row["views"][0].astype(np.float64)))
    return out


def test_the_shipped_view_head_reads_rendered_views(shipped, rendered):
    """An orientation upload without `view` is fitted in the view its code tells: the
    shipped head must have been trained on the shipped encoder (`make export` refits it).
    The label search alone, on validation renders, is off by a median 14° in ry and
    10 cm in tz (model.json's `view_head`)."""
    assert (SHIPPED / "view_head.npz").is_file(), "the shipped model has a view head"
    errors = []
    for png_data, truth in rendered:
        r = shipped.post("/reconstruct", **upload(png_data, strands=256))
        body = validated(r, ReconstructResponse)
        assert body["fit"] is True and body["view"]["source"] == "network"
        found = np.array([body["view"][n] for n in ("rx", "ry", "rz", "tx", "ty", "tz")])
        errors.append(np.abs(found - truth))
    median = np.median(errors, axis=0)
    assert median[1] < 8.0 and median[5] < 0.05, median  # ry (degrees), tz (metres)
    assert median[0] < 6.0 and median[2] < 6.0 and max(median[3:5]) < 0.02, median
