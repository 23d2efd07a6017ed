"""Training samples from the dataset shards of docs/ARCHITECTURE.md, held in RAM.

One sample is one (hairstyle, view) pair. A shard holds n hairstyles × V views:

    images      (n, V, 3, 256, 256) uint8    orientation image × 255 (SPEC §5)
    offsets     (n, 32, 32, 100, 3) float16  strands relative to their roots, metres
    curvatures  (n, 32, 32, 100)    float16  SPEC §3 curvature, metres
    visibility  (n, V, 32, 32, 100) bool     SPEC §4 visibility per point and view
    views (n, V, 6) float32, classes (n,) int8, seeds (n,) int64

Everything stays in its stored dtype in RAM (visibility bit-packed, 8× smaller; strands
transposed to the network's channel-first layout once, at load); images stay uint8 until
the training loop turns a whole batch into float32 / 255. For scale, per hairstyle: 0.61 MB
of offsets + 0.2 MB of curvatures, and per view 0.2 MB of image + 13 KB of visibility; a
10,000-hairstyle × 4-view set needs about 16.5 GB (`max_hairstyles` caps it).

The train/val split is by hairstyle, decided by a hash of each hairstyle's seed, so it does
not depend on shard order and no hairstyle is in both splits under any view.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from hairnet import orientation


def shard_paths(root: str | Path) -> list[Path]:
    paths = sorted(Path(root).glob("shard-*.npz"))
    if not paths:
        raise FileNotFoundError(f"no shard-*.npz files in {root}")
    return paths


def split_of(seeds: np.ndarray, val_fraction: float) -> np.ndarray:
    """True for the hairstyles of the validation split.

    seeds : (n,) int64 per-hairstyle seeds
    returns : (n,) bool; a fraction `val_fraction` of them, at least one when 0 < f and n ≥ 2
    """
    h = np.asarray(seeds).astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)  # wraps: a hash
    u = (h >> np.uint64(11)).astype(np.float64) / 2.0**53  # (n,) uniform in [0, 1)
    val = u < val_fraction
    if val_fraction > 0 and not val.any() and len(u) >= 2:
        val[np.argmin(u)] = True  # tiny sets still get a validation hairstyle
    return val


class ShardDataset(Dataset):
    """(hairstyle, view) samples of one split of a shard folder.

    split : "train", "val" or "all"
    max_hairstyles : keep only the first ones of the split (quick experiments)
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        val_fraction: float = 0.05,
        max_hairstyles: int | None = None,
    ):
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be train, val or all, got {split!r}")
        self.root = Path(root)
        meta_path = self.root / "meta.json"
        self.meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        paths = shard_paths(root)

        # pass 1: the seeds only (an npz reads one key at a time), to decide the split
        seeds = []
        for p in paths:
            with np.load(p) as f:
                seeds.append(f["seeds"])
        is_val = split_of(np.concatenate(seeds), val_fraction)
        keep = {"train": ~is_val, "val": is_val, "all": np.ones_like(is_val)}[split]
        chunks = np.split(keep, np.cumsum([len(s) for s in seeds])[:-1])

        # pass 2: fill preallocated arrays (concatenating at the end would need twice the RAM)
        total = int(keep.sum()) if max_hairstyles is None else min(int(keep.sum()), max_hairstyles)
        if total == 0:
            raise ValueError(f"split {split!r} of {root} is empty")
        at = 0
        for p, k in zip(paths, chunks, strict=True):
            idx = np.flatnonzero(k)[: total - at]
            if len(idx) == 0:
                continue
            with np.load(p) as f:
                for key in self.KEYS:
                    a = to_memory_layout(key, f[key][idx])
                    if at == 0:
                        setattr(self, key, np.empty((total, *a.shape[1:]), a.dtype))
                    getattr(self, key)[at : at + len(idx)] = a
            at += len(idx)
            if at == total:
                break
        self.n_hairstyles, self.n_views = self.images.shape[:2]

    KEYS = ("images", "offsets", "curvatures", "visibility", "views", "classes", "seeds")

    def __len__(self) -> int:
        return self.n_hairstyles * self.n_views

    def unpack_visibility(self, h: int, v: int) -> np.ndarray:
        """(100, 32, 32) bool visibility of hairstyle h in view v."""
        return np.unpackbits(self.visibility[h, v], axis=-1, count=32).view(bool)

    def __getitem__(self, key: int | tuple[int, bool]) -> dict[str, torch.Tensor]:
        """One sample in the network's channel-first layout (see `to_memory_layout`).

        key : sample index, or (index, mirror) as EpochSampler yields them
        """
        k, flip = key if isinstance(key, tuple) else (key, False)
        h, v = divmod(int(k), self.n_views)
        arrays = (
            self.images[h, v],  # (3, 256, 256) uint8
            self.offsets[h],  # (100, 3, 32, 32) float16
            self.curvatures[h],  # (100, 32, 32) float16
            self.unpack_visibility(h, v),  # (100, 32, 32) bool
        )
        if flip:
            arrays = mirror(*arrays)
        image, offsets, curvatures, visibility = arrays
        return {
            "image": torch.from_numpy(np.ascontiguousarray(image)),
            "offsets": torch.from_numpy(offsets.astype(np.float32)),
            "curvatures": torch.from_numpy(curvatures.astype(np.float32)),
            "visibility": torch.from_numpy(np.ascontiguousarray(visibility)),
            "hairstyle": torch.tensor(h),  # index into this dataset's hairstyles
        }

    def describe(self) -> str:
        gb = sum(getattr(self, k).nbytes for k in self.KEYS) / 1e9
        return (
            f"{self.root}: {self.n_hairstyles} hairstyles × {self.n_views} views "
            f"= {len(self)} samples, {gb:.2f} GB in RAM"
        )


