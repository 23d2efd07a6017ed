"""The generator's figures per class (`training.synth.stats`) on hand-made hairstyles."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.scalp import grid_scalp
from training.synth.stats import ClassStats, hairstyle_stats, table


def straight_to(tip: tuple[float, float, float], roots: np.ndarray) -> np.ndarray:
    """(32, 32, 100, 3) offsets of straight strands from every root to one tip point."""
    t = np.linspace(0.0, 1.0, 100)[None, None, :, None]
    return (np.asarray(tip) - roots)[:, :, None, :] * t


@pytest.mark.parametrize(
    ("tip", "front"),
    [
        ((0.0, 1.40, 0.15), True),  # on the chest
        ((0.0, 1.40, -0.15), False),  # down the back
        ((0.0, 1.70, 0.15), False),  # in front, but above the chin
    ],
)
def test_tips_in_front_below_the_chin_are_counted(tip, front):
    roots = grid_scalp().roots
    s = hairstyle_stats(straight_to(tip, roots), roots, Bust())
    assert s.strands == 32 * 32
    assert s.front == (32 * 32 if front else 0)


def test_lengths_are_arc_lengths_and_bald_roots_do_not_count():
    roots = grid_scalp().roots
    offsets = np.zeros((32, 32, 100, 3))
    offsets[:10, :, :, 1] = -np.linspace(0.0, 0.3, 100)  # 320 strands straight down 30 cm
    s = hairstyle_stats(offsets, roots, Bust())
    assert s.strands == 320
    assert s.length_m / s.strands == pytest.approx(0.3, rel=1e-6)


def test_the_table_sums_the_classes():
    stats = {0: ClassStats(1, 100, 5.0, 0), 6: ClassStats(1, 300, 135.0, 60)}
    text = table(stats)
    assert "| XS straight | 1 | 5.0 | 0.0% |" in text
    assert "| L straight | 1 | 45.0 | 20.0% |" in text
    assert "| **all** | 2 | 35.0 | 15.0% |" in text
