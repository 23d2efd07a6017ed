"""`python -m training.synth montage`: pictures of the generator, one PNG per class.

Each row is one hairstyle: 3D previews (front, side, back) and two rendered network
inputs from random views (hue = 2D direction, grey = body).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from hairnet.bust import Bust
from hairnet.camera import random_view

from .grow import generate
from .preview import orientation_picture, preview_sheet
from .sample_render import render
from .styles import CLASSES, random_style

TILE = 256


def class_montage(class_id: int, rows: int = 3, seed: int = 0) -> np.ndarray:
    """(rows·256, 5·256, 3) uint8 BGR montage of `rows` hairstyles of one class."""
    bust = Bust()
    out = []
    for r in range(rows):
        rng = np.random.default_rng([seed, class_id, r])
        style = random_style(rng, class_id)
        hair = generate(style, rng, bust)
        sheet = preview_sheet(hair.render_strands(), bust, TILE)
        long_hair = style.max_length > 0.8
        renders = [
            orientation_picture(render(hair, random_view(rng, long_hair), bust, rng).image)
            for _ in range(2)
        ]
        row = np.concatenate([sheet, *renders], axis=1)
        label = f"{CLASSES[class_id]}  longest {style.max_length:.2f} m"
        cv2.putText(row, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
        out.append(row)
    return np.concatenate(out, axis=0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m training.synth montage",
        description="Write one PNG montage per hairstyle class (3D previews front/side/back "
        "and two rendered orientation images per row).",
    )
    p.add_argument("--out", default="docs/synth", help="output folder (docs/synth)")
    p.add_argument("--rows", type=int, default=3, help="hairstyles per class (3)")
    p.add_argument("--seed", type=int, default=0, help="seed (0)")
    p.add_argument("--classes", default="all", help="comma-separated class indices or 'all'")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ids = range(len(CLASSES)) if a.classes == "all" else [int(c) for c in a.classes.split(",")]
    for c in ids:
        path = out / f"{c:02d}-{CLASSES[c].replace(' ', '-')}.png"
        img = class_montage(c, a.rows, a.seed)
        img = cv2.resize(img, None, fx=0.75, fy=0.75, interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"wrote {path}")
    return 0
