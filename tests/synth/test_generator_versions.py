"""Generator versions: an older version's datasets are made again exactly, a newer one
changes only what it says it changes."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.scalp import grid_scalp
from hairnet.strands import lengths
from training.synth.dataset import TEST_SEED, Recipe, write_dataset
from training.synth.grow import generate
from training.synth.stats import hairstyle_stats
from training.synth.styles import (
    DRAPE_BEHIND,
    DRAPE_FRONT,
    DRAPE_SHOULDER,
    DRAPES_BY_GENERATOR,
    Style,
    random_style,
)

# sha256 of the first 40 styles of the fixed test split as generator 2 drew them when its
# splits were made (data/test-v2): a change that alters them breaks every v2 comparison
V2_TEST_STYLES = "a2e87148c349b207"
# Style fields added since, with the values that grow generator 2's hairstyles as they were
LATER_FIELDS = {"drape_forward": 0.2, "drape_comb_back": 1.0, "curls_take_length": False}


def styles_hash(generator: int) -> str:
    styles = [
        random_style(np.random.default_rng([TEST_SEED, i]), generator=generator).as_dict()
        for i in range(40)
    ]
    for style in styles:
        assert {name: style.pop(name) for name in LATER_FIELDS} == LATER_FIELDS
    return hashlib.sha256(json.dumps(styles, sort_keys=True).encode()).hexdigest()[:16]


def test_generator_2_draws_the_styles_of_its_splits():
    assert styles_hash(2) == V2_TEST_STYLES


def test_generator_3_changes_only_the_drape():
    changed, compared = set(), 0
    for i in range(300):
        a = random_style(np.random.default_rng([7, i]), generator=2)
        b = random_style(np.random.default_rng([7, i]), generator=3)
        if DRAPE_SHOULDER in (a.drape, b.drape):
            continue  # that drape moves the parting: one more draw, the rest differs
        compared += 1
        changed |= {
            f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)
        }
    assert compared > 250 and changed == {"drape", "drape_split"}


def test_generator_3_drapes_more_long_hair_in_front():
    def behind_share(generator: int) -> float:
        rng = np.random.default_rng(3)
        drapes = [random_style(rng, 8, generator).drape for _ in range(2000)]  # XL straight
        return float(np.mean(np.array(drapes) == DRAPE_BEHIND))

    assert behind_share(3) < behind_share(2) - 0.05


def test_a_folder_from_before_versions_were_recorded_is_version_2(tmp_path):
    recipe = Recipe(count=1, views=1, seed=1, dense=50, generator=2)
    write_dataset(tmp_path, recipe, workers=1, progress=False)
    meta_path = tmp_path / "meta.json"
    meta = json.loads(meta_path.read_text())
    assert meta["generator_version"] == "2"
    del meta["recipe"]["generator"]  # as generator 2 wrote its folders
    meta_path.write_text(json.dumps(meta))
    write_dataset(tmp_path, recipe, workers=1, progress=False)  # resumes: the same recipe
    with pytest.raises(SystemExit, match="different dataset"):
        write_dataset(tmp_path, dataclasses.replace(recipe, generator=3), workers=1, progress=False)


def test_every_version_has_probabilities():
    for drapes in DRAPES_BY_GENERATOR.values():
        for p in (drapes.centre, drapes.side, drapes.combed_back):
            assert len(p) == 4 and sum(p) == pytest.approx(1.0)


def test_generator_4_changes_only_how_front_hair_falls():
    changed = set()
    for i in range(300):
        a = random_style(np.random.default_rng([7, i]), generator=3)
        b = random_style(np.random.default_rng([7, i]), generator=4)
        changed |= {
            f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)
        }
    assert changed == {"drape_forward", "drape_comb_back"}


def test_generator_4_lays_front_hair_on_the_chest():
    """The same forward-draping hairstyles, grown as v3 and v4 would: v4's side hair leaves
    the head less backward, so more of its tips hang in front of the body below the chin."""
    bust, roots = Bust(), grid_scalp().roots

    def tips_in_front(style: Style) -> int:
        hair = generate(style, np.random.default_rng(0), bust, dense=10)
        return hairstyle_stats(hair.grid - roots[:, :, None, :], roots, bust).front

    v3 = v4 = 0
    rng = np.random.default_rng(4)
    for _ in range(6):
        style = dataclasses.replace(random_style(rng, 8, 4), drape=DRAPE_FRONT)  # XL straight
        v4 += tips_in_front(style)
        v3 += tips_in_front(dataclasses.replace(style, **LATER_FIELDS))  # v2 and v3's values
    assert v4 > 1.5 * v3


def test_generator_5_changes_only_what_a_curl_does_to_the_length():
    for i in range(300):
        a = random_style(np.random.default_rng([7, i]), generator=4)
        b = random_style(np.random.default_rng([7, i]), generator=5)
        assert dataclasses.replace(b, curls_take_length=False) == a
        assert b.curls_take_length and not a.curls_take_length


def _arc_and_reach(style: Style) -> tuple[np.ndarray, np.ndarray]:
    """The grid strands' arc lengths and root-to-tip distances (metres)."""
    hair = generate(style, np.random.default_rng(0), Bust(), dense=10)
    grid = hair.grid[hair.mask]
    return lengths(grid), np.linalg.norm(grid[:, -1] - grid[:, 0], axis=-1)


def test_generator_5_curls_spend_the_strand_instead_of_adding_to_it():
    """An M curly hairstyle grown as v4 and as v5: v4's curled strands are longer than
    their class allows (and than the style's longest strand), v5's are not, and they
    reach less far; straight hair grows the same in both."""
    curly = random_style(np.random.default_rng(5), 5, 5)  # M curly
    assert curly.curl_kind and curly.curls_take_length
    arc4, reach4 = _arc_and_reach(dataclasses.replace(curly, curls_take_length=False))
    arc5, reach5 = _arc_and_reach(curly)
    assert arc4.max() > 1.3 * curly.max_length
    assert arc5.max() <= curly.max_length * 1.01  # push-out may stretch a strand a little
    assert np.median(arc5) < 0.8 * np.median(arc4)
    assert np.median(reach5) < 0.9 * np.median(reach4)

    straight = random_style(np.random.default_rng(5), 4, 5)  # M straight
    a = generate(straight, np.random.default_rng(1), Bust(), dense=10).grid
    b = generate(dataclasses.replace(straight, curls_take_length=False),
                 np.random.default_rng(1), Bust(), dense=10).grid  # fmt: skip
    assert np.array_equal(a, b)
