"""POST /interpolate: end points, blends, four corners, sequences, image inputs, errors."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from hairnet.formats import arrays, usc_data
from service.schemas import InterpolateResponse, ReconstructResponse
from tests.service.svc_helpers import assert_error, upload, validated


@pytest.fixture(scope="module")
def styles(client, orientation_png, orientation_png_b) -> list[dict]:
    """Two reconstructions (200 strands each): their latents and strands."""
    out = []
    for png in (orientation_png, orientation_png_b):
        r = client.post("/reconstruct", **upload(png, strands=200, fit=False))
        out.append(validated(r, ReconstructResponse))
    return out


def test_weight_one_gives_back_each_end(client, styles):
    """Given both codes of every answer (mirror-averaged, the default), a frame at one
    answer's codes is that answer."""
    for k in (0, 1):
        w = [1.0, 0.0] if k == 0 else [0.0, 1.0]
        r = client.post(
            "/interpolate",
            json={
                "latents": [styles[0]["latent"], styles[1]["latent"]],
                "mirror_latents": [styles[0]["mirror_latent"], styles[1]["mirror_latent"]],
                "weights": w,
                "strands": 200,
            },
        )
        assert r.status_code == 200, r.text
        frame = validated(r, InterpolateResponse)["frames"][0]
        assert frame["weights"] == w
        assert frame["latent"] == styles[k]["latent"]
        assert frame["mirror_latent"] == styles[k]["mirror_latent"]
        np.testing.assert_allclose(frame["strands"], styles[k]["strands"], atol=2e-4)


def test_latents_alone_decode_as_they_are(client, styles, orientation_png):
    """Without mirror codes a frame is the network's plain answer: /reconstruct's with
    mirror=false, not its default averaged one."""
    plain = validated(
        client.post("/reconstruct", **upload(orientation_png, strands=200, fit=False,
                                             mirror=False)),
        ReconstructResponse,
    )  # fmt: skip
    assert plain["mirror_latent"] is None and plain["latent"] == styles[0]["latent"]
    r = client.post(
        "/interpolate",
        json={"latents": [s["latent"] for s in styles], "weights": [1, 0], "strands": 200},
    )
    frame = validated(r, InterpolateResponse)["frames"][0]
    assert frame["mirror_latent"] is None
    np.testing.assert_allclose(frame["strands"], plain["strands"], atol=2e-4)
    assert not np.allclose(frame["strands"], styles[0]["strands"], atol=2e-4)


def test_half_blend_lies_between(client, styles):
    za, zb = (np.asarray(s["latent"]) for s in styles)
    r = client.post(
        "/interpolate", json={"latents": [list(za), list(zb)], "weights": [1, 1], "strands": 200}
    )
    frame = validated(r, InterpolateResponse)["frames"][0]
    assert frame["weights"] == [0.5, 0.5]
    np.testing.assert_allclose(frame["latent"], (za + zb) / 2, atol=1e-6)
    assert not np.allclose(frame["strands"], styles[0]["strands"], atol=1e-3)


def test_steps_sequence(client, styles):
    body = {"latents": [s["latent"] for s in styles], "steps": 5, "strands": 50}
    r = client.post("/interpolate", json=body)
    assert r.status_code == 200
    answer = validated(r, InterpolateResponse)
    assert answer["strand_count"] == 50 and answer["points_per_strand"] == 100
    assert r.headers["x-frame-count"] == "5"
    weights = [f["weights"] for f in answer["frames"]]
    assert weights == [[1.0, 0.0], [0.75, 0.25], [0.5, 0.5], [0.25, 0.75], [0.0, 1.0]]
    assert answer["frames"][0]["latent"] == styles[0]["latent"]
    assert answer["frames"][-1]["latent"] == styles[1]["latent"]


def test_four_corner_bilinear(client, styles):
    za, zb = (np.asarray(s["latent"]) for s in styles)
    zc, zd = -za * 0.5, -zb * 0.5
    corners = [list(z) for z in (za, zb, zc, zd)]
    r = client.post(
        "/interpolate", json={"latents": corners, "corners": [0.25, 0.5], "strands": 20}
    )
    frame = validated(r, InterpolateResponse)["frames"][0]
    s, t = 0.25, 0.5
    want = (1 - s) * (1 - t) * za + s * (1 - t) * zb + (1 - s) * t * zc + s * t * zd
    np.testing.assert_allclose(frame["latent"], want, atol=1e-6)
    grid = client.post("/interpolate", json={"latents": corners, "steps": 3, "strands": 10})
    frames = validated(grid, InterpolateResponse)["frames"]
    assert len(frames) == 9
    np.testing.assert_allclose(frames[0]["latent"], za, atol=1e-7)
    np.testing.assert_allclose(frames[2]["latent"], zb, atol=1e-7)  # s = 1, t = 0
    np.testing.assert_allclose(frames[6]["latent"], zc, atol=1e-7)  # s = 0, t = 1
    np.testing.assert_allclose(frames[8]["latent"], zd, atol=1e-7)


