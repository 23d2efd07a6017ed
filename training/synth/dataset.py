"""Writing training shards (format in docs/ARCHITECTURE.md) from the procedural generator.

Hairstyle i of a dataset with seed S is drawn from `np.random.default_rng([S, i])`, so
every hairstyle is the same whichever worker makes it and in whatever order: a dataset
is deterministic per seed, and an interrupted run resumes by writing only the shards
that are missing (each shard is written to a temporary name and renamed when complete).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairnet.bust import Bust
from hairnet.camera import random_view
from hairnet.scalp import grid_scalp
from hairnet.strands import curvature

from .augment import blend_pair, mirror
from .grow import DENSE, Hairstyle, generate
from .sample_render import render
from .styles import CLASSES, GENERATOR, random_style

# generator versions (styles.py): 2 drapes, tucks, short cuts, a real class mix; 3 more long
# hair in front of the body; 4 that hair laid on the chest (`DRAPES_BY_GENERATOR`); 5 curls
# that take their length from the strand (`CURLS_TAKE_LENGTH_FROM`)
MIRROR_FRACTION = 0.5  # share of hairstyles that are mirrored copies (paper §3.2)
BLEND_FRACTION = 0.15  # share that blend two styles of one class (paper §3.2)
TEST_SEED = 20181008  # the fixed test split: `--seed 20181008`; training never uses it


@dataclass(frozen=True)
class Recipe:
    """What one dataset is: everything that decides its contents."""

    count: int
    views: int = 4
    seed: int = 0
    shard_size: int = 16
    dense: int = DENSE
    photo_fraction: float = 0.0  # share of views made the photo way (training.synth.photo)
    generator: int = GENERATOR  # the generator version (styles.DRAPES_BY_GENERATOR)

    @property
    def shards(self) -> int:
        return -(-self.count // self.shard_size)


def make_hairstyle(
    seed: int, index: int, dense: int = DENSE, generator: int = GENERATOR
) -> tuple[Hairstyle, np.random.Generator]:
    """Hairstyle `index` of the dataset with `seed`, and the generator for its views."""
    rng = np.random.default_rng([seed, index])
    bust = Bust()
    style = random_style(rng, generator=generator)
    if rng.uniform() < BLEND_FRACTION:
        other = random_style(rng, style.class_id, generator)
        hair = blend_pair(style, other, float(rng.uniform(0.3, 0.7)), rng, bust)
        hair.style = style  # the class and length come from the first
    else:
        hair = generate(style, rng, bust, dense=dense)
    if rng.uniform() < MIRROR_FRACTION:
        hair = mirror(hair)
    return hair, rng


def make_sample(
    seed: int,
    index: int,
    views: int,
    dense: int = DENSE,
    photo_fraction: float = 0.0,
    generator: int = GENERATOR,
) -> dict[str, np.ndarray]:
    """Hairstyle `index` of the dataset with `seed`, rendered: the arrays of one shard row."""
    hair, rng = make_hairstyle(seed, index, dense, generator)
    photo_rng = np.random.default_rng([seed, index, 1])  # views stay those of photo_fraction 0
    return render_sample(hair, rng, views, seed=index, photo_fraction=photo_fraction,
                         photo_rng=photo_rng)  # fmt: skip


def render_sample(
    hair: Hairstyle,
    rng: np.random.Generator,
    views: int,
    seed: int,
    photo_fraction: float = 0.0,
    photo_rng: np.random.Generator | None = None,
) -> dict[str, np.ndarray]:
    """Render a hairstyle from `views` random views into the arrays of one shard row.

    photo_fraction : share of the views whose direction channels are made the photo way
        (`training.synth.photo`), drawn with `photo_rng`
    """
    bust = Bust()
    long_hair = hair.longest_centreline > 0.8
    roots = hair.grid[:, :, :1]
    images, visible, params, photo = [], [], [], []
    for _ in range(views):
        view = random_view(rng, long_hair)
        r = render(hair, view, bust, rng)
        image = r.image
        as_photo = photo_fraction > 0 and photo_rng.uniform() < photo_fraction
        if as_photo:
            from .photo import photo_image

            image = photo_image(hair, view, bust, r.image[2], photo_rng)
        images.append(np.round(image * 255).astype(np.uint8))
        visible.append(r.visible)
        params.append(view.as_array())
        photo.append(as_photo)
    offsets = np.where(hair.mask[:, :, None, None], hair.grid - roots, 0.0)
    return {
        "images": np.stack(images),
        "offsets": offsets.astype(np.float16),
        "curvatures": curvature(hair.grid).astype(np.float16),
        "visibility": np.stack(visible),
        "views": np.stack(params),
        "photo": np.array(photo, bool),
        "classes": np.int8(hair.class_id),
        "seeds": np.int64(seed),
    }


def write_shard(rows: list[dict[str, np.ndarray]], out: Path, shard: int) -> None:
    """Stack rows into `out/shard-NNNNN.npz`, atomically (temporary name, then rename)."""
    arrays = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    tmp = out / f".shard-{shard:05d}.tmp.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, out / f"shard-{shard:05d}.npz")


def _make_shard(recipe: Recipe, shard: int, out: Path) -> tuple[int, int]:
    start = shard * recipe.shard_size
    stop = min(start + recipe.shard_size, recipe.count)
    rows = [
        make_sample(
            recipe.seed, i, recipe.views, recipe.dense, recipe.photo_fraction, recipe.generator
        )  # fmt: skip
        for i in range(start, stop)
    ]
    write_shard(rows, out, shard)
    return shard, stop - start


def scalp_hash() -> str:
    """Short hash of the scalp table: shards made on another scalp must not mix."""
    s = grid_scalp()
    return hashlib.sha256(s.roots.tobytes() + s.mask.tobytes()).hexdigest()[:16]


def missing_shards(recipe: Recipe, out: Path) -> list[int]:
    return [i for i in range(recipe.shards) if not (out / f"shard-{i:05d}.npz").exists()]


def write_dataset(
    out: str | Path, recipe: Recipe, workers: int | None = None, progress: bool = True
) -> Path:
    """Write (or finish writing) a dataset folder; returns its path.

    An existing folder must have been made with the same recipe; its complete shards are
    kept and only the missing ones are made.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "recipe": recipe.__dict__,
        "generator_version": str(recipe.generator),
        "classes": list(CLASSES),
        "scalp_hash": scalp_hash(),
        "format": "docs/ARCHITECTURE.md#dataset-shards",
    }
    meta_path = out / "meta.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        # fields added since: a folder from before `generator` was recorded is version 2
        old["recipe"].setdefault("generator", int(old.get("generator_version", 2)))
        old["recipe"] = {**Recipe(count=0).__dict__, **old["recipe"]}
        if old["recipe"] != meta["recipe"] or old["scalp_hash"] != meta["scalp_hash"]:
            raise SystemExit(f"{out} holds a different dataset ({old['recipe']}); use a new --out")
    else:
        meta_path.write_text(json.dumps(meta, indent=2) + "\n")

    todo = missing_shards(recipe, out)
    done_before = recipe.count - sum(
        min(recipe.shard_size, recipe.count - i * recipe.shard_size) for i in todo
    )
    bar = _progress(recipe.count, done_before, progress)
    workers = workers or os.cpu_count() or 1
    t0 = time.time()
    if workers == 1:
        for shard in todo:
            bar.update(_make_shard(recipe, shard, out)[1])
    else:
        with ProcessPoolExecutor(workers, initializer=_single_threaded) as pool:
            futures = [pool.submit(_make_shard, recipe, s, out) for s in todo]
            for f in as_completed(futures):
                bar.update(f.result()[1])
    bar.close()
    made = recipe.count - done_before
    if progress and made:
        rate = made / max(time.time() - t0, 1e-9)
        print(f"wrote {made} hairstyles × {recipe.views} views to {out} ({rate:.2f} /s)")
    return out


def _single_threaded() -> None:
    """One thread per worker process: the pool already fills the cores, and OpenCV's or
    BLAS's own threads would only fight the other workers (and a training run) for them
    (measured: generation ran much slower with OpenBLAS threads left on)."""
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="hair", disable=not enabled, smoothing=0.05)


def iter_shards(folder: str | Path) -> Iterator[dict[str, np.ndarray]]:
    """Yield the arrays of every complete shard in a dataset folder, in order."""
    for path in sorted(Path(folder).glob("shard-*.npz")):
        with np.load(path) as f:
            yield {k: f[k] for k in f.files}
