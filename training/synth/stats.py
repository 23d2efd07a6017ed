"""`python -m training.synth stats DATA`: what a shard folder's hairstyles look like, per class.

The figures a real collection can be compared with at the same 32×32 roots (issue 12
states them for real artist-made hairstyles): the mean strand length and the share of
strand tips that hang in front of the body below the chin. "Below the chin" is below the
face ellipsoid's lowest point, "in front" is ahead of the neck's centre plane (z of the
neck ellipsoid's centre): a tip on the chest or in front of a shoulder.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.scalp import grid_scalp
from hairnet.strands import lengths

from .styles import CLASSES


@dataclass
class ClassStats:
    """hairstyles : count; strands : grown strands (bald roots not counted);
    length_m : summed strand lengths, metres; front : tips in front below the chin."""

    hairstyles: int = 0
    strands: int = 0
    length_m: float = 0.0
    front: int = 0

    def add(self, other: ClassStats) -> None:
        self.hairstyles += other.hairstyles
        self.strands += other.strands
        self.length_m += other.length_m
        self.front += other.front


def hairstyle_stats(offsets: np.ndarray, roots: np.ndarray, bust: Bust) -> ClassStats:
    """One hairstyle's figures.

    offsets : (32, 32, 100, 3) float, metres, strands relative to their roots (0: bald)
    roots : (32, 32, 3) float, metres
    """
    face, neck = (
        bust.ellipsoids[bust.names.index("face")],
        bust.ellipsoids[bust.names.index("neck")],
    )
    grown = np.abs(offsets).sum(axis=(-1, -2)) > 0  # (32, 32)
    points = (offsets + roots[:, :, None, :])[grown]  # (n, 100, 3)
    tips = points[:, -1]
    chin_y, body_z = face[1] - face[4], neck[2]
    return ClassStats(
        hairstyles=1,
        strands=len(points),
        length_m=float(lengths(points).sum()),
        front=int(((tips[:, 1] < chin_y) & (tips[:, 2] > body_z)).sum()),
    )


def folder_stats(root: str) -> dict[int, ClassStats]:
    """Per class id the summed figures of every hairstyle in a shard folder."""
    from ..data import shard_paths

    bust, roots = Bust(), grid_scalp().roots
    out: dict[int, ClassStats] = {}
    for path in shard_paths(root):
        with np.load(path) as f:
            offsets, classes = f["offsets"].astype(np.float32), f["classes"]
        for o, c in zip(offsets, classes, strict=True):
            out.setdefault(int(c), ClassStats()).add(hairstyle_stats(o, roots, bust))
    return out


def table(stats: dict[int, ClassStats]) -> str:
    """Markdown: per class and in all, hairstyles, mean strand length, tips in front."""
    lines = [
        "| class | hairstyles | mean strand length (cm) | tips in front below the chin |",
        "|---|---:|---:|---:|",
    ]
    total = ClassStats()
    for c in sorted(stats):
        s = stats[c]
        total.add(s)
        lines.append(_row(CLASSES[c], s))
    lines.append(_row("**all**", total))
    return "\n".join(lines)


def _row(name: str, s: ClassStats) -> str:
    n = max(s.strands, 1)
    return f"| {name} | {s.hairstyles} | {100 * s.length_m / n:.1f} | {100 * s.front / n:.1f}% |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.synth stats", description=__doc__)
    p.add_argument("data", help="a shard folder (e.g. data/test-v2)")
    a = p.parse_args(argv)
    print(table(folder_stats(a.data)))
    return 0