def test_default_is_equal_weights(client, styles):
    r = client.post("/interpolate", json={"latents": [s["latent"] for s in styles], "strands": 5})
    assert validated(r, InterpolateResponse)["frames"][0]["weights"] == [0.5, 0.5]


def test_binary_single_frame_and_zip_sequence(client, styles):
    latents = [s["latent"] for s in styles]
    mirror_latents = [s["mirror_latent"] for s in styles]
    one = client.post(
        "/interpolate",
        json={"latents": latents, "mirror_latents": mirror_latents, "weights": [1, 0],
              "strands": 200, "format": "npz"},
    )  # fmt: skip
    assert one.headers["content-type"] == "application/x-npz"
    np.testing.assert_allclose(
        arrays.loads_npz(one.content)["strands"], styles[0]["strands"], atol=2e-4
    )
    seq = client.post(
        "/interpolate", json={"latents": latents, "steps": 3, "strands": 30, "format": "data"}
    )
    assert seq.status_code == 200
    assert seq.headers["content-type"] == "application/zip"
    assert seq.headers["content-disposition"] == 'attachment; filename="frames.zip"'
    with zipfile.ZipFile(io.BytesIO(seq.content)) as z:
        assert z.namelist() == ["frame-000.data", "frame-001.data", "frame-002.data"]
        assert len(usc_data.loads(z.read("frame-001.data"))) == 30


def test_glb_with_bust(client, styles):
    import pygltflib

    r = client.post(
        "/interpolate",
        json={
            "latents": [s["latent"] for s in styles],
            "strands": 30,
            "format": "glb",
            "bust": True,
        },
    )
    assert r.status_code == 200 and r.headers["content-type"] == "model/gltf-binary"
    assert len(pygltflib.GLTF2.load_from_bytes(r.content).meshes) == 2


def test_images_as_multipart(client, styles, orientation_png, orientation_png_b):
    r = client.post(
        "/interpolate",
        files=[
            ("images", ("a.png", orientation_png, "image/png")),
            ("images", ("b.png", orientation_png_b, "image/png")),
        ],
        data={"input": "orientation", "weights": "[0, 1]", "strands": "200"},
    )
    assert r.status_code == 200, r.text
    frame = validated(r, InterpolateResponse)["frames"][0]
    np.testing.assert_allclose(frame["latent"], styles[1]["latent"], atol=1e-6)


def test_images_mirror_field(client, styles, orientation_png, orientation_png_b):
    """`mirror` with images: on (the default), a frame at one image is its default
    /reconstruct answer; off, its plain one, with no mirror code."""
    files = [
        ("images", ("a.png", orientation_png, "image/png")),
        ("images", ("b.png", orientation_png_b, "image/png")),
    ]
    base = {"input": "orientation", "weights": "[1, 0]", "strands": "200", "fit": "false"}
    frames = {}
    for mirror in (None, "true", "false"):
        data = base if mirror is None else {**base, "mirror": mirror}
        r = client.post("/interpolate", files=files, data=data)
        assert r.status_code == 200, r.text
        frames[mirror] = validated(r, InterpolateResponse)["frames"][0]
    assert frames[None]["mirror_latent"] == styles[0]["mirror_latent"]
    np.testing.assert_allclose(frames[None]["strands"], styles[0]["strands"], atol=2e-4)
    np.testing.assert_allclose(frames["true"]["strands"], styles[0]["strands"], atol=2e-4)
    assert frames["false"]["mirror_latent"] is None
    assert not np.allclose(frames["false"]["strands"], styles[0]["strands"], atol=2e-4)
    r = client.post(
        "/interpolate", json={"latents": [s["latent"] for s in styles], "mirror": False}
    )
    assert_error(r, 422, "invalid_parameter", "mirror goes with images")


def test_latents_as_multipart_text(client, styles):
    r = client.post("/interpolate", data={"latents": json.dumps([s["latent"] for s in styles])})
    assert_error(
        r,
        415,
        "unsupported_media_type",  # url-encoded forms are not taken
        "got application/x-www-form-urlencoded",
    )
    r = client.post(
        "/interpolate",
        files={
            "latents": (None, json.dumps([s["latent"] for s in styles])),
            "steps": (None, "2"),
            "strands": (None, "8"),
        },
    )
    assert r.status_code == 200, r.text
    assert len(validated(r, InterpolateResponse)["frames"]) == 2


