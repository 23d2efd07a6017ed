"""Command line: write a synthetic HairNet dataset, or pictures of one.

python -m training.synth --count 10000 --views 4 --seed 0 --out data/train
python -m training.synth --count 200 --views 4 --seed 20181008 --out data/test
python -m training.synth montage --out docs/synth
python -m training.synth stats data/test-v2
"""

from __future__ import annotations

import argparse
import sys

from .dataset import TEST_SEED, Recipe, write_dataset
from .styles import DRAPES_BY_GENERATOR, GENERATOR

DESCRIPTION = f"""\
Generate procedural hairstyles (12 classes: XS..XXL × straight/curly), render each from
random views into SPEC §5 orientation images, and write sharded .npz files with the
1,024 grid strands, curvatures and per-point visibility (docs/ARCHITECTURE.md).

Deterministic per --seed; re-running the same command resumes an interrupted dataset.
The fixed test split is --seed {TEST_SEED} (training sets must use another seed).
'montage' writes PNG montages of renders per class and 3D previews instead; 'stats'
prints a shard folder's strand lengths and drapes per class."""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["montage"]:
        from .montage import main as montage_main

        return montage_main(argv[1:])
    if argv[:1] == ["stats"]:
        from .stats import main as stats_main

        return stats_main(argv[1:])
    p = argparse.ArgumentParser(
        prog="python -m training.synth",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--count", type=int, required=True, help="number of hairstyles")
    p.add_argument("--views", type=int, default=4, help="random views per hairstyle (4)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (0)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--workers", type=int, default=None, help="processes (all cores)")
    p.add_argument("--shard-size", type=int, default=16, help="hairstyles per shard (16)")
    p.add_argument("--dense", type=int, default=10_000, help="render strands (10000)")
    p.add_argument("--photo-fraction", type=float, default=0.0,
                   help="share of views whose directions are estimated the photo way from a "
                   "shaded grey render, by the service's own estimator (0)")  # fmt: skip
    p.add_argument("--generator", type=int, default=GENERATOR,
                   choices=sorted(DRAPES_BY_GENERATOR),
                   help=f"generator version ({GENERATOR}); 2 remakes v2 sets")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.count < 1 or a.views < 1 or a.shard_size < 1 or a.dense < 1:
        p.error("--count, --views, --shard-size and --dense must be positive")
    if not 0.0 <= a.photo_fraction <= 1.0:
        p.error("--photo-fraction must be within [0, 1]")
    recipe = Recipe(a.count, a.views, a.seed, a.shard_size, a.dense, a.photo_fraction, a.generator)
    write_dataset(a.out, recipe, a.workers, progress=not a.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
