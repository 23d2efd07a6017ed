"""The view head (service.inference.view_head): how a model folder carries it, and how
`/reconstruct` uses it for an orientation upload without a `view` field. The shipped
head's accuracy on rendered views is checked in test_e2e_shipped.py."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from hairnet.camera import VIEW_NAMES
from hairnet.model_folder import VIEW_HEAD, ModelLoadError
from service.inference.model import HairNetModel
from service.inference.view_head import LIMITS, ViewHead, features
from service.schemas import ReconstructResponse
from tests.service.svc_helpers import upload, validated

A_VIEW = np.array([4.0, -35.0, 2.0, 0.03, -0.02, -0.3])  # inside LIMITS, not the front view


def constant_head(width: int, view: np.ndarray, hidden: int = 8) -> ViewHead:
    """A head that answers `view` whatever it reads: zero weights, the view in the last bias
    (de-standardised by mean 0 and scale 1)."""
    rng = np.random.default_rng(0)
    w0 = rng.normal(0, 0.1, (width, hidden)).astype(np.float32)  # inputs do reach layer 2
    w1 = np.zeros((hidden, len(VIEW_NAMES)), np.float32)
    return ViewHead((w0, w1), (np.zeros(hidden, np.float32), view.astype(np.float32)),
                    np.zeros(6), np.ones(6))  # fmt: skip


@pytest.fixture(scope="module")
def headed_model_dir(dev_model_dir, tmp_path_factory):
    """A copy of the dev model with a constant view head."""
    folder = tmp_path_factory.mktemp("headed") / "hairnet-dev"
    shutil.copytree(dev_model_dir, folder)
    width = HairNetModel.load(folder).info.latent_dim + 2 * 16 * 16
    constant_head(width, A_VIEW).save(folder / VIEW_HEAD)
    return folder


@pytest.fixture(scope="module")
def headed(make_client, headed_model_dir):
    with make_client(model_dir=headed_model_dir) as c:
        yield c


def test_a_head_is_saved_and_read_back_and_clips_to_the_spec_views(tmp_path):
    rng = np.random.default_rng(1)

    def normal(*shape):
        return rng.normal(0, 1, shape).astype(np.float32)

    scale = np.array([100.0, 1000.0, 100.0, 1.0, 1.0, 1.0])
    head = ViewHead((normal(20, 16), normal(16, 6)), (normal(16), normal(6)), np.zeros(6), scale)
    head.save(tmp_path / VIEW_HEAD)
    back = ViewHead.load(tmp_path / VIEW_HEAD)
    x = rng.normal(0, 1, (50, 20)).astype(np.float32)
    np.testing.assert_array_equal(back.predict(x), head.predict(x))
    out = head.predict(x)  # scales this large send most answers past the SPEC ranges
    assert (out >= LIMITS[:, 0]).all() and (out <= LIMITS[:, 1]).all()
    assert np.isin(out[:, 1], LIMITS[1]).any()


def test_the_features_are_the_code_then_the_label_shares():
    image = np.zeros((3, 256, 256), np.float32)
    image[2, 128:, :] = 0.5  # the lower half body
    image[2, :64, :] = 1.0  # the top quarter hair
    f = features(np.arange(4, dtype=np.float32), image)
    body, hair = f[4 : 4 + 256].reshape(16, 16), f[4 + 256 :].reshape(16, 16)
    np.testing.assert_array_equal(f[:4], np.arange(4))
    assert body[8:].min() == 1 and body[:8].max() == 0
    assert hair[:4].min() == 1 and hair[4:].max() == 0


def test_a_broken_head_stops_the_model_loading_naming_the_file(dev_model_dir, tmp_path):
    folder = tmp_path / "m"
    shutil.copytree(dev_model_dir, folder)
    (folder / VIEW_HEAD).write_bytes(b"not an npz")
    with pytest.raises(ModelLoadError, match="view_head.npz is not a view head"):
        HairNetModel.load(folder)
    constant_head(7, A_VIEW).save(folder / VIEW_HEAD)  # trained on another encoder
    with pytest.raises(ModelLoadError, match="reads 7 inputs"):
        HairNetModel.load(folder)


def test_without_a_view_the_heads_view_is_used_and_the_upload_fitted(headed, orientation_png):
    r = headed.post("/reconstruct", **upload(orientation_png, strands=500))
    body = validated(r, ReconstructResponse)
    view = body["view"]
    assert body["fit"] is True and r.headers["x-fit"] == "true"
    assert view.pop("source") == "network"
    np.testing.assert_allclose([view[n] for n in VIEW_NAMES], A_VIEW, atol=1e-4)
    assert "view" in body["timings"] and "fit" in body["timings"]
    unfitted = headed.post("/reconstruct", **upload(orientation_png, strands=500, fit=False))
    assert unfitted.json()["view"] is None
    assert body["strands"] != unfitted.json()["strands"]


def test_a_given_view_wins_over_the_head(headed, orientation_png):
    r = headed.post("/reconstruct", **upload(orientation_png, view="0,10,0,0,0,-0.2"))
    view = validated(r, ReconstructResponse)["view"]
    assert view["source"] == "form" and view["ry"] == 10


def test_interpolate_fits_each_image_in_its_heads_view(headed, orientation_png, orientation_png_b):
    files = [("images", ("a.png", orientation_png, "image/png")),
             ("images", ("b.png", orientation_png_b, "image/png"))]  # fmt: skip
    data = {"input": "orientation", "steps": "3", "strands": "300", "fit": "true"}
    fitted = headed.post("/interpolate", files=files, data=data)
    plain = headed.post("/interpolate", files=files, data={**data, "fit": "false"})
    assert fitted.status_code == 200 and plain.status_code == 200, fitted.text
    assert "fit" in fitted.json()["timings"]
    a, b = fitted.json()["frames"], plain.json()["frames"]
    assert a[0]["strands"] != b[0]["strands"]  # an image's own hairstyle: fitted
    assert a[1]["strands"] == b[1]["strands"]  # the blend between them: not
    no_fit_field = {k: v for k, v in data.items() if k != "fit"}  # fitted by default too
    r = headed.post("/interpolate", files=files, data=no_fit_field)
    assert r.json()["frames"][0]["strands"] == a[0]["strands"]