class ShardSets(Dataset):
    """Several shard folders' samples as one dataset: hairstyles of more than one generator
    or seed mixed in one training (`TrainConfig.data_dir` lists them, comma-separated).

    sets : ShardDatasets of the same split; the samples of sets[0] come first, then sets[1]'s…
    A sample's "hairstyle" counts on across the sets, so it stays unique.
    """

    def __init__(self, sets: list[ShardDataset]):
        if not sets:
            raise ValueError("ShardSets needs at least one ShardDataset")
        self.sets = sets
        self.starts = np.cumsum([0] + [len(s) for s in sets])  # (len(sets) + 1,) first samples
        self.first_hairstyles = np.cumsum([0] + [s.n_hairstyles for s in sets])[:-1]
        self.n_hairstyles = int(sum(s.n_hairstyles for s in sets))

    def __len__(self) -> int:
        return int(self.starts[-1])

    def __getitem__(self, key: int | tuple[int, bool]) -> dict[str, torch.Tensor]:
        k, flip = key if isinstance(key, tuple) else (key, False)
        if not 0 <= k < len(self):
            raise IndexError(f"sample {k} of {len(self)}")
        i = int(np.searchsorted(self.starts, k, side="right")) - 1
        sample = self.sets[i][(int(k - self.starts[i]), flip)]
        sample["hairstyle"] = sample["hairstyle"] + int(self.first_hairstyles[i])
        return sample

    def describe(self) -> str:
        return " + ".join(s.describe() for s in self.sets)


def open_shards(
    roots: str, split: str, val_fraction: float, max_hairstyles: int | None
) -> ShardDataset | ShardSets:
    """One split of one shard folder, or of several ("a,b,c"; `max_hairstyles` caps each)."""
    folders = [r.strip() for r in roots.split(",") if r.strip()]
    sets = [ShardDataset(r, split, val_fraction, max_hairstyles) for r in folders]
    return sets[0] if len(sets) == 1 else ShardSets(sets)


def image_to_float(image: torch.Tensor) -> torch.Tensor:
    """(B, 3, 256, 256) uint8 → float32 in [0, 1] (SPEC §5)."""
    return image.float().div_(255.0)


