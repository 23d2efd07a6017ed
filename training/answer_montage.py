"""`python -m training.answer_montage`: the model's answers beside the truth, one row a class.

    python -m training.answer_montage models/hairnet-v1 data/test-v5 \
        --out models/hairnet-v1/answers.png

Per hairstyle class of a test split, the hairstyle whose error is the class's median (the
mean distance of all answer points to the true ones, seen from its first view): a
typical answer, not the best one. A row: the network's input (that view), the true
strands from the front, side and back, then the answer from the same three, as the service
gives it by default (mirror-averaged, §3.4 refinement; no fitting, which needs a photo's
view) at the 32×32 roots where the truth is. The model card links the picture.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.scalp import grid_scalp

from .data import ShardDataset
from .evaluate import Predictor
from .synth.preview import orientation_picture, preview_sheet
from .synth.styles import CLASSES

TILE = 256
BATCH = 16


def answers(model: Predictor, images: np.ndarray, bust: Bust) -> np.ndarray:
    """The service's default answer at the 32×32 roots: (N, valid cells, 100, 3) metres.

    images : (N, 3, 256, 256) float32 network inputs (SPEC §5)
    """
    from service.reconstruct import refine

    valid, roots = _valid_roots(bust)
    out = []
    for lo in range(0, len(images), BATCH):
        positions, curvatures = model.mirror_averaged(images[lo : lo + BATCH])
        for p, c in zip(positions, curvatures, strict=True):
            out.append(
                refine.reconstruct(
                    p.reshape(p.shape[0], -1),
                    c.reshape(c.shape[0], -1),
                    roots,
                    bust,
                    refine.RefineParams(),
                    phase_seed=valid,
                    cells=valid,
                )  # fmt: skip
            )
    return np.stack(out)


def truths(ds: ShardDataset, bust: Bust) -> np.ndarray:
    """The test split's true strands at the valid 32×32 roots: (N, valid cells, 100, 3)."""
    valid, roots = _valid_roots(bust)
    offsets = ds.offsets.astype(np.float32)  # (N, 100, 3, 32, 32)
    offsets = offsets.reshape(*offsets.shape[:3], -1).transpose(0, 3, 1, 2)[:, valid]
    return offsets + roots[None, :, None, :]


def _valid_roots(bust: Bust) -> tuple[np.ndarray, np.ndarray]:
    """The scalp grid's valid cells (flat indices) and their roots (V, 3) float32 metres."""
    scalp = grid_scalp(bust=bust)
    valid = np.flatnonzero(scalp.mask.reshape(-1))
    return valid, scalp.roots.reshape(-1, 3)[valid].astype(np.float32)


def median_hairstyles(error: np.ndarray, classes: np.ndarray) -> dict[int, int]:
    """Class → the hairstyle whose error is the class's median (the upper one of an even
    count), for the classes present, in class order.

    error : (N,) any unit; classes : (N,) int class indices
    """
    picked = {}
    for c in np.unique(classes):
        members = np.flatnonzero(classes == c)
        picked[int(c)] = int(members[np.argsort(error[members], kind="stable")[len(members) // 2]])
    return picked


def montage(model_dir: str, data_dir: str, threads: int = 2) -> np.ndarray:
    """(32 + rows·256, 7·256, 3) uint8 BGR: a title, then one row per class present."""
    bust = Bust()
    ds = ShardDataset(data_dir, split="all")
    images = ds.images[:, 0].astype(np.float32) / 255.0  # as training feeds the network
    answer = answers(Predictor(model_dir, threads), images, bust)
    truth = truths(ds, bust)
    error = np.linalg.norm(answer - truth, axis=-1).mean(axis=(1, 2))  # (N,) metres
    rows = []
    for c, h in median_hairstyles(error, ds.classes).items():
        row = np.concatenate(
            [
                orientation_picture(orientation.from_bgr8(ds.images[h, 0].transpose(1, 2, 0))),
                preview_sheet(truth[h], bust, TILE),
                preview_sheet(answer[h], bust, TILE),
            ],
            axis=1,
        )
        members = int((ds.classes == c).sum())
        label = f"{CLASSES[c]}: {100 * error[h]:.1f} cm (median of {members})"
        cv2.putText(row, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
        cv2.putText(row, "truth", (TILE + 8, TILE - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (255, 255, 255), 1)  # fmt: skip
        cv2.putText(row, "answer", (4 * TILE + 8, TILE - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (255, 255, 255), 1)  # fmt: skip
        rows.append(row)
    title = np.zeros((32, rows[0].shape[1], 3), np.uint8)
    text = f"{_name(model_dir)} on {data_dir}, each hairstyle's first view: input | truth "
    text += "front, side, back | answer front, side, back"
    cv2.putText(title, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1)
    return np.concatenate([title, *rows], axis=0)


def _name(model_dir: str) -> str:
    """'hairnet-v1 1.13.0' from a model folder's model.json, else the path as given."""
    meta = Path(model_dir) / "model.json"
    if not meta.exists():
        return model_dir
    info = json.loads(meta.read_text())
    return f"{info.get('name', model_dir)} {info.get('version', '')}".strip()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m training.answer_montage",
        description="A PNG of the model's answers beside the true strands, one row per "
        "hairstyle class (the class's median hairstyle by error): input, truth front/side/"
        "back, answer front/side/back.",
    )
    p.add_argument("model", help="model folder or training checkpoint (e.g. models/hairnet-v1)")
    p.add_argument("data", help="test shard folder (e.g. data/test-v5)")
    p.add_argument("--out", default="runs/answers.png", help="PNG to write (runs/answers.png)")
    p.add_argument("--scale", type=float, default=0.5, help="size of the PNG (0.5 of 256 px tiles)")
    a = p.parse_args(argv)
    img = montage(a.model, a.data)
    img = cv2.resize(img, None, fx=a.scale, fy=a.scale, interpolation=cv2.INTER_AREA)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(a.out, img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {a.out} ({img.shape[1]}×{img.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
