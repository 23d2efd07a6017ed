"""Generator versions: an older version's datasets are made again exactly, a newer one
changes only what it says it changes."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest

from training.synth.dataset import TEST_SEED, Recipe, write_dataset
from training.synth.styles import DRAPE_BEHIND, DRAPE_SHOULDER, DRAPES_BY_GENERATOR, random_style

# sha256 of the first 40 styles of the fixed test split as generator 2 drew them when its
# splits were made (data/test-v2): a change that alters them breaks every v2 comparison
V2_TEST_STYLES = "a2e87148c349b207"


def styles_hash(generator: int) -> str:
    styles = [
        random_style(np.random.default_rng([TEST_SEED, i]), generator=generator).as_dict()
        for i in range(40)
    ]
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
