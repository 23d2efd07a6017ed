"""Settings: HAIRNET_ environment, validation that refuses unsafe values."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from service.settings import Settings, get_settings
from service.settings_table import settings_table


def test_environment_prefix(monkeypatch, tmp_path):
    monkeypatch.setenv("HAIRNET_MAX_BATCH", "3")
    monkeypatch.setenv("HAIRNET_API_KEYS", "aaaaaaaaaaaaaaaa, bbbbbbbbbbbbbbbb")
    monkeypatch.setenv("HAIRNET_CORS_ORIGINS", "https://a.example,http://localhost:5173")
    monkeypatch.setenv("HAIRNET_PRECISION", "int8")
    monkeypatch.setenv("HAIRNET_MODEL_DIR", str(tmp_path))
    s = Settings()
    assert s.max_batch == 3
    assert s.api_keys == ["aaaaaaaaaaaaaaaa", "bbbbbbbbbbbbbbbb"]
    assert s.cors_origins == ["https://a.example", "http://localhost:5173"]
    assert s.precision == "int8" and s.model_dir == tmp_path


def test_defaults_are_closed():
    s = Settings()
    assert s.api_keys == [] and s.cors_origins == []
    assert s.host == "127.0.0.1"
    assert s.intra_op_threads >= 1


@pytest.mark.parametrize(
    ("env", "message"),
    [
        ({"HAIRNET_API_KEYS": "short"}, "at least 16 characters"),
        ({"HAIRNET_CORS_ORIGINS": "https://a.example/path"}, "is not scheme://host[:port]"),
        ({"HAIRNET_CORS_ORIGINS": "*", "HAIRNET_API_KEYS": "k" * 20}, "would let any web page"),
        ({"HAIRNET_MAX_BATCH": "0"}, "greater than or equal to 1"),
        ({"HAIRNET_QUEUE_SIZE": "2", "HAIRNET_MAX_BATCH": "8"}, "at least max_batch"),
        ({"HAIRNET_PRECISION": "fp16"}, "'fp32' or 'int8'"),
        ({"HAIRNET_MAX_WAIT_MS": "-1"}, "greater than or equal to 0"),
        ({"HAIRNET_REQUEST_TIMEOUT_S": "0"}, "greater than 0"),
    ],
)
def test_unsafe_values_refused(monkeypatch, env, message):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ValidationError, match=message.replace("*", r"\*").replace("[", r"\[")):
        Settings()


def test_unknown_field_refused():
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        Settings(max_bach=3)


def test_cached_dependency():
    get_settings.cache_clear()
    assert get_settings() is get_settings()
    get_settings.cache_clear()


def test_table_lists_every_setting():
    table = settings_table()
    for name in Settings.model_fields:
        assert f"`HAIRNET_{name.upper()}`" in table


@pytest.mark.parametrize("threads", [1, 2])
def test_blas_threads_applied_at_start(make_client, threads):
    """The running service holds numpy's BLAS to HAIRNET_BLAS_THREADS (idle OpenBLAS
    threads spin and slow the model otherwise)."""
    from threadpoolctl import threadpool_info

    with make_client(blas_threads=threads) as client:
        assert client.get("/readyz").status_code == 200
        # numpy's own OpenBLAS (the test process may hold others, loaded later by scipy)
        blas = [lib for lib in threadpool_info() if "numpy" in lib["filepath"]]
        assert blas and all(lib["num_threads"] == threads for lib in blas)


def test_default_workers_follow_the_cores_within_bounds(monkeypatch):
    """One worker per core, but never more than the field allows (a 96-core host must
    still start) nor more than MAX_DEFAULT_WORKERS."""
    import service.cores
    from service.settings import MAX_DEFAULT_WORKERS

    for cores, want in [(1, 1), (2, 2), (16, 16), (96, MAX_DEFAULT_WORKERS)]:
        monkeypatch.setattr(service.cores, "cpu_cores", lambda c=cores: c)
        assert Settings().workers == want


def test_face_parsing_model_is_reachable_from_the_settings(tmp_path):
    """HAIRNET_FACE_PARSING_*: the photo preprocessing takes its mask from that model."""
    from service.flow.prepare import _preprocess_settings
    from tests.preprocess.test_mask import tiny_parsing_model

    path = tiny_parsing_model(tmp_path / "parser.onnx")
    s = Settings(face_parsing_model=path, face_parsing_input_size=64,
                 face_parsing_hair_labels="1,2")  # fmt: skip
    parsing = _preprocess_settings(s).face_parsing
    assert parsing is not None and parsing.path == path
    assert parsing.input_size == 64 and parsing.hair_labels == (1, 2)
    assert _preprocess_settings(Settings()).face_parsing is None
