"""The view head: the SPEC §4 view an orientation input was seen from, read by the network.

An orientation upload without a `view` field needs its view for the fitting stage. The
label channel alone (`reconstruct.view.estimate_view`, the fallback) cannot tell a head
turned left from one turned right, or seen from the front from one seen from behind,
where hair hides the face. The encoder's latent code can: to place strands in the bust's
frame from a picture in any view, the network must have read the view. The head is a
small MLP, trained on the frozen encoder's codes of rendered training views
(`training.view_head`), that maps

    [z (512), the label's body and hair shares on a 16×16 grid (2·256)] → (rx, ry, rz, tx, ty, tz)

The label's shares give the body's place and size in the picture, which the code holds
only loosely. It runs in numpy in the model worker, right after the encoder
(`strand_jobs`, jobs with `read_view`), in well under a millisecond.

The head belongs to the encoder it was trained on: `training.view_head` writes it into
the model folder (`view_head.npz`, hashed in `model.json`) after every export, and a
model folder without one falls back to the label search. Its measured errors are in the
folder's `model.json` (`view_head`) and the model card.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairnet.camera import RANDOM_VIEW_BOUNDS, VIEW_NAMES, View
from hairnet.model_folder import ModelLoadError
from hairnet.orientation import LABEL_BODY, LABEL_HAIR, label_shares

SHARE_SIDE = 16  # the label read at 16×16: enough for the body's place and scale
# (low, high) each prediction is clipped to: the views the head was trained on
LIMITS = np.array(RANDOM_VIEW_BOUNDS)


def body_and_hair_shares(image: np.ndarray) -> np.ndarray:
    """(2·SHARE_SIDE²,) float32: the share of body, then of hair pixels, of each cell of a
    SHARE_SIDE² grid over a (3, 256, 256) SPEC §5 input's label channel."""
    label = np.asarray(image[2])
    shares = [label_shares(label, v, SHARE_SIDE).ravel() for v in (LABEL_BODY, LABEL_HAIR)]
    return np.concatenate(shares)


def feature_width(latent_dim: int) -> int:
    """The length of `features` for codes of `latent_dim` values."""
    return latent_dim + 2 * SHARE_SIDE * SHARE_SIDE


def features(latent: np.ndarray, image: np.ndarray) -> np.ndarray:
    """(D + 2·SHARE_SIDE²,) float32: the head's input for one sample.

    latent : (D,) float32, the encoder's code of `image`; image : (3, 256, 256)
    """
    return np.concatenate([np.asarray(latent, np.float32).ravel(), body_and_hair_shares(image)])


def silu(x: np.ndarray) -> np.ndarray:
    return x / (1.0 + np.exp(-x))


@dataclass(frozen=True)
class ViewHead:
    """An MLP with SiLU between its layers; outputs de-standardised by mean and scale.

    weights, biases : per layer (in, out) and (out,) float32
    mean, scale : (6,) float32, the training views' mean and standard deviation
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    mean: np.ndarray
    scale: np.ndarray

    FILE = "view_head.npz"

    def predict(self, x: np.ndarray) -> np.ndarray:
        """x : (N, F) float32 `features` → (N, 6) float64 views, clipped to LIMITS."""
        h = np.asarray(x, np.float32)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if i < len(self.weights) - 1:
                h = silu(h)
        v = h.astype(np.float64) * self.scale + self.mean
        return np.clip(v, LIMITS[:, 0], LIMITS[:, 1])

    def __call__(self, latent: np.ndarray, image: np.ndarray) -> View:
        """The view of one input from its code (D,) and its (3, 256, 256) SPEC §5 image."""
        return View.from_array(np.round(self.predict(features(latent, image)[None])[0], 4))

    def save(self, path: str | Path) -> None:
        arrays = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays |= {f"b{i}": b for i, b in enumerate(self.biases)}
        np.savez(path, mean=self.mean, scale=self.scale, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> ViewHead:
        """Read a head; raises ModelLoadError naming the file when it is not one."""
        try:
            with np.load(path) as f:
                layers = sum(1 for k in f.files if k.startswith("w"))
                head = cls(
                    tuple(f[f"w{i}"].astype(np.float32) for i in range(layers)),
                    tuple(f[f"b{i}"].astype(np.float32) for i in range(layers)),
                    f["mean"].astype(np.float64),
                    f["scale"].astype(np.float64),
                )
        except Exception as e:  # zip/key errors all mean the same here
            raise ModelLoadError(f"model file {path} is not a view head: {e}") from e
        if not layers or head.weights[-1].shape[1] != len(VIEW_NAMES):
            raise ModelLoadError(f"model file {path} is not a view head: it must give 6 values")
        return head
