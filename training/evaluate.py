"""The paper's Table 2 on test shards: HairNet (and ablations) against nearest neighbour.

    python -m training.evaluate --model models/cpu-half --data data/test \
        --train-data data/train --ablation no-vis=runs/cpu-half-novis/ckpt-best.pt

`--model` and every `--ablation LABEL=PATH` is either an exported model folder (run through
onnxruntime, as the service runs it; `models/<name>/int8` works too) or a training
checkpoint (`.pt`, run in PyTorch). Ablations are models trained with one loss term
changed, e.g. `--use_visibility false`, `--lambda_collision 0` or `--lambda_curv 0`.

Columns, over every (hairstyle, view) test sample, on the valid scalp cells (absolute
positions = root + offset, metres):
    visible / invisible position error: mean squared distance (m²) and mean distance (m)
        of predicted and true points, split by the view's SPEC §4 visibility
    curvature error: mean squared error of the 100 curvatures (m²)
    collision: paper eq. 3 on the predicted strands (segment-length-weighted penetration
        into the 4 bust ellipsoids), with the ground truth's own value as a reference row

Baselines, both from the training shards (`--train-data`):
    nearest neighbour (the paper's): each test image is compared with every training
        image by L2 on a 32×32 descriptor of its hair region, (cos 2φ, sin 2φ, hair mask)
        averaged over 8×8 pixel blocks (2φ makes the undirected angle continuous); the
        prediction is the nearest training sample's hairstyle;
    average hairstyle: one fixed answer for every input, the mean training offsets at
        every root. A model that does not beat it has learnt nothing from the image.
A previous model goes in as another `--ablation previous=models/OLD`. `--mirror-average`
adds a row for the model's answers averaged with its answers to the mirrored inputs,
mirrored back, as the service answers by default (service/inference/mirror_average.py).

Besides the overall table: the same columns per hairstyle class (SPEC §8), and per test
hairstyle the mean point distance of every method (all points of all its views), from
which "beats the average hairstyle on N% of test hairstyles" is counted.

Writes `table2.json` and `table2.md` into --out (default runs/eval/<model name>).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from hairnet import orientation
from hairnet.model_folder import ENCODER
from hairnet.strands import mirror_maps

from .data import ShardDataset, shard_paths, split_of
from .losses import HairLoss, collision_loss
from .synth.styles import CLASSES

BLOCK = 8  # descriptor pooling: 256 / 8 = 32×32 cells
MIRRORED = "{}, mirror-averaged"  # the row of `--mirror-average`


# ------------------------------------------------------------------------------ predictors
class Predictor:
    """Images → (positions (N, 300, 32, 32), curvatures (N, 100, 32, 32)), numpy float32."""

    def __init__(self, path: str | Path, threads: int = 2):
        path = Path(path)
        self.path = path
        if path.is_dir():
            from .export import OnnxHairNet

            if not (path / ENCODER.file).exists():
                raise SystemExit(f"{path} is not a model folder (no {ENCODER.file})")
            self.onnx, self.torch = OnnxHairNet(path, threads), None
        else:
            from .model import HairNet

            torch.set_num_threads(threads)
            self.onnx, self.torch = None, HairNet.from_checkpoint(path)

    def __call__(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.onnx is not None:
            return self.onnx(images)
        with torch.no_grad():
            p, c = self.torch(torch.from_numpy(images))
        return p.numpy(), c.numpy()

    def mirror_averaged(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mean of the answers to the images and to their mirror images, mirrored back
        (on the decoder's 32×32 grid the service's answer is exactly this)."""
        p, c = self(images)
        mp, mc = mirror_maps(*self(np.stack([orientation.mirror(x) for x in images])))
        return 0.5 * (p + mp), 0.5 * (c + mc)


