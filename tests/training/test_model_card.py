import json

from training.model_card import _meta, training_sets

from .conftest import write_fake_shards


def _with_recipe(root, seed: int, version: int):
    meta = json.loads((root / "meta.json").read_text())
    meta |= {"generator_version": version, "recipe": {"seed": seed, "shard_size": 4, "views": 2}}
    (root / "meta.json").write_text(json.dumps(meta))
    return root


def test_one_training_folder_is_named_with_its_recipe(tmp_path):
    a = _with_recipe(write_fake_shards(tmp_path / "a"), seed=14, version=5)
    line = training_sets(str(a), {}, _meta(str(a)))
    assert line == f"`{a}`: seed 14, 2 shards × 4 hairstyles × 2 views, generator v5"


def test_mixed_training_folders_are_each_named_with_the_cap(tmp_path):
    a = _with_recipe(write_fake_shards(tmp_path / "a"), seed=14, version=5)
    b = _with_recipe(write_fake_shards(tmp_path / "b", seed=3), seed=11, version=4)
    line = training_sets(f"{a},{b}", {"max_hairstyles": 3167}, _meta(str(a)))
    assert line == (
        f"mixed: `{a}` (generator v5, seed 14), `{b}` (generator v4, seed 11); "
        "the first 3,167 training hairstyles of each"
    )
    assert training_sets(f"{a},{b}", {}, {}).endswith("; all of each")
