"""Property-based: random requests never get a 5xx, and every error has the one shape."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.schemas import FORMAT_NAMES, InterpolateResponse, ReconstructResponse
from tests.service.svc_helpers import orientation_image, png_bytes, validated

GOOD_PNG = png_bytes(orientation_image(3))
FORMATS = list(FORMAT_NAMES)

text_or_int = st.one_of(
    st.integers(-10, 400).map(str),
    st.integers().map(str),
    st.text(max_size=12),
    st.sampled_from(["", "1e3", "0x10", "NaN", "true", "  7 "]),
)
images = st.one_of(
    st.just(GOOD_PNG),
    st.binary(max_size=300),
    st.builds(lambda n: GOOD_PNG[:n], st.integers(0, len(GOOD_PNG))),
    st.builds(lambda b: b"\x89PNG\r\n\x1a\n" + b, st.binary(max_size=200)),
    st.builds(lambda b: b"\xff\xd8\xff" + b, st.binary(max_size=200)),
)
flags = st.one_of(st.sampled_from(["true", "false", "1", "0", "yes", "off"]), st.text(max_size=5))


def check(r, model) -> None:
    """No 5xx; an error in the one error shape; a JSON answer as its response model says."""
    assert r.status_code < 500, (r.status_code, r.text[:300])
    if r.status_code >= 400:
        body = r.json()
        assert set(body) == {"error"} and set(body["error"]) == {"code", "message"}
        assert body["error"]["message"]
    elif r.headers["content-type"].startswith("application/json"):
        validated(r, model)


RELAXED = settings(
    max_examples=60,
    deadline=None,
    database=None,  # nothing written into the work tree
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@RELAXED
@given(
    image=images,
    strands=text_or_int,
    fmt=st.one_of(st.sampled_from(FORMATS), st.text(max_size=6)),
    refine=flags,
    debug=flags,
    kind=st.one_of(st.just("orientation"), st.text(max_size=8)),
    filename=st.text(max_size=30),
    ctype=st.sampled_from(["image/png", "text/plain", ""]),
)
def test_reconstruct_never_5xx(client, image, strands, fmt, refine, debug, kind, filename, ctype):
    data = {"strands": strands, "format": fmt, "refine": refine, "debug": debug, "input": kind}
    r = client.post(
        "/reconstruct", files={"image": (filename or "x", image, ctype or None)}, data=data
    )
    check(r, ReconstructResponse)


floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1, 1))
latent = st.one_of(
    st.lists(st.floats(-1, 1, width=32), min_size=512, max_size=512),
    st.lists(floats, max_size=600),
    st.builds(lambda v: [v] * 512, floats),
    st.text(max_size=5),
    st.integers(),
)
json_values = st.recursive(
    st.none() | st.booleans() | floats | st.text(max_size=5),
    lambda c: st.lists(c, max_size=3),
    max_leaves=6,
)
bodies = st.fixed_dictionaries(
    {},
    optional={
        "latents": st.one_of(st.lists(latent, max_size=5), json_values),
        "weights": st.one_of(st.lists(floats, max_size=5), json_values),
        "corners": st.one_of(st.lists(floats, max_size=3), json_values),
        "steps": st.one_of(st.integers(-5, 20), json_values),
        "strands": st.one_of(st.integers(-5, 300), st.integers(), json_values),
        "format": st.one_of(st.sampled_from(FORMATS), json_values),
        "refine": json_values,
        "extra": json_values,
    },
)


@RELAXED
@given(body=bodies)
def test_interpolate_never_5xx(client, body):
    text = json.dumps(body, allow_nan=True)
    r = client.post("/interpolate", content=text, headers={"content-type": "application/json"})
    check(r, InterpolateResponse)


@RELAXED
@given(
    raw=st.binary(max_size=400),
    ctype=st.sampled_from(
        [
            "application/json",
            "multipart/form-data; boundary=x",
            "multipart/form-data",
            "text/plain",
            "application/x-npz",
        ]
    ),
)
def test_raw_bodies_never_5xx(client, raw, ctype):
    answers = {"/reconstruct": ReconstructResponse, "/interpolate": InterpolateResponse}
    for path, model in answers.items():
        check(client.post(path, content=raw, headers={"content-type": ctype}), model)


def test_random_latents_decode(client):
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (3, 512)).round(6).tolist()
    r = client.post("/interpolate", json={"latents": z, "weights": [0.2, 0.3, 0.5], "strands": 50})
    assert r.status_code == 200
