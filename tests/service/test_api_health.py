"""GET /healthz, /readyz, /v1/model, /metrics, /, and the error shape of unknown routes."""

from __future__ import annotations

from hairnet.model_folder import GEOMETRY, GRAPH_FILES
from service.schemas import FORMAT_NAMES, Health, ModelDescription, Readiness
from tests.service.svc_helpers import assert_error, upload, validated


def test_healthz(client):
    r = client.get("/healthz")
    assert validated(r, Health) == {"status": "ok"}
    assert r.headers["x-model-version"] == "dev-0"


def test_readyz_after_warmup(client):
    r = client.get("/readyz")
    assert validated(r, Readiness) == {"status": "ready", "model_version": "dev-0"}


def test_model_description(client, dev_model_dir):
    info = validated(client.get("/v1/model"), ModelDescription)
    assert info["name"] == "hairnet-dev" and info["version"] == "dev-0"
    assert info["precision"] == "fp32"
    assert info["latent_dim"] == 512 and info["feature_channels"] == 16
    assert info["points_per_strand"] == 100 and info["max_strands"] == 30000
    assert info["formats"] == list(FORMAT_NAMES)
    assert set(info["hashes"]) == {*GEOMETRY, *GRAPH_FILES}
    assert all(len(h) == 64 for h in info["hashes"].values())
    assert info["batching"]["max_batch"] == 8


def test_int8_variant_loads(make_client):
    with make_client(precision="int8") as c:
        info = validated(c.get("/v1/model"), ModelDescription)
        assert info["precision"] == "int8"
        assert "int8/encoder.onnx" in info["hashes"]


def test_metrics_text_format(client, orientation_png):
    assert client.post("/reconstruct", **upload(orientation_png, format="data")).status_code == 200
    client.get("/nope")
    r = client.get("/metrics")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/plain")
    text = r.text
    for name in (
        "hairnet_requests_total",
        "hairnet_request_seconds_bucket",
        "hairnet_queue_wait_seconds_bucket",
        "hairnet_batch_size_bucket",
        "hairnet_queue_depth",
        "hairnet_stage_seconds_bucket",
        "hairnet_errors_total",
        "hairnet_in_flight",
        "hairnet_model_info",
    ):
        assert name in text, name
    assert 'hairnet_requests_total{endpoint="/reconstruct",status="200"}' in text
    assert 'hairnet_stage_seconds_count{stage="strand_decoder"}' in text
    assert 'hairnet_errors_total{code="not_found"}' in text
    assert 'hairnet_model_info{name="hairnet-dev",precision="fp32",version="dev-0"} 1.0' in text


def test_index_without_web_build(client):
    r = client.get("/")
    assert r.status_code == 200
    assert r.json()["docs"] == "/docs"


def test_web_page_served_when_built(make_client, tmp_path):
    (tmp_path / "index.html").write_text("<h1>HairNet</h1>")
    with make_client(static_dir=tmp_path) as c:
        r = c.get("/")
        assert r.status_code == 200 and "HairNet" in r.text
        assert validated(c.get("/healthz"), Health) == {"status": "ok"}  # routes win over the mount
        assert_error(c.get("/missing.js"), 404, "not_found")


def test_unknown_route_and_method(client):
    assert_error(client.get("/v1/nothing"), 404, "not_found", "no such endpoint: GET /v1/nothing")
    assert_error(
        client.get("/reconstruct"), 405, "method_not_allowed", "GET is not allowed on /reconstruct"
    )
