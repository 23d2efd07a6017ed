"""Shared strand fixtures for the format tests: small, seeded, plausible hairstyles."""

from __future__ import annotations

import numpy as np
import pytest


def make_strands(n: int, p: int, seed: int = 0) -> np.ndarray:
    """n strands of p points hanging from a scalp-sized sphere.

    returns : (n, p, 3) float32, metres, SPEC frame (y up), roots on the upper half of the
        sphere of centre (0, 1.768, −0.006) and radius 0.112
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d[:, 1] = np.abs(d[:, 1])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    roots = np.array([0.0, 1.768, -0.006]) + 0.112 * d
    t = np.linspace(0.0, 1.0, p)[None, :, None]
    length = rng.uniform(0.05, 0.4, size=(n, 1, 1))
    droop = d[:, None, :] * 0.03 * t + np.array([0.0, -1.0, 0.0]) * length * t**1.5
    wiggle = 0.004 * np.sin(20 * t + rng.uniform(0, 6, size=(n, 1, 1)))
    return (roots[:, None, :] + droop + wiggle).astype(np.float32)


def assert_refused(loads, data: bytes, message: str) -> None:
    """`loads(data)` raises a ValueError whose text matches the regex `message`."""
    with pytest.raises(ValueError, match=message):
        loads(data)


def make_ragged(seed: int = 1) -> list[np.ndarray]:
    """Strands of varying length, including a 1-point bald root and a 2-point strand.

    returns : 7 arrays (p_i, 3) float32, metres; lengths 100, 1, 2, 37, 1, 150, 5
    """
    base = make_strands(7, 150, seed)
    return [base[i, :k].copy() for i, k in enumerate((100, 1, 2, 37, 1, 150, 5))]


@pytest.fixture
def strands() -> np.ndarray:
    """(64, 100, 3) float32, metres."""
    return make_strands(64, 100)


@pytest.fixture
def ragged() -> list[np.ndarray]:
    """7 strands (p_i, 3) float32, two of them bald roots."""
    return make_ragged()


def assert_same_strands(actual, expected) -> None:
    """Exact equality, strand by strand, with dtype float32 and shape (p_i, 3)."""
    assert len(actual) == len(expected)
    for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
        a = np.asarray(a)
        assert a.dtype == np.float32, f"strand {i}: dtype {a.dtype}"
        assert a.shape == np.shape(e), f"strand {i}: shape {a.shape} != {np.shape(e)}"
        np.testing.assert_array_equal(a, e, err_msg=f"strand {i}")
