"""Shared fixtures: real test photos as upload bytes, one session cache, one full run."""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

DATA = Path(__file__).resolve().parents[1] / "data"

cv2.setNumThreads(2)


def encode(rgb: np.ndarray, fmt: str = "PNG", **kw) -> bytes:
    """(H, W, 3|4) or (H, W) uint8 → image bytes in `fmt` (Pillow)."""
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, fmt, **kw)
    return buf.getvalue()


@pytest.fixture(scope="session")
def astronaut() -> np.ndarray:
    """(512, 512, 3) uint8 RGB: scikit-image's astronaut (Eileen Collins, NASA, PD)."""
    from skimage import data

    return data.astronaut()


@pytest.fixture(scope="session")
def astronaut_png(astronaut) -> bytes:
    return encode(astronaut, "PNG")


@pytest.fixture(scope="session")
def astronaut_jpeg(astronaut) -> bytes:
    return encode(astronaut, "JPEG", quality=92)


@pytest.fixture(scope="session")
def hopper_jpeg() -> bytes:
    """512×600 JPEG portrait (U.S. Navy photo, public domain; tests/data/README.md)."""
    return (DATA / "grace_hopper.jpg").read_bytes()


@pytest.fixture(scope="session")
def rocket_jpeg() -> bytes:
    """A real photo without a face (scikit-image's rocket, public domain)."""
    from skimage import data

    return encode(data.rocket(), "JPEG", quality=90)


@pytest.fixture(scope="session")
def cache():
    from service.preprocess.model_sessions import SessionCache

    return SessionCache(threads=2)


@pytest.fixture(scope="session")
def astronaut_result(astronaut_png, cache):
    """One full run on the astronaut with debug images (shared by several tests)."""
    from service.preprocess import preprocess

    return preprocess(astronaut_png, debug_images=True, cache=cache)
