"""Fixtures for the service tests: a tiny dev model (built with onnx.helper), the shipped
model when it exists, app clients, and orientation-image uploads."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

warnings.filterwarnings("ignore", message=".*httpx.*")
from fastapi.testclient import TestClient  # noqa: E402

from service.app import create_app  # noqa: E402
from service.settings import Settings  # noqa: E402
from tests.service.svc_helpers import orientation_image, png_bytes  # noqa: E402


@pytest.fixture(scope="session")
def dev_model_dir(tmp_path_factory) -> Path:
    from service.inference.devmodel import build_dev_model

    return build_dev_model(tmp_path_factory.mktemp("model") / "hairnet-dev")


@pytest.fixture(scope="session")
def make_settings(dev_model_dir) -> Callable[..., Settings]:
    """Settings for the dev model with overrides (the environment is ignored)."""

    def make(**overrides) -> Settings:
        base = {
            "model_dir": dev_model_dir,
            "intra_op_threads": 1,
            "max_wait_ms": 2.0,
            "static_dir": dev_model_dir / "no-web",
        }
        return Settings(**(base | overrides))

    return make


@pytest.fixture(scope="session")
def make_client(make_settings) -> Callable[..., contextlib.AbstractContextManager[TestClient]]:
    """`with make_client(**settings) as client:` an app with its lifespan running."""

    @contextlib.contextmanager
    def make(**overrides) -> Iterator[TestClient]:
        app = create_app(make_settings(**overrides))
        with TestClient(app, raise_server_exceptions=False) as client:
            yield client

    return make


@pytest.fixture(scope="module")
def client(make_client) -> Iterator[TestClient]:
    """A client of the dev model with default settings, shared by a module."""
    with make_client() as c:
        yield c


@pytest.fixture(scope="session")
def orientation_png() -> bytes:
    return png_bytes(orientation_image(0))


@pytest.fixture(scope="session")
def orientation_png_b() -> bytes:
    return png_bytes(orientation_image(7, hair_box=(30, 180, 40, 216)))
