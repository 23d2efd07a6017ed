"""The fields and headers every strand answer carries: counts, grid, timings, latent, view."""

from __future__ import annotations

import base64

import numpy as np

from hairnet.camera import View
from hairnet.model_folder import POINTS

# A /reconstruct answer's timed stages, in the order a request takes them: `view` only for
# an orientation upload without `view`, `mirror` only with mirror averaging (its encoder and
# decoder passes are in theirs), `fit` only with fitting, and `total` after them (a photo
# adds its preprocessing's own stages as `preprocess.NAME`).
STAGES = (
    "preprocess",
    "view",
    "queue",
    "encoder",
    "decoder",
    "upsample",
    "strand_decoder",
    "mirror",
    "fit",
    "reconstruct",
    "export",
)


def summary(version: str, count: int, height: int, width: int, ms: dict[str, float]) -> dict:
    """The fields every strand answer starts with: model, counts, grid, timings (ms)."""
    return {
        "model_version": version,
        "strand_count": count,
        "points_per_strand": POINTS,
        "point_count": count * POINTS,
        "grid": {"height": height, "width": width},
        "timings": ms,
    }


def latent_list(z: np.ndarray) -> list[float]:
    """(D,) float32 → shortest decimal that reads back as the same float32."""
    return [float(str(v)) for v in np.asarray(z, np.float32)]


def latent_header(z: np.ndarray) -> str:
    """(D,) float32 → base64 of its little-endian bytes (the `X-Latent` header)."""
    return base64.b64encode(np.asarray(z, "<f4").tobytes()).decode("ascii")


def timings_ms(timings: dict[str, float]) -> dict[str, float]:
    """stage → seconds  ⇒  stage → milliseconds, rounded to 0.01 ms."""
    return {k: round(1000.0 * v, 2) for k, v in timings.items()}


def server_timing(timings_in_ms: dict[str, float]) -> str:
    """The `Server-Timing` header (browsers' devtools show it)."""
    return ", ".join(f"{k.replace('.', '-')};dur={v}" for k, v in timings_in_ms.items())


def view_header(view: View) -> str:
    """The `X-View` header: rx,ry,rz,tx,ty,tz (degrees, metres)."""
    return ",".join(f"{float(x):.4g}" for x in view.as_array())


def view_json(view: View | None, source: str) -> dict | None:
    """The answer's `view` object (None when no view was needed)."""
    if view is None:
        return None
    return {
        **{k: round(float(getattr(view, k)), 4) for k in ("rx", "ry", "rz", "tx", "ty", "tz")},
        "source": source,
    }