def descriptor(images: np.ndarray) -> np.ndarray:
    """NN-baseline descriptor of orientation images (SPEC §5).

    images : (N, 3, 256, 256) uint8 or float in [0, 1]
    returns : (N, 3·32·32) float32
    """
    x = images.astype(np.float32)
    if images.dtype == np.uint8:
        x /= 255.0
    hair = (x[:, 2] > 0.75).astype(np.float32)  # (N, 256, 256)
    cos, sin = 2.0 * x[:, 0] - 1.0, x[:, 1]  # φ ∈ [0, π)
    ch = np.stack([hair * (cos * cos - sin * sin), hair * 2.0 * sin * cos, hair], axis=1)
    n, c, h, w = ch.shape
    pooled = ch.reshape(n, c, h // BLOCK, BLOCK, w // BLOCK, BLOCK).mean(axis=(3, 5))
    return pooled.reshape(n, -1)


def training_rows(paths: list[Path], val_fraction: float) -> list[np.ndarray]:
    """Per shard, the rows of the training split, decided over all seeds at once as
    ShardDataset decides it (a tiny set still gets its one validation hairstyle)."""
    seeds = []
    for p in paths:
        with np.load(p) as f:
            seeds.append(f["seeds"])
    train = ~split_of(np.concatenate(seeds), val_fraction)
    return [np.flatnonzero(k) for k in np.split(train, np.cumsum([len(x) for x in seeds])[:-1])]


class NearestNeighbour:
    """Nearest training image by descriptor → that sample's hairstyle.

    The training shards are streamed (images are not kept); only the chosen hairstyles'
    strands are read back, in a second pass.
    """

    def __init__(self, train_dir: str | Path, val_fraction: float = 0.05):
        self.paths = shard_paths(train_dir)
        descs, owners = [], []  # owners: (shard, row) of every training image
        rows = training_rows(self.paths, val_fraction)
        for s, (p, keep) in enumerate(zip(self.paths, rows, strict=True)):
            with np.load(p) as f:
                images = f["images"][keep]  # (k, V, 3, 256, 256) uint8
            k, v = images.shape[:2]
            descs.append(descriptor(images.reshape(k * v, *images.shape[2:])))
            owners.append(np.stack([np.full(k * v, s), np.repeat(keep, v)], axis=1))
        self.desc = torch.from_numpy(np.concatenate(descs))  # (M, D)
        self.owners = np.concatenate(owners)  # (M, 2)
        self.norm2 = self.desc.square().sum(1)  # (M,)

    def nearest(self, images: np.ndarray) -> np.ndarray:
        """(N, 3, 256, 256) → (N, 2) (shard, row) of the nearest training image."""
        q = torch.from_numpy(descriptor(images))  # (N, D)
        d2 = self.norm2[None, :] - 2.0 * q @ self.desc.t()  # (N, M), |q|² omitted
        return self.owners[d2.argmin(1).numpy()]

    def strands(self, owners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) → offsets (N, 100, 3, 32, 32), curvatures (N, 100, 32, 32) float32."""
        offsets = np.zeros((len(owners), 100, 3, 32, 32), np.float32)
        curv = np.zeros((len(owners), 100, 32, 32), np.float32)
        for s in np.unique(owners[:, 0]):
            at = np.flatnonzero(owners[:, 0] == s)
            with np.load(self.paths[s]) as f:
                o, c = f["offsets"][owners[at, 1]], f["curvatures"][owners[at, 1]]
            offsets[at] = o.astype(np.float32).transpose(0, 3, 4, 1, 2)
            curv[at] = c.astype(np.float32).transpose(0, 3, 1, 2)
        return offsets, curv


class AverageHairstyle:
    """The mean training hairstyle: offsets (100, 3, 32, 32) and curvatures (100, 32, 32)
    averaged over the training split's hairstyles, streamed shard by shard."""

    def __init__(self, train_dir: str | Path, val_fraction: float = 0.05):
        offsets = np.zeros((100, 3, 32, 32))
        curv = np.zeros((100, 32, 32))
        n = 0
        paths = shard_paths(train_dir)
        for p, keep in zip(paths, training_rows(paths, val_fraction), strict=True):
            with np.load(p) as f:
                o = f["offsets"][keep].astype(np.float64)  # (k, 32, 32, 100, 3)
                c = f["curvatures"][keep].astype(np.float64)  # (k, 32, 32, 100)
            offsets += o.sum(0).transpose(2, 3, 0, 1)
            curv += c.sum(0).transpose(2, 0, 1)
            n += len(keep)
        if n == 0:
            raise ValueError(f"{train_dir} has no training hairstyles")
        self.count = n
        self.offsets = torch.from_numpy((offsets / n).astype(np.float32))
        self.curvatures = torch.from_numpy((curv / n).astype(np.float32))

    def strands(self, b: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The same answer b times: (b, 100, 3, 32, 32), (b, 100, 32, 32)."""
        return self.offsets.expand(b, -1, -1, -1, -1), self.curvatures.expand(b, -1, -1, -1)


# ------------------------------------------------------------------------------ metrics
class Table2:
    """Accumulates the Table 2 columns over batches."""

    def __init__(self, loss: HairLoss):
        self.loss = loss
        self.s: dict[str, float] = {}

    def add(self, key: str, value: float) -> None:
        self.s[key] = self.s.get(key, 0.0) + float(value)

    def update(self, positions: torch.Tensor, curvatures: torch.Tensor, targets: tuple) -> None:
        """positions (b, 100, 3, 32, 32) offsets, curvatures (b, 100, 32, 32); targets: the
        true (offsets, curvatures, visibility (b, 100, 32, 32) bool) of the same samples."""
        offsets, target_curvatures, visibility = targets
        mask = self.loss.mask  # (32, 32)
        d2 = (positions - offsets).square().sum(2)  # (b, 100, 32, 32), m²
        d = d2.sqrt()
        for name, sel in (("visible", visibility & mask), ("invisible", ~visibility & mask)):
            self.add(f"{name}_d2", d2[sel].sum())
            self.add(f"{name}_d", d[sel].sum())
            self.add(f"{name}_n", sel.sum())
        valid = mask.expand_as(d2)
        self.add("curv_e2", (curvatures - target_curvatures).square()[valid].sum())
        self.add("all_n", valid.sum())
        absolute = positions + self.loss.roots  # (b, 100, 3, 32, 32), metres
        self.add("collision", collision_loss(absolute, self.loss.ellipsoids, mask) * len(d))
        self.add("samples", len(d))

    def result(self) -> dict[str, float]:
        s = self.s
        return {
            "pos_visible_mse_m2": s["visible_d2"] / max(s["visible_n"], 1),
            "pos_visible_mean_m": s["visible_d"] / max(s["visible_n"], 1),
            "pos_invisible_mse_m2": s["invisible_d2"] / max(s["invisible_n"], 1),
            "pos_invisible_mean_m": s["invisible_d"] / max(s["invisible_n"], 1),
            "curvature_mse_m2": s["curv_e2"] / max(s["all_n"], 1),
            "collision": s["collision"] / max(s["samples"], 1),
            "samples": int(s["samples"]),
        }


def sample_distance(positions: torch.Tensor, offsets: torch.Tensor, mask: torch.Tensor):
    """(b,) mean point distance, metres, over the valid cells of each sample (all points)."""
    d = (positions - offsets).square().sum(2).sqrt()  # (b, 100, 32, 32)
    m = mask.expand_as(d)
    return (d * m).sum((1, 2, 3)) / m[0].sum()


def split_positions(positions: np.ndarray) -> torch.Tensor:
    """(N, 300, H, W) network positions → (N, 100, 3, H, W) tensor."""
    n, _, h, w = positions.shape
    return torch.from_numpy(np.ascontiguousarray(positions)).view(n, 100, 3, h, w).float()


# ------------------------------------------------------------------------------ the table
def evaluate(
    models: dict[str, str],
    data_dir: str,
    train_dir: str | None = None,
    split: str = "all",
    max_samples: int | None = None,
    batch: int = 8,
    threads: int = 2,
    mirror_average: bool = False,
) -> dict:
    """Table 2 rows for every model, the baselines (if train_dir) and ground truth; the
    same per class; per test hairstyle, every method's mean point distance. With
    `mirror_average`, a row MIRRORED for the first model mirror-averaged."""
    t0 = time.time()
    test = ShardDataset(data_dir, split)
    n = min(len(test), max_samples or len(test))
    loss = HairLoss()
    predictors = {name: Predictor(path, threads) for name, path in models.items()}
    methods = list(predictors)
    first = methods[0]
    if mirror_average:
        methods.insert(1, MIRRORED.format(first))
    nn_model = average = None
    if train_dir:
        nn_model = NearestNeighbour(train_dir)
        average = AverageHairstyle(train_dir)
        methods += ["nearest neighbour", "average hairstyle"]
        print(f"NN database: {len(nn_model.owners)} training images", file=sys.stderr)
    tables = {name: Table2(loss) for name in methods}
    by_class: dict[int, dict[str, Table2]] = {}
    per_sample = {name: [] for name in methods}  # mean point distance of every sample
    truth = Table2(loss)
    batches = range(0, n, batch)
    for lo in tqdm(batches, desc=f"Table 2 on {data_dir}", unit="batch", mininterval=5):
        samples = [test[i] for i in range(lo, min(n, lo + batch))]
        b = torch.utils.data.default_collate(samples)
        images = b["image"].numpy().astype(np.float32) / np.float32(255.0)
        targets = (b["offsets"], b["curvatures"], b["visibility"])
        classes = test.classes[b["hairstyle"].numpy()].astype(int)
        answers = {}
        for name, predict in predictors.items():
            p, c = predict(images)
            answers[name] = (split_positions(p), torch.from_numpy(c))
        if mirror_average:
            p, c = predictors[first].mirror_averaged(images)
            answers[MIRRORED.format(first)] = (split_positions(p), torch.from_numpy(c))
        if nn_model is not None:
            o, c = nn_model.strands(nn_model.nearest(b["image"].numpy()))
            answers["nearest neighbour"] = (torch.from_numpy(o), torch.from_numpy(c))
            answers["average hairstyle"] = average.strands(len(samples))
        for name, (p, c) in answers.items():
            tables[name].update(p, c, targets)
            per_sample[name].append(sample_distance(p, b["offsets"], loss.mask))
            for cid in np.unique(classes):
                sel = torch.from_numpy(classes == cid)
                row = by_class.setdefault(int(cid), {m: Table2(loss) for m in methods})
                row[name].update(p[sel], c[sel], tuple(t[sel] for t in targets))
        truth.update(b["offsets"], b["curvatures"], targets)
    rows = {name: t.result() for name, t in tables.items()}
    rows["ground truth"] = {"collision": truth.result()["collision"], "samples": n}
    hairstyles = test.seeds[np.arange(n) // test.n_views]  # (n,) the sample's hairstyle seed
    per_hair = {}
    for name, chunks in per_sample.items():
        d = torch.cat(chunks).numpy()
        per_hair[name] = {int(s): float(d[hairstyles == s].mean()) for s in np.unique(hairstyles)}
    return {
        "data": str(data_dir),
        "split": split,
        "train_data": str(train_dir) if train_dir else None,
        "average_of": average.count if average is not None else None,
        "models": {k: str(v) for k, v in models.items()},
        "seconds": round(time.time() - t0, 1),
        "rows": rows,
        "classes": {
            CLASSES[c]: {name: t.result() for name, t in row.items()}
            for c, row in sorted(by_class.items())
        },
        "per_hairstyle_mean_m": per_hair,
        "beats_average": beats(per_hair, "average hairstyle"),
    }


def beats(per_hair: dict[str, dict[int, float]], baseline: str) -> dict[str, float]:
    """Share of test hairstyles on which each method's mean point distance is below the
    baseline's (empty without the baseline)."""
    if baseline not in per_hair:
        return {}
    base = per_hair[baseline]
    return {
        name: float(np.mean([d[s] < base[s] for s in base]))
        for name, d in per_hair.items()
        if name != baseline
    }


COLUMNS = [
    ("pos_visible_mse_m2", "visible pos. MSE (m²)"),
    ("pos_visible_mean_m", "visible pos. mean (m)"),
    ("pos_invisible_mse_m2", "invisible pos. MSE (m²)"),
    ("pos_invisible_mean_m", "invisible pos. mean (m)"),
    ("curvature_mse_m2", "curvature MSE (m²)"),
    ("collision", "collision (eq. 3)"),
]


def markdown(result: dict) -> str:
    head = "| method | " + " | ".join(t for _, t in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name, row in result["rows"].items():
        cells = [f"{row[k]:.3e}" if k in row else "" for k, _ in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    n = result["rows"]["ground truth"]["samples"]
    lines.append("")
    lines.append(f"{n} test samples from `{result['data']}` (split {result['split']}).")
    if result.get("beats_average"):
        lines.append("")
        wins = ", ".join(f"{k} {100 * v:.0f}%" for k, v in result["beats_average"].items())
        lines.append(f"Test hairstyles on which a method beats the average hairstyle: {wins}.")
    if result.get("classes"):
        methods = list(next(iter(result["classes"].values())))
        lines += ["", "Visible / invisible mean position error (cm) per class:", ""]
        lines.append("| class | samples | " + " | ".join(methods) + " |")
        lines.append("|" + "---|" * (len(methods) + 2))
        for cls, row in result["classes"].items():
            cells = [
                f"{100 * r['pos_visible_mean_m']:.1f} / {100 * r['pos_invisible_mean_m']:.1f}"
                for r in row.values()
            ]
            samples = next(iter(row.values()))["samples"]
            lines.append(f"| {cls} | {samples} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", required=True, help="model folder or checkpoint (.pt)")
    p.add_argument("--data", required=True, help="test shard folder")
    p.add_argument("--train-data", default=None,
                   help="NN-baseline training shards (default: the model's, if known)")  # fmt: skip
    p.add_argument("--ablation", action="append", default=[], metavar="LABEL=PATH")
    p.add_argument("--split", default="all", choices=["all", "val", "train"])
    p.add_argument("--max-samples", type=int, default=None)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--no-nn", action="store_true", help="skip the nearest-neighbour baseline")
    p.add_argument("--out", default=None, help="output folder (default runs/eval/<model>)")
    p.add_argument(
        "--mirror-average",
        action="store_true",
        help="also the model's answers mirror-averaged, as the service answers",
    )
    p.add_argument("--fit", action="store_true",
                   help="also the reprojection metrics and Table 2 with and without the "
                   "service's fitting stage (training.fit_eval; model folders only)")  # fmt: skip
    a = p.parse_args(argv)

    model = Path(a.model)
    models = {"HairNet": str(model)}
    for item in a.ablation:
        label, sep, path = item.partition("=")
        if not sep:
            raise SystemExit(f"--ablation wants LABEL=PATH, got {item!r}")
        models[label] = path
    train_dir = None if a.no_nn else (a.train_data or training_data_of(model))
    if not a.no_nn and train_dir is None:
        print(
            "no --train-data and none recorded for the model: NN baseline skipped", file=sys.stderr
        )
    result = evaluate(
        models, a.data, train_dir, a.split, a.max_samples, a.batch, a.threads, a.mirror_average
    )
    name = model.name if model.is_dir() else model.parent.name
    out = Path(a.out or f"runs/eval/{name}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "table2.json").write_text(json.dumps(result, indent=2) + "\n")
    table = markdown(result)
    (out / "table2.md").write_text(table)
    print(table)
    print(f"wrote {out}/table2.json and table2.md", file=sys.stderr)
    if a.fit:
        from .fit_eval import fit_markdown, fit_metrics

        fitted = fit_metrics(str(model), a.data, a.max_samples, mirror_average=a.mirror_average)
        (out / "fit.json").write_text(json.dumps(fitted, indent=2) + "\n")
        (out / "fit.md").write_text(fit_markdown(fitted))
        print(fit_markdown(fitted))
        print(f"wrote {out}/fit.json and fit.md", file=sys.stderr)


def training_data_of(model: Path) -> str | None:
    """The training shard folder recorded in a model folder's model.json or a checkpoint."""
    for meta in (model / "model.json", model.parent / "model.json"):
        if model.is_dir() and meta.exists():
            data = json.loads(meta.read_text()).get("training", {}).get("data_dir")
            return data if data and Path(data).exists() else None
    if model.is_file():
        ckpt = torch.load(model, map_location="cpu", weights_only=False)
        data = ckpt.get("config", {}).get("data_dir")
        return data if data and Path(data).exists() else None
    return None


if __name__ == "__main__":
    main()
