"""The maths of `POST /interpolate` (paper appendix A): the blend weights of every frame,
the checked latent codes they blend, and which frames are one image's own hairstyle."""

from __future__ import annotations

from itertools import product

import numpy as np

from .error_answers import invalid
from .flow.deliver import FitTarget
from .schemas import InterpolateRequest
from .settings import Settings

LATENT_TOLERANCE = 1e-3  # tanh outputs, after float32 rounding and int8 quantisation


def frame_weights(req: InterpolateRequest, k: int, settings: Settings) -> np.ndarray:
    """The blend weights of every frame, (m, k) float64, rows summing to 1."""
    given = [name for name in ("weights", "corners", "steps") if getattr(req, name) is not None]
    if len(given) > 1:
        raise invalid(f"give one of weights, corners and steps, not {' and '.join(given)}")
    if req.weights is not None:
        w = np.asarray(req.weights, np.float64)
        if len(w) != k:
            raise invalid(f"weights has {len(w)} values for {k} hairstyles")
        if not np.isfinite(w).all():  # pragma: no cover - refused by the schema already
            raise invalid("weights must be finite numbers")
        if (w < 0).any():
            raise invalid("weights must not be negative")
        with np.errstate(over="ignore"):
            total = w.sum()
        if not np.isfinite(total):
            raise invalid("the sum of the weights overflows (it must be finite): scale them down")
        if total <= 0:
            raise invalid("weights must not all be zero")
        return (w / total)[None]
    if req.corners is not None:
        if k != 4:
            raise invalid(f"corners needs exactly 4 hairstyles, got {k}")
        s, t = req.corners
        if not (0 <= s <= 1 and 0 <= t <= 1):
            raise invalid("corners [s, t] must both lie in [0, 1]")
        return np.array([[(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t]])
    if req.steps is not None:
        if not 2 <= req.steps <= settings.max_steps:
            raise invalid(f"steps must be between 2 and {settings.max_steps}, got {req.steps}")
        a = np.linspace(0.0, 1.0, req.steps)
        if k == 2:
            return np.stack([1 - a, a], axis=1)
        if k == 4:
            return np.array(
                [[(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t] for t, s in product(a, a)]
            )
        raise invalid(f"steps needs 2 hairstyles (a sequence) or 4 (a grid), got {k}")
    return np.full((1, k), 1.0 / k)


def check_latents(latents: list[list[float]], dim: int, name: str = "latents") -> np.ndarray:
    """(k, D) float32 codes, checked: length D, values in [-1, 1] (tanh range); `name`
    is the field's, for the messages."""
    for i, z in enumerate(latents):
        if len(z) != dim:
            raise invalid(f"{name}[{i}] has {len(z)} values; this model's codes have {dim}")
    arr = np.asarray(latents, np.float64).reshape(len(latents), dim)
    if not np.isfinite(arr).all():  # pragma: no cover - refused by the schema already
        raise invalid(f"{name} must be finite numbers (no NaN or infinity)")
    bad = np.abs(arr) > 1 + LATENT_TOLERANCE
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise invalid(
            f"{name}[{i}][{j}] = {arr[i, j]:g} lies outside [-1, 1], the range of the "
            "encoder's codes"
        )
    return np.clip(arr, -1, 1).astype(np.float32)


def fit_target(weights: np.ndarray, prepared: list) -> FitTarget | None:
    """The image a frame is fitted to: the one whose own hairstyle it is (weight 1); a
    blend of several matches no picture and is left as the network decodes it."""
    if not prepared:
        return None
    i = int(np.argmax(weights))
    if weights[i] < 1.0 - 1e-6 or prepared[i].view is None:
        return None
    return FitTarget.of(prepared[i])
