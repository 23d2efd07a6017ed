"""Hair mask source b: a pluggable ONNX face-parsing model named by the settings.

The mask is soft, (S', S') float32 in [0, 1], with its map photo px → map px; the
preprocessing (`photo_input.preprocess`, its `mask` stage) warps it into the analysis frame.

Face-parsing contract, for models such as BiSeNet trained on CelebAMask-HQ:
- input: one tensor (1, 3, S, S) float32 RGB (layout "NCHW", or (1, S, S, 3) with
  layout "NHWC"), value = (rgb/255 − mean) / std, defaults ImageNet mean/std, S = 512;
  the crop is a square around the face, `crop_factor` × the forehead–chin distance,
  centred `centre_shift` face heights above the face's centre (CelebA-HQ-like framing);
- output: the first output, either logits / probabilities (1, C, S', S') (or NHWC with
  layout "NHWC"), or an integer label map (1, S', S'); S' may differ from S;
- hair: the class indices in `hair_labels` (CelebAMask-HQ order as BiSeNet uses it:
  0 background, 1 skin, ..., 17 hair, 18 hat → hair_labels = (17,)). With logits the
  hair probability is the softmax mass of those classes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import affine, errors, model_sessions


@dataclass(frozen=True)
class FaceParsingModel:
    """A pluggable ONNX face-parsing model (the contract: the module docstring).

    path : .onnx file; input_size : S; layout : 'NCHW' | 'NHWC';
    mean, std : per RGB channel, applied to rgb/255; hair_labels : hair class indices;
    crop_factor : crop side / forehead–chin distance; centre_shift : crop centre above the
    face centre, in face heights."""

    path: Path
    input_size: int = 512
    layout: str = "NCHW"
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    hair_labels: tuple[int, ...] = (17,)
    output: str = "logits"  # 'logits' | 'probabilities' (ignored for integer label maps)
    crop_factor: float = 2.6
    centre_shift: float = 0.15

    def crop_affine(self, landmarks_xy: np.ndarray) -> np.ndarray:
        """(2, 3) continuous map photo px → model input px (an upright square crop)."""
        pts = np.asarray(landmarks_xy, np.float64)
        chin, top = pts[152], pts[10]
        height = float(np.linalg.norm(top - chin))
        up = (top - chin) / max(height, 1e-9)
        centre = 0.5 * (chin + top) + self.centre_shift * height * up
        angle = math.atan2(up[0], -up[1])  # the crop's +y (down) is −up
        return affine.roi_affine(centre, self.crop_factor * height, angle, self.input_size)

    def hair_probability(
        self, rgb: np.ndarray, landmarks_xy: np.ndarray, cache: model_sessions.SessionCache
    ) -> tuple[np.ndarray, np.ndarray]:
        """Run the model on the face crop of a photo.

        rgb : (H, W, 3) uint8 photo; landmarks_xy : (468, 2) photo px
        returns : hair probability (S', S') float32 in [0, 1]; the (2, 3) continuous map
                  photo px → that probability map's px
        raises : ModelUnavailable when the file is missing, does not load, or its
                 input/output do not follow the contract
        """
        m = self.crop_affine(landmarks_xy)
        s = self.input_size
        crop = affine.warp(rgb, m, (s, s), border_value=(0, 0, 0))
        x = (crop.astype(np.float32) / 255.0 - np.float32(self.mean)) / np.float32(self.std)
        x = x.transpose(2, 0, 1)[None] if self.layout == "NCHW" else x[None]
        sess = cache.get(self.path)
        try:
            out = sess.run(None, {sess.get_inputs()[0].name: np.ascontiguousarray(x)})[0]
        except Exception as exc:  # onnxruntime's own exception types
            raise errors.ModelUnavailable(
                f"face-parsing model {Path(self.path).name} failed on a {s}×{s} input"
            ) from exc
        prob = self._hair_from_output(np.asarray(out))
        if prob.shape[0] != prob.shape[1]:
            raise errors.ModelUnavailable(
                f"face-parsing model {Path(self.path).name} gave a non-square {prob.shape} map"
            )
        return prob, m * (prob.shape[0] / s)

    def _hair_from_output(self, out: np.ndarray) -> np.ndarray:
        """(S', S') float32 hair probability from the model's first output."""
        name = Path(self.path).name
        if np.issubdtype(out.dtype, np.integer):  # a label map (1, S', S') or (1, 1, S', S')
            labels = out.reshape(out.shape[-2:]) if out.size == np.prod(out.shape[-2:]) else None
            if labels is None:
                raise errors.ModelUnavailable(f"face-parsing model {name} gave labels {out.shape}")
            return np.isin(labels, self.hair_labels).astype(np.float32)
        if out.ndim != 4 or out.shape[0] != 1:
            raise errors.ModelUnavailable(f"face-parsing model {name} gave shape {out.shape}")
        scores = out[0] if self.layout == "NCHW" else out[0].transpose(2, 0, 1)  # (C, S', S')
        if max(self.hair_labels) >= scores.shape[0]:
            raise errors.ModelUnavailable(
                f"face-parsing model {name} has {scores.shape[0]} classes, "
                f"hair label {max(self.hair_labels)} does not exist"
            )
        if self.output == "probabilities":
            p = scores[list(self.hair_labels)].sum(axis=0)
        else:
            e = np.exp(scores - scores.max(axis=0, keepdims=True))
            p = e[list(self.hair_labels)].sum(axis=0) / e.sum(axis=0)
        return np.clip(p, 0.0, 1.0).astype(np.float32)