# ------------------------------------------------------------------------ errors
Z = [0.0] * 512


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ({"latents": [Z]}, "interpolation needs 2 to 16 hairstyles, got 1"),
        ({"latents": [Z] * 17}, "interpolation needs 2 to 16 hairstyles, got 17"),
        ({}, "interpolation needs 2 to 16 hairstyles, got 0"),
        ({"latents": [Z, Z[:-1]]}, "latents[1] has 511 values; this model's codes have 512"),
        ({"latents": [Z, [2.0] + Z[1:]]}, "latents[1][0] = 2 lies outside [-1, 1]"),
        ({"latents": [Z, Z], "weights": [1]}, "weights has 1 values for 2 hairstyles"),
        ({"latents": [Z, Z], "weights": [1, -1]}, "weights must not be negative"),
        ({"latents": [Z, Z], "weights": [0, 0]}, "weights must not all be zero"),
        ({"latents": [Z, Z], "corners": [0.5, 0.5]}, "corners needs exactly 4 hairstyles"),
        ({"latents": [Z] * 4, "corners": [1.5, 0]}, "corners [s, t] must both lie in [0, 1]"),
        ({"latents": [Z, Z], "steps": 1}, "steps must be between 2 and 16, got 1"),
        ({"latents": [Z] * 3, "steps": 3}, "steps needs 2 hairstyles (a sequence) or 4"),
        (
            {"latents": [Z, Z], "steps": 3, "weights": [1, 1]},
            "give one of weights, corners and steps, not weights and steps",
        ),
        ({"latents": [Z, Z], "strands": 0}, "strands must be between 1 and 30000, got 0"),
        ({"latents": [Z, Z], "strands": 30001}, "strands must be between 1 and 30000"),
        ({"latents": [Z] * 4, "steps": 16, "strands": 30000}, "strands; one answer holds at most"),
        ({"latents": [Z, Z], "format": "obj"}, "format: Input should be 'json'"),
        ({"latents": [Z, Z], "colour": "red"}, "colour: Extra inputs are not permitted"),
        ({"latents": [Z, "abc"]}, "latents.1: Input should be a valid array"),
        ({"latents": [Z, Z], "mirror_latents": [Z]}, "mirror_latents needs one code per latent"),
        (
            {"latents": [Z, Z], "mirror_latents": [Z, [2.0] + Z[1:]]},
            "mirror_latents[1][0] = 2 lies outside [-1, 1]",
        ),
        ({"mirror_latents": [Z, Z]}, "interpolation needs 2 to 16 hairstyles, got 0"),
    ],
)
def test_bad_json_bodies(client, body, fragment):
    code = "invalid_parameter"
    assert_error(client.post("/interpolate", json=body), 422, code, fragment)


def test_nan_and_infinity_in_latents(client):
    for token in ("NaN", "Infinity", "-Infinity"):
        zeros = ", ".join(["0"] * 512)
        text = '{"latents": [[' + token + ", 0" * 511 + "], [" + zeros + "]]}"
        r = client.post("/interpolate", content=text, headers={"content-type": "application/json"})
        assert_error(r, 422, "invalid_parameter", "latents.0.0: Input should be a finite number")


def test_not_json(client):
    r = client.post(
        "/interpolate", content=b"{latents", headers={"content-type": "application/json"}
    )
    assert_error(r, 422, "invalid_parameter", "the request body is not valid JSON")


def test_wrong_content_type(client):
    r = client.post("/interpolate", content=b"latents", headers={"content-type": "text/plain"})
    assert_error(
        r,
        415,
        "unsupported_media_type",
        "POST /interpolate takes application/json or multipart/form-data, got text/plain",
    )


def test_latents_and_images_together(client, orientation_png):
    r = client.post(
        "/interpolate",
        files=[("images", ("a.png", orientation_png, "image/png"))],
        data={"latents": json.dumps([Z, Z]), "input": "orientation"},
    )
    assert_error(r, 422, "invalid_parameter", "give latents or images, not both")
    r = client.post(
        "/interpolate",
        files=[("images", (f"{i}.png", orientation_png, "image/png")) for i in range(2)],
        data={"mirror_latents": json.dumps([Z, Z]), "input": "orientation"},
    )
    assert_error(r, 422, "invalid_parameter", "mirror_latents go with latents")


def test_multipart_bad_fields(client, orientation_png):
    assert_error(
        client.post("/interpolate", files={"latents": (None, "[[0,")}),
        422,
        "invalid_parameter",
        "latents is not valid JSON",
    )
    assert_error(
        client.post("/interpolate", files={"colour": (None, "red")}),
        422,
        "invalid_parameter",
        "unknown form field 'colour'",
    )
    r = client.post(
        "/interpolate",
        files=[
            ("images", ("a.png", orientation_png, "image/png")),
            ("images", ("b.png", b"GIF89a....", "image/gif")),
        ],
        data={"input": "orientation"},
    )
    assert_error(r, 415, "unsupported_format", "images[1]: GIF images are not supported")
