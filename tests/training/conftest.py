"""Tiny dataset shards in the docs/ARCHITECTURE.md format, random but plausible.

Strands leave their root along the scalp normal, bend toward gravity and carry a small
wave; images are a hair blob over a body blob with smooth orientations (SPEC §5 encoding).
Enough to exercise loading, training, export and evaluation, not to learn anything real.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hairnet.orientation import encode
from hairnet.scalp import grid_scalp

CLASSES = [f"{s}-{k}" for s in ("XS", "S", "M", "L", "XL", "XXL") for k in ("straight", "curly")]


def fake_strands(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """offsets (32, 32, 100, 3) and curvatures (32, 32, 100), metres, 0 in masked cells."""
    scalp = grid_scalp()
    length = rng.uniform(0.05, 0.5)
    stiff = rng.uniform(0.1, 0.6)
    s = np.linspace(0.0, 1.0, 100)[:, None]  # (100, 1) arc parameter
    normal = scalp.normals[:, :, None, :]  # (32, 32, 1, 3)
    down = np.array([0.0, -1.0, -0.3])
    blend = np.clip(s / stiff, 0, 1)  # (100, 1): normal → gravity
    direction = (1 - blend) * normal + blend * down  # (32, 32, 100, 3)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    points = np.cumsum(direction * (length / 99), axis=2)
    points -= points[:, :, :1]  # starts at the root
    wave = 0.01 * np.sin(2 * np.pi * s[:, 0] * rng.uniform(2, 8))  # (100,)
    points[..., 0] += wave * s[:, 0]
    points[~scalp.mask] = 0.0
    curv = np.zeros(points.shape[:3])
    curv[:, :, 1:-1] = np.linalg.norm(
        2 * points[:, :, 1:-1] - points[:, :, :-2] - points[:, :, 2:], axis=-1
    )
    return points.astype(np.float16), curv.astype(np.float16)


def fake_image(rng: np.random.Generator) -> np.ndarray:
    """(3, 256, 256) uint8 orientation image × 255."""
    yy, xx = np.mgrid[0:256, 0:256] / 256.0
    cx, cy, r = rng.uniform(0.4, 0.6), rng.uniform(0.3, 0.45), rng.uniform(0.15, 0.3)
    body = ((xx - 0.5) ** 2 + (yy - 0.85) ** 2 < 0.1) | ((xx - 0.5) ** 2 + (yy - 0.45) ** 2 < 0.02)
    hair = ((xx - cx) ** 2 + (yy - cy) ** 2 < r * r) & ~((yy > cy) & (np.abs(xx - 0.5) < 0.1))
    label = np.where(hair, 1.0, np.where(body, 0.5, 0.0))
    phi = np.pi / 2 + 3.0 * (xx - cx) + rng.normal(0, 0.1, xx.shape)
    return np.round(encode(phi, label) * 255).astype(np.uint8)


def write_fake_shards(
    root: Path, n_hairstyles: int = 8, views: int = 2, per_shard: int = 4, seed: int = 0
) -> Path:
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    names = []
    for s, lo in enumerate(range(0, n_hairstyles, per_shard)):
        n = min(per_shard, n_hairstyles - lo)
        strands = [fake_strands(rng) for _ in range(n)]
        offsets = np.stack([o for o, _ in strands])
        arrays = {
            "images": np.stack([[fake_image(rng) for _ in range(views)] for _ in range(n)]),
            "offsets": offsets,
            "curvatures": np.stack([c for _, c in strands]),
            # "visible": roughly the side facing the camera and the outer half of the strand
            "visibility": (
                (offsets[:, None, ..., 2] + rng.normal(0, 0.02, (n, views, 1, 1, 1)) > -0.02)
                & (rng.random((n, views, 32, 32, 100)) < 0.8)
            ),
            # rx, ry, rz degrees; tx, ty, tz metres: near the SPEC's frontal framing
            "views": (
                rng.uniform(-1, 1, (n, views, 6)) * [10, 30, 5, 0.03, 0.03, 0.1]
                + [0, 0, 0, 0, 0, -0.25]
            ).astype(np.float32),
            "classes": rng.integers(0, len(CLASSES), n).astype(np.int8),
            "seeds": (seed * 1000 + lo + np.arange(n)).astype(np.int64),
        }
        name = f"shard-{s:05d}.npz"
        np.savez_compressed(root / name, **arrays)
        names.append(name)
    meta = {"classes": CLASSES, "views": views, "hairstyles": n_hairstyles, "shards": names}
    (root / "meta.json").write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="session")
def shards(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fake_shards(tmp_path_factory.mktemp("data") / "synth")


@pytest.fixture(scope="session")
def test_shards(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fake_shards(tmp_path_factory.mktemp("data") / "test", n_hairstyles=3, seed=1)
