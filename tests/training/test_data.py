import numpy as np
import pytest
import torch

from training.data import EpochSampler, ShardDataset, ShardSets, mirror, open_shards, split_of

from .conftest import write_fake_shards


def test_split_is_by_hairstyle_and_deterministic(shards):
    train = ShardDataset(shards, "train", val_fraction=0.25)
    val = ShardDataset(shards, "val", val_fraction=0.25)
    assert len(val.seeds) >= 1 and len(train.seeds) >= 1
    assert not set(train.seeds) & set(val.seeds)
    assert sorted([*train.seeds, *val.seeds]) == list(range(8))
    assert len(train) == 2 * len(train.seeds)  # every view of a hairstyle stays together
    again = split_of(np.arange(8), 0.25)
    assert set(np.flatnonzero(again)) == set(val.seeds)


def test_sample_layout(shards):
    data = ShardDataset(shards, "all")
    s = data[3]
    assert s["image"].dtype == torch.uint8 and s["image"].shape == (3, 256, 256)
    assert s["offsets"].shape == (100, 3, 32, 32) and s["offsets"].dtype == torch.float32
    assert s["curvatures"].shape == (100, 32, 32)
    assert s["visibility"].shape == (100, 32, 32) and s["visibility"].dtype == torch.bool
    # the packed visibility unpacks to the stored array
    with np.load(sorted(shards.glob("shard-*.npz"))[0]) as f:
        stored = f["visibility"][1, 1]  # hairstyle 1, view 1 = sample 3
    assert np.array_equal(s["visibility"].numpy(), stored.transpose(2, 0, 1))


def test_mixed_folders_are_one_dataset_capped_per_folder(shards, tmp_path):
    other = write_fake_shards(tmp_path / "other", n_hairstyles=6, seed=7)
    mixed = open_shards(f"{shards}, {other}", "all", 0.05, max_hairstyles=5)
    assert isinstance(mixed, ShardSets)
    assert [s.n_hairstyles for s in mixed.sets] == [5, 5] and len(mixed) == 20
    first, second = ShardDataset(shards, "all"), ShardDataset(other, "all")
    # sample 9 is the first folder's last (hairstyle 4, view 1); 10 the second folder's first
    assert torch.equal(mixed[9]["image"], first[9]["image"])
    assert torch.equal(mixed[(10, True)]["offsets"], second[(0, True)]["offsets"])
    assert [int(mixed[k]["hairstyle"]) for k in (9, 10, 19)] == [4, 5, 9]
    with pytest.raises(IndexError):
        mixed[20]
    assert isinstance(open_shards(str(shards), "all", 0.05, None), ShardDataset)


def test_unknown_split_refused(shards):
    with pytest.raises(ValueError, match="split must be train, val or all"):
        ShardDataset(shards, "test")


def test_mirror_twice_is_identity_and_negates_x(shards):
    data = ShardDataset(shards, "all")
    plain, flipped = data[(1, False)], data[(1, True)]
    torch.testing.assert_close(flipped["offsets"][:, 0], -plain["offsets"][:, 0].flip(-1))
    torch.testing.assert_close(flipped["offsets"][:, 1:], plain["offsets"][:, 1:].flip(-1))
    assert torch.equal(flipped["visibility"], plain["visibility"].flip(-1))
    hair = plain["image"][2] == 255
    assert torch.equal(flipped["image"][2], plain["image"][2].flip(-1))
    c0 = plain["image"][0].int()
    assert torch.equal(flipped["image"][0].int().flip(-1), torch.where(hair, 255 - c0, c0))
    arrays = (data.images[0, 1], data.offsets[0], data.curvatures[0], data.unpack_visibility(0, 1))
    assert arrays[1].shape == (100, 3, 32, 32) and arrays[3].shape == (100, 32, 32)
    for a, b in zip(mirror(*mirror(*arrays)), arrays, strict=True):
        assert np.array_equal(a, b)


def test_sampler_resumes_mid_epoch():
    s = EpochSampler(10, seed=3, flip=True)
    s.set_epoch(2)
    full = list(s)
    s.set_epoch(2, start=4)
    assert list(s) == full[4:]
    s.set_epoch(3)
    assert sorted(k for k, _ in s) == list(range(10)) and list(s) != full
    assert 0 < sum(f for _, f in full) < 10  # about half mirrored


def test_sampler_shards_ranks():
    keys = [list(EpochSampler(10, seed=3, rank=r, world=2)) for r in range(2)]
    assert len(keys[0]) == len(keys[1]) == 5
    assert not {k for k, _ in keys[0]} & {k for k, _ in keys[1]}


class _SigtermOfWorker(torch.utils.data.Dataset):
    """Each item: whether the process that loads it ignores SIGTERM."""

    def __len__(self) -> int:
        return 2

    def __getitem__(self, i: int) -> int:
        import signal

        return int(signal.getsignal(signal.SIGTERM) == signal.SIG_IGN)


def test_loader_workers_leave_sigterm_to_the_trainer():
    """A SIGTERM that reaches a loader worker too (pkill -f) must not kill the run: the
    trainer stops on it cleanly, the workers ignore it."""
    from training.data import make_loader

    loader = make_loader(_SigtermOfWorker(), 1, range(2), num_workers=1)
    assert [int(b) for b in loader] == [1, 1]
