"""The view an orientation image was seen from, estimated from its label channel.

A SPEC §5 label marks the body (0.5) where the bust is seen and the hair (1.0) over it;
the bust rendered at the right view covers every body pixel and no background pixel.
The score of a view is the count of body pixels the bust misses plus background pixels
it covers (hair pixels cost nothing: hair may hide the bust or lie beyond it), and half
a point for each pixel of the face's front half labelled hair less one labelled body
(the bust is symmetric: only the face tells a head turned left from right, or front
from back), on a 64×64 grid. A bank of bust silhouettes over a coarse grid of views (ry
every 15°, tx and ty every 5 cm, tz every 15 cm; drawn on a 32×32 grid, built once per
bust) gives the best start by one matrix product; a pattern search over all six
parameters (steps halved three times) refines it, scoring each view by casting only the
rays that can meet the bust (`camera_kernels.silhouette` without drawing) and each view
once. Its cost is in docs/BENCHMARKS.md (bench/e2e.py's `view` column). Weak on ry: the
turn of the head is told by the face alone.
"""

from __future__ import annotations

import threading

import numpy as np

from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, RANDOM_VIEW_BOUNDS, View, camera_matrix
from hairnet.orientation import LABEL_BACKGROUND, LABEL_BODY, label_shares

from . import camera_kernels

SIZE = 64
BANK_SIZE = 32  # the bank only picks the search's start: a quarter of the pixels to read
# (low, high) of each view parameter: SPEC §4's random views with slack
RANGES = {
    "rx": (-30.0, 30.0),
    "ry": (-180.0, 180.0),
    "rz": (-30.0, 30.0),
    "tx": (-0.3, 0.3),
    "ty": (-0.3, 0.3),
    "tz": (-1.0, 0.5),
}
NAMES = tuple(RANGES)
_STEPS = np.array([4.0, 6.0, 4.0, 0.02, 0.02, 0.06])
_bank: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
_lock = threading.Lock()


def check_view(values: dict[str, float]) -> View:
    """A view from its six named parameters; raises ValueError naming the first one out of
    its range (`RANGES`) or not a finite number."""
    for name in NAMES:
        v = values[name]
        lo, hi = RANGES[name]
        if not (isinstance(v, (int, float)) and np.isfinite(v) and lo <= v <= hi):
            unit = "degrees" if name.startswith("r") else "metres"
            raise ValueError(f"view.{name} must be a number in [{lo}, {hi}] {unit}, got {v!r}")
    return View(**{n: float(values[n]) for n in NAMES})


FACE = 1  # the face ellipsoid of the project's bust (hairnet.bust: cranium, face, …)
FACE_WEIGHT = 0.5
_NO_MAPS = np.empty((0, 0, 0), np.float32)  # `silhouette` scores without drawing


def _render(view: View, ell: np.ndarray, size: int = SIZE) -> np.ndarray:
    """(2·size²,) float32: bust silhouette, then the face's front half."""
    out = np.empty((2, size, size), np.float32)
    no_weights = np.zeros((2, size, size), np.float32)
    camera_kernels.silhouette(camera_matrix(view), ell, FACE, FOCAL_PX, no_weights, out)
    return out.ravel()


def _views_bank(bust: Bust) -> tuple[np.ndarray, np.ndarray]:
    """(V, 6) coarse views and (V, 2·BANK_SIZE²) float32 their silhouettes, once per bust."""
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    key = ell.tobytes()
    with _lock:
        if key in _bank:
            return _bank[key]
        grid = (
            np.array(
                np.meshgrid(
                    [0.0],
                    np.arange(-90, 91, 15.0),
                    [0.0],
                    np.linspace(-0.1, 0.1, 5),
                    np.linspace(-0.1, 0.1, 5),
                    np.linspace(-0.6, 0.0, 5),
                    indexing="ij",
                )  # fmt: skip
            )
            .reshape(6, -1)
            .T
        )
        masks = np.stack([_render(View.from_array(v), ell, BANK_SIZE) for v in grid])
        _bank[key] = (grid, masks)
        return _bank[key]


def _weights(label: np.ndarray, size: int = SIZE) -> np.ndarray:
    """(2·size²,) float32: per bust pixel +1 on background, −1 on body; per face pixel
    ±FACE_WEIGHT on hair / body (a face is rarely all hidden by hair)."""

    body = label_shares(label, LABEL_BODY, size)
    background = label_shares(label, LABEL_BACKGROUND, size)
    hair = 1.0 - body - background
    w = np.concatenate([(background - body).ravel(), FACE_WEIGHT * (hair - body).ravel()])
    return w.astype(np.float32)


def estimate_view(image: np.ndarray, bust: Bust) -> View:
    """The view of a (3, 256, 256) SPEC §5 input, from its label channel (see the module);
    the front view when the label has no body pixel."""
    label = np.asarray(image[2])
    if not (label == LABEL_BODY).any():
        return View()
    w = _weights(label)
    grid, masks = _views_bank(bust)
    best = grid[int(np.argmin(masks @ _weights(label, BANK_SIZE)))].copy()
    ell = np.ascontiguousarray(bust.ellipsoids, np.float64)
    lo, hi = np.array(RANDOM_VIEW_BOUNDS).T * 1.5
    hi[5] = 0.2

    w_maps = w.reshape(2, SIZE, SIZE)
    scores: dict[bytes, float] = {}  # the search comes back to views it has scored

    def score(v: np.ndarray) -> float:
        key = v.tobytes()
        if key not in scores:
            cam = camera_matrix(View.from_array(v))
            scores[key] = camera_kernels.silhouette(cam, ell, FACE, FOCAL_PX, w_maps, _NO_MAPS)
        return scores[key]

    s = score(best)
    steps = _STEPS.copy()
    for _ in range(3):
        moved = True
        while moved:
            moved = False
            for a in range(6):
                for sign in (1.0, -1.0):
                    v = best.copy()
                    v[a] = np.clip(v[a] + sign * steps[a], lo[a], hi[a])
                    sv = score(v)
                    if sv < s - 1e-6:
                        best, s, moved = v, sv, True
        steps /= 2
    return View.from_array(np.round(best, 4))


def warm_up(bust: Bust) -> None:
    """Build the silhouette bank (and compile the kernel) before the first request."""
    _views_bank(bust)
