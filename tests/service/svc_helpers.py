"""Helpers shared by the service tests (and the load suite): synthetic uploads, the error
shape check, the shipped model's location."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pydantic import BaseModel

from hairnet import orientation
from hairnet.model_folder import FILES

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "models" / "hairnet-v1"


def shipped_model() -> Path | None:
    """The model the end-to-end tests run against: $HAIRNET_TEST_MODEL_DIR if set, else
    models/hairnet-v1 when every file of the contract is there."""
    folder = Path(os.environ.get("HAIRNET_TEST_MODEL_DIR") or SHIPPED)
    if all((folder / f).is_file() for f in FILES):
        return folder
    return None


def orientation_image(seed: int = 0, hair_box=(40, 150, 50, 206)) -> np.ndarray:
    """A synthetic SPEC §5 image: a hair region with a smooth direction field over a body.

    returns : (3, 256, 256) float32
    """
    rng = np.random.default_rng(seed)
    label = np.zeros((256, 256), np.float32)
    label[120:256, 70:186] = orientation.LABEL_BODY
    r0, r1, c0, c1 = hair_box
    label[r0:r1, c0:c1] = orientation.LABEL_HAIR
    yy, xx = np.mgrid[0:256, 0:256] / 256.0
    phi = rng.uniform(0, np.pi) + 1.5 * np.sin(3 * xx + rng.uniform(0, 6)) * yy
    return orientation.encode(phi, label)


def png_bytes(image: np.ndarray) -> bytes:
    """(3, 256, 256) SPEC §5 image → PNG bytes as the official tools store it (BGR)."""
    import cv2

    return cv2.imencode(".png", orientation.to_bgr8(image))[1].tobytes()


def upload(png: bytes, **fields) -> dict:
    """requests-style kwargs of a /reconstruct call with an orientation upload."""
    data = {
        "input": "orientation",
        **{k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in fields.items()},
    }
    return {"files": {"image": ("orientation.png", png, "image/png")}, "data": data}


def assert_error(response, status: int, code: str, fragment: str | None = None) -> dict:
    """The one error shape, with its status, code and (part of) its message."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    assert set(body) == {"error"}, body
    assert set(body["error"]) == {"code", "message"}, body
    assert body["error"]["code"] == code, body
    if fragment is not None:
        assert fragment in body["error"]["message"], body["error"]["message"]
    return body["error"]


def validated(response, model: type[BaseModel], status: int = 200) -> dict:
    """The JSON body of an answer, checked against its response model (service/schemas.py):
    the status, the content type, every field as the model types it and no field it does
    not declare (the routers write these answers themselves, past pydantic)."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    parsed = model.model_validate(body)
    assert parsed.model_dump(mode="json", exclude_unset=True) == body, "fields off the model"
    return body
