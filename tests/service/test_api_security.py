"""API keys (401), CORS (closed by default), body limits (413, declared and streamed)."""

from __future__ import annotations

from tests.service.svc_helpers import assert_error, upload

KEY = "k" * 24
OTHER = "s3cret-key-number-two"


def test_api_keys(make_client, orientation_png):
    with make_client(api_keys=[KEY, OTHER]) as c:
        r = c.post("/reconstruct", **upload(orientation_png, strands=5))
        assert_error(r, 401, "unauthorized", "an API key is required: send it as X-API-Key")
        assert r.headers["www-authenticate"] == "Bearer"
        r = c.post(
            "/reconstruct",
            headers={"X-API-Key": "wrong-key-wrong-key"},
            **upload(orientation_png, strands=5),
        )
        assert_error(r, 401, "unauthorized", "the API key is not valid")
        assert_error(c.get("/v1/model"), 401, "unauthorized")
        assert_error(c.post("/interpolate", json={}), 401, "unauthorized")
        ok = c.post(
            "/reconstruct", headers={"X-API-Key": KEY}, **upload(orientation_png, strands=5)
        )
        assert ok.status_code == 200
        ok = c.get("/v1/model", headers={"Authorization": f"Bearer {OTHER}"})
        assert ok.status_code == 200
        for open_path in ("/healthz", "/readyz", "/metrics", "/", "/openapi.json"):
            assert c.get(open_path).status_code == 200, open_path
        assert 'hairnet_errors_total{code="unauthorized"} 4.0' in c.get("/metrics").text


def test_cors_closed_by_default(client):
    r = client.options(
        "/reconstruct",
        headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST"},
    )
    assert "access-control-allow-origin" not in r.headers
    r = client.get("/healthz", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_allows_listed_origins(make_client):
    with make_client(cors_origins=["https://app.example"]) as c:
        r = c.options(
            "/reconstruct",
            headers={"Origin": "https://app.example", "Access-Control-Request-Method": "POST"},
        )
        assert r.status_code == 200
        assert r.headers["access-control-allow-origin"] == "https://app.example"
        r = c.get("/healthz", headers={"Origin": "https://app.example"})
        assert r.headers["access-control-allow-origin"] == "https://app.example"
        assert "X-Latent" in r.headers["access-control-expose-headers"]
        r = c.options(
            "/reconstruct",
            headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST"},
        )
        assert r.headers.get("access-control-allow-origin") != "https://evil.example"


def test_cors_preflight_needs_no_key(make_client):
    with make_client(cors_origins=["https://app.example"], api_keys=[KEY]) as c:
        r = c.options(
            "/reconstruct",
            headers={"Origin": "https://app.example", "Access-Control-Request-Method": "POST"},
        )
        assert r.status_code == 200


def test_declared_body_over_limit(make_client):
    with make_client(max_body_bytes=4096) as c:
        r = c.post(
            "/reconstruct",
            content=b"x" * 5000,
            headers={"content-type": "multipart/form-data; boundary=b"},
        )
        assert_error(r, 413, "too_large", "the request body is larger than the 4096-byte limit")


def test_streamed_body_over_limit(make_client, orientation_png):
    with make_client(max_body_bytes=4096) as c:

        def chunks():
            yield b'--b\r\nContent-Disposition: form-data; name="image"; filename="a"\r\n\r\n'
            for _ in range(10):
                yield b"\x00" * 1000
            yield b"\r\n--b--\r\n"

        r = c.post(
            "/reconstruct",
            content=chunks(),
            headers={"content-type": "multipart/form-data; boundary=b"},
        )
        assert "content-length" not in r.request.headers
        assert_error(r, 413, "too_large", "the request body is larger than the 4096-byte limit")
        assert c.get("/readyz").status_code == 200


def test_bad_content_length(client):
    r = client.post(
        "/reconstruct",
        content=b"abc",
        headers={"content-type": "multipart/form-data; boundary=b", "content-length": "abc"},
    )
    assert r.status_code == 400