def to_memory_layout(key: str, a: np.ndarray) -> np.ndarray:
    """Stored shard array → the in-RAM layout: strands channel-first, as the network emits
    them, so a sample is one dtype conversion and the loss needs no strided permutes.

    offsets (n, 32, 32, 100, 3) → (n, 100, 3, 32, 32) float16; curvatures (n, 32, 32, 100)
    → (n, 100, 32, 32) float16; visibility (n, V, 32, 32, 100) → (n, V, 100, 32, 4) uint8
    (bits along the grid columns); everything else unchanged.
    """
    if key == "offsets":
        return np.ascontiguousarray(a.transpose(0, 3, 4, 1, 2))
    if key == "curvatures":
        return np.ascontiguousarray(a.transpose(0, 3, 1, 2))
    if key == "visibility":
        return np.packbits(a.transpose(0, 1, 4, 2, 3), axis=-1)
    return a


def mirror(
    image: np.ndarray, offsets: np.ndarray, curvatures: np.ndarray, visibility: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One sample mirrored x → −x: image columns, φ → π − φ, grid columns (u → 1 − u).

    The SPEC camera sits on the x = 0 plane and the bust and the scalp grid are symmetric
    in x, so a mirrored sample is as valid as the original. Runs in the loader workers
    (a batch-level torch version cost the training process time on every batch).

    image : (3, 256, 256) uint8; offsets : (100, 3, 32, 32); curvatures and visibility :
    (100, 32, 32)
    returns : new arrays, same shapes and dtypes
    """
    image = orientation.mirror(image)
    offsets = offsets[..., ::-1].copy()
    offsets[:, 0] *= -1
    return image, offsets, curvatures[..., ::-1].copy(), visibility[..., ::-1].copy()


class EpochSampler(Sampler[tuple[int, bool]]):
    """A fixed shuffled order for every epoch, sharded over DDP ranks, resumable mid-epoch.

    Yields (index, mirror) keys for ShardDataset. The order and the mirror flags of epoch e
    depend on (seed, e) only, so a run resumed at step s sees exactly the samples an
    uninterrupted run would have seen.
    """

    def __init__(
        self,
        n: int,
        seed: int,
        rank: int = 0,
        world: int = 1,
        shuffle: bool = True,
        flip: bool = False,
    ):
        self.n, self.seed, self.rank, self.world = n, seed, rank, world
        self.shuffle, self.flip = shuffle, flip
        self.per_rank = n // world
        self.epoch, self.start = 0, 0

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        self.epoch, self.start = epoch, start

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed + self.epoch)
        order = torch.randperm(self.n, generator=g) if self.shuffle else torch.arange(self.n)
        flips = (
            torch.rand(self.n, generator=g) < 0.5
            if self.flip
            else torch.zeros(self.n, dtype=torch.bool)
        )
        keys = list(zip(order.tolist(), flips.tolist(), strict=True))
        mine = keys[self.rank :: self.world][: self.per_rank]
        return iter(mine[self.start :])

    def __len__(self) -> int:
        return self.per_rank - self.start


def make_loader(
    dataset: Dataset, batch_size: int, sampler: Sampler, num_workers: int = 0
) -> DataLoader:
    """A DataLoader over an in-RAM dataset; workers fork and share its arrays copy-on-write.

    The workers ignore SIGTERM: the trainer ends a run cleanly on it (a checkpoint, the
    last validation), and a `pkill -TERM -f training.train` that also reaches a worker
    used to kill the run instead, through torch's handler for a worker that dies.
    """
    return DataLoader(
        dataset,
        batch_size=batch_size,
        sampler=sampler,
        drop_last=True,
        num_workers=num_workers,
        persistent_workers=num_workers > 0,
        prefetch_factor=4 if num_workers > 0 else None,
        worker_init_fn=_ignore_sigterm if num_workers > 0 else None,
    )


def _ignore_sigterm(_worker_id: int) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
