"""POST /reconstruct and /interpolate with real photos through the preprocessing
(skimage's astronaut portrait: a real 512×512 face)."""

from __future__ import annotations

import base64

import numpy as np
import pytest
import skimage.data as skimage_data

from service.schemas import InterpolateResponse, ReconstructResponse
from tests.service.svc_helpers import assert_error, validated


@pytest.fixture(scope="module")
def portrait() -> bytes:
    import cv2

    return cv2.imencode(".jpg", skimage_data.astronaut()[..., ::-1])[1].tobytes()


@pytest.fixture(scope="module")
def photo_answer(client, portrait) -> dict:
    r = client.post(
        "/reconstruct",
        files={"image": ("astronaut.jpg", portrait, "image/jpeg")},
        data={"strands": "500", "debug": "true"},
    )
    return validated(r, ReconstructResponse)


def test_photo_reconstruction(photo_answer):
    assert photo_answer["strand_count"] == 500
    assert np.asarray(photo_answer["strands"]).shape == (500, 100, 3)
    t = photo_answer["timings"]
    assert t["preprocess"] > 0 and "preprocess.face" in t and "preprocess.orientation" in t


def test_photo_debug_mask_at_photo_resolution(photo_answer):
    import cv2

    debug = photo_answer["debug"]
    mask = cv2.imdecode(np.frombuffer(base64.b64decode(debug["mask"]), np.uint8), -1)
    assert mask.shape[:2] == (512, 512)
    overlay = cv2.imdecode(np.frombuffer(base64.b64decode(debug["overlay"]), np.uint8), -1)
    assert overlay.shape[:2] == (512, 512)
    assert debug["orientation"] and debug["orientation_bgr8"]


def test_photo_with_client_mask(client, portrait):
    import cv2

    mask = np.zeros((512, 512), np.uint8)
    mask[40:200, 150:380] = 255
    png = cv2.imencode(".png", mask)[1].tobytes()
    r = client.post(
        "/reconstruct",
        files={"image": ("a.jpg", portrait, "image/jpeg"), "mask": ("m.png", png, "image/png")},
        data={"strands": "100", "format": "npz"},
    )
    assert r.status_code == 200, r.text


def test_photo_without_a_face(client):
    import cv2

    blank = cv2.imencode(".png", np.full((300, 300, 3), 128, np.uint8))[1].tobytes()
    r = client.post("/reconstruct", files={"image": ("blank.png", blank, "image/png")})
    assert_error(r, 422, "no_face", "no face was found in the photo")


def test_interpolate_photos(client, portrait, photo_answer):
    flipped = portrait  # the same portrait twice: the blend is that portrait's latent
    r = client.post(
        "/interpolate",
        files=[
            ("images", ("a.jpg", portrait, "image/jpeg")),
            ("images", ("b.jpg", flipped, "image/jpeg")),
        ],
        data={"weights": "[0.3, 0.7]", "strands": "500"},
    )
    frame = validated(r, InterpolateResponse)["frames"][0]
    np.testing.assert_allclose(frame["latent"], photo_answer["latent"], atol=1e-5)


def test_the_runtime_owns_the_preprocessing_sessions(make_client, portrait, monkeypatch):
    from service.preprocess import model_sessions

    def no_process_cache(*args, **kwargs):
        raise AssertionError("the service used the process-wide session cache")

    monkeypatch.setattr(model_sessions, "default_cache", no_process_cache)
    with make_client(warmup=True) as c:
        sessions = c.app.state.runtime.preprocess_sessions
        loaded = {p.name for p in sessions._sessions}
        assert {model_sessions.FACE_DETECTOR, model_sessions.SELFIE} <= loaded  # at warm-up
        r = c.post(
            "/reconstruct",
            files={"image": ("a.jpg", portrait, "image/jpeg")},
            data={"strands": "100", "format": "npz"},
        )
        assert r.status_code == 200, r.text
    assert not sessions._sessions  # dropped at shutdown


def test_photos_are_traced_twice_by_default(client, make_client, portrait):
    """`fit_retrace` "photo": a photo's fit runs tracing and the outline step twice (one
    pass leaves the test photos' flow far from the picture, docs/BENCHMARKS.md), an
    orientation upload with its view once; "never" and "always" change only the one or
    the other."""
    from tests.service.svc_helpers import orientation_image, png_bytes, upload

    photo = {"files": {"image": ("a.jpg", portrait, "image/jpeg")}, "data": {"strands": "300"}}
    png = png_bytes(orientation_image(3, hair_box=(20, 200, 30, 226)))
    oriented = upload(png, view="0,0,0,0,0,-0.25", strands=300)

    def answers(c) -> tuple[np.ndarray, np.ndarray]:
        return tuple(
            np.asarray(validated(c.post("/reconstruct", **kw), ReconstructResponse)["strands"])
            for kw in (photo, oriented)
        )

    photo_default, oriented_default = answers(client)
    with make_client(fit_retrace="never") as c:
        photo_once, oriented_never = answers(c)
    with make_client(fit_retrace="always") as c:
        photo_always, oriented_twice = answers(c)
    assert not np.array_equal(photo_default, photo_once)
    assert np.array_equal(photo_default, photo_always)
    assert np.array_equal(oriented_default, oriented_never)
    assert not np.array_equal(oriented_default, oriented_twice)


def test_warm_up_runs_a_photo_through_the_preprocessing(make_client, monkeypatch):
    from service.flow import prepare

    real, prepared = prepare.prepare, []

    def recorded(data, mask, kind, *args, **kwargs):
        prepared.append((kind, real(data, mask, kind, *args, **kwargs)))
        return prepared[-1][1]

    monkeypatch.setattr(prepare, "prepare", recorded)
    with make_client(warmup=True) as c:
        assert c.get("/readyz").status_code == 200
    (kind, result), *_ = prepared
    assert kind == "photo" and len(prepared) == 1
    assert result.timings["preprocess.mask"] > 0  # a face was found: the whole chain ran


def test_a_failed_photo_warm_up_does_not_stop_the_start(make_client, monkeypatch, tmp_path, caplog):
    from service import runtime

    monkeypatch.setattr(runtime, "WARMUP_PHOTO", tmp_path / "missing.jpg")
    with make_client(warmup=True) as c:
        assert c.get("/readyz").status_code == 200
    assert "preprocessing warm-up" in caplog.text
