"""Fixtures of the load suite: the model folder (shipped, else the dev model) and paths."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service.svc_helpers import shipped_model


@pytest.fixture(scope="session")
def model_dir(tmp_path_factory) -> Path:
    shipped = shipped_model()
    if shipped is not None:
        return shipped
    from service.inference.devmodel import build_dev_model

    return build_dev_model(tmp_path_factory.mktemp("load") / "hairnet-dev")


@pytest.fixture
def base_env(model_dir, tmp_path) -> dict[str, str]:
    return {
        "HAIRNET_MODEL_DIR": str(model_dir),
        "HAIRNET_STATIC_DIR": str(tmp_path / "no-web"),
        "MALLOC_ARENA_MAX": "2",  # as in the image: per-thread arenas look like growth
    }
