"""Training shards from real hair models: a folder of USC-HairSalon / Hair20k `.data` files.

Those databases share the SPEC frame, so a model loads without conversion. Every strand
is resampled to 100 points; the grid strand of each valid scalp cell is the model's strand
whose root is nearest to the cell's root, moved so that it starts exactly there (paper
§3.2); all strands are rendered as the dense hair. Bald roots (1-point strands) are kept
out of the rendering and never chosen for a cell.

    python -m training.synth.usc --src ~/hairstyles --out data/usc --views 4
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hairnet.bust import Bust
from hairnet.formats import usc_data
from hairnet.model_folder import GRID, POINTS
from hairnet.scalp import cell_centres, roots_at
from hairnet.strands import resample

from .augment import mirror
from .dataset import render_sample, scalp_hash, write_shard
from .grow import Hairstyle, finish
from .styles import CLASSES, LENGTH_RANGES, LENGTHS, class_index

CURLY_RATIO = 1.15  # arc length / chord length (root to tip) above which a model is curly


REAL = "real"  # the shards' generator_version: real hair models, not a generator's


def classify(strands: np.ndarray) -> int:
    """Class index (SPEC §8) from the longest strands and how much they wind.

    strands : (n, 100, 3) float, metres
    """
    seg = np.linalg.norm(np.diff(strands, axis=1), axis=-1).sum(axis=1)
    longest = float(np.percentile(seg, 98)) if len(seg) else 0.0
    name = next((n for n in LENGTHS if longest < LENGTH_RANGES[n][1]), LENGTHS[-1])
    long_ones = strands[seg >= np.percentile(seg, 75)] if len(seg) else strands
    chord = np.linalg.norm(long_ones[:, -1] - long_ones[:, 0], axis=-1)
    arc = np.linalg.norm(np.diff(long_ones, axis=1), axis=-1).sum(axis=1)
    curly = float(np.median(arc / np.maximum(chord, 1e-6))) > CURLY_RATIO
    return class_index(name, curly)


def hairstyle_from_strands(strands: list[np.ndarray], bust: Bust) -> Hairstyle:
    """A Hairstyle (dense + grid strands) from a real model's strands.

    strands : list of (p_i, 3) float arrays, metres, SPEC frame; p_i == 1 is a bald root
    """
    grown = [s for s in strands if len(s) >= 2]
    if not grown:
        raise ValueError("the hair model has no strands of two or more points")
    dense = np.stack([resample(s[None], POINTS)[0] for s in grown]).astype(np.float64)
    uu, vv = cell_centres(GRID, GRID)
    cell_roots, _, mask = roots_at(uu, vv, bust)
    # nearest model root for every cell (brute force: 1,024 × n distances)
    d2 = ((cell_roots[mask][:, None, :] - dense[None, :, 0, :]) ** 2).sum(-1)
    pick = d2.argmin(axis=1)
    grid = np.repeat(cell_roots[:, :, None, :], POINTS, axis=2)
    grid[mask] = dense[pick] - dense[pick, :1] + cell_roots[mask][:, None, :]
    grid[mask] = finish(grid[mask], bust)
    return Hairstyle(
        strands=finish(dense, bust),
        grid=grid.astype(np.float32),
        mask=mask,
        roots_uv=np.zeros((len(dense), 2), np.float32),  # unknown on a foreign scalp
        style=None,
        class_id=classify(dense),
    )


def convert_folder(
    src: str | Path,
    out: str | Path,
    views: int = 4,
    seed: int = 0,
    shard_size: int = 16,
    mirrored: bool = True,
) -> int:
    """Write shards for every `.data` file in `src` (and its mirror image); returns rows."""
    files = sorted(Path(src).glob("*.data"))
    if not files:
        raise SystemExit(f"no .data files in {src}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bust = Bust()
    rows, shard, total = [], 0, 0
    from tqdm import tqdm

    for i, path in enumerate(tqdm(files, unit="model")):
        hair = hairstyle_from_strands(usc_data.read(path), bust)
        variants = [hair, mirror(hair)] if mirrored else [hair]
        for k, h in enumerate(variants):
            rng = np.random.default_rng([seed, i, k])
            rows.append(render_sample(h, rng, views, seed=2 * i + k))
            if len(rows) == shard_size:
                write_shard(rows, out, shard)
                shard, total, rows = shard + 1, total + len(rows), []
    if rows:
        write_shard(rows, out, shard)
        total += len(rows)
    meta = {
        "recipe": {
            "source": str(src),
            "models": len(files),
            "views": views,
            "seed": seed,
            "count": total,
            "shard_size": shard_size,
            "mirrored": mirrored,
        },
        # no generator made these strands (the renderer is the generator's own, unversioned)
        "generator_version": REAL,
        "classes": list(CLASSES),
        "scalp_hash": scalp_hash(),
        "format": "docs/ARCHITECTURE.md#dataset-shards",
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m training.synth.usc",
        description="Render a folder of USC-HairSalon/Hair20k .data hair models into "
        "training shards (the same format as the procedural generator's).",
    )
    p.add_argument("--src", required=True, help="folder with .data files")
    p.add_argument("--out", required=True, help="output folder for shards")
    p.add_argument("--views", type=int, default=4, help="random views per model (4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the views (0)")
    p.add_argument("--no-mirror", action="store_true", help="do not add mirrored copies")
    a = p.parse_args(argv)
    n = convert_folder(a.src, a.out, a.views, a.seed, mirrored=not a.no_mirror)
    print(f"wrote {n} hairstyles to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
