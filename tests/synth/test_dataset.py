"""Dataset shards: format, determinism, resume, the .data import path."""

from __future__ import annotations

import json

import numpy as np

from hairnet.formats import usc_data
from training.synth.dataset import Recipe, iter_shards, write_dataset
from training.synth.usc import convert_folder


def test_shards_have_the_documented_arrays_and_resume(tmp_path):
    recipe = Recipe(count=3, views=2, seed=11, shard_size=2, dense=150)
    write_dataset(tmp_path, recipe, workers=1, progress=False)
    shards = list(iter_shards(tmp_path))
    assert len(shards) == 2
    s = shards[0]
    assert s["images"].shape == (2, 2, 3, 256, 256) and s["images"].dtype == np.uint8
    assert s["offsets"].shape == (2, 32, 32, 100, 3) and s["offsets"].dtype == np.float16
    assert s["curvatures"].shape == (2, 32, 32, 100)
    assert s["visibility"].shape == (2, 2, 32, 32, 100) and s["visibility"].dtype == bool
    assert s["views"].shape == (2, 2, 6)
    assert np.abs(s["offsets"][:, :, :, 0]).max() == 0  # offsets are relative to the root
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["recipe"]["count"] == 3 and len(meta["classes"]) == 12

    # delete one shard: a rerun makes exactly that one again, identical
    first = tmp_path / "shard-00001.npz"
    before = {k: v.copy() for k, v in shards[1].items()}
    first.unlink()
    write_dataset(tmp_path, recipe, workers=1, progress=False)
    again = list(iter_shards(tmp_path))[1]
    for k in before:
        np.testing.assert_array_equal(before[k], again[k])


def test_a_different_recipe_in_the_same_folder_is_refused(tmp_path):
    write_dataset(tmp_path, Recipe(count=1, views=1, seed=1, dense=50), workers=1, progress=False)
    try:
        write_dataset(
            tmp_path, Recipe(count=2, views=1, seed=1, dense=50), workers=1, progress=False
        )
    except SystemExit as e:
        assert "different dataset" in str(e)
    else:
        raise AssertionError("a second recipe was written into the same folder")


def test_data_files_become_shards(tmp_path, long_straight):
    src = tmp_path / "models"
    src.mkdir()
    strands = list(long_straight.strands[:400]) + [long_straight.strands[0][:1]]  # + a bald root
    usc_data.write(src / "strand00001.data", strands)
    out = tmp_path / "shards"
    n = convert_folder(src, out, views=1, mirrored=True)
    assert n == 2
    meta = json.loads((out / "meta.json").read_text())
    assert meta["generator_version"] == "real" and meta["recipe"]["mirrored"] is True
    s = next(iter_shards(out))
    assert s["offsets"].shape == (2, 32, 32, 100, 3)
    assert s["classes"][0] == s["classes"][1] == long_straight.class_id
    # grid strands are real model strands moved to the cell roots: their shape is kept
    moved = s["offsets"][0].astype(np.float32)
    valid = np.abs(moved).sum(axis=(2, 3)) > 0
    assert valid.sum() > 800
